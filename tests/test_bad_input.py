"""Inputs at the edge of what floating point holds: refused by name, or answered right.

Each case here once returned a wrong number silently (NaN, inf, I_d = 0 or I_d > 1) or raised
from deep inside Python; the tests hold the answer or the message."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

import segjax
from segjax._solve import SOLVABLE_FEED
from segjax._units import UnitError, parse_number, parse_quantity

SMALL = segjax.Grid(num_x=24, num_z=12)


def test_a_trace_feed_keeps_its_intensity_down_to_the_floor_and_is_refused_below():
    # I_d ∝ c0 for a trace feed: the ratio I_d / c0 is the same at 1e-12 and at the floor,
    # where it was 0 (c0 = 1e-200) or NaN (c0 = 1e-310, a subnormal) before.
    ratio = float(segjax.intensity(0.83, 19.4, c0=1e-12, grid=SMALL, warn=False)) / 1e-12
    floor = SOLVABLE_FEED["float64"]
    at_floor = float(segjax.intensity(0.83, 19.4, c0=floor, grid=SMALL, warn=False)) / floor
    assert at_floor == pytest.approx(ratio, rel=1e-9)
    for c0 in (1e-200, 1e-310):
        with pytest.raises(ValueError, match=r"c0 must be in \[1e-150, 1\).*underflows"):
            segjax.intensity(0.83, 19.4, c0=c0, grid=SMALL)
    with pytest.raises(ValueError, match=r"c0 must be in \[1e-16, 1\)"):
        segjax.intensity(0.83, 19.4, c0=1e-18, grid=segjax.Grid(dtype="float32"))
    with pytest.raises(ValueError, match=r"c0 must be in \[1e-150"):
        segjax.refined_intensity(0.83, 19.4, c0=1e-310, grid=SMALL)
    with pytest.raises(ValueError, match=r"c0 must be in \[1e-150"):
        segjax.phase_map("lam", [0.5, 1.0], "pe", [10.0, 20.0], c0=1e-310, grid=SMALL,
                         progress=False)
    with pytest.raises(ValueError, match=r"c0 must be in \[1e-150"):
        segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, c0=1e-310, grid=SMALL)
    # The other end needs no floor: 1 − c0 ≥ 1.1e-16 and I_d ∝ 1 − c0 there.
    top = 1.0 - 2.0**-53
    near = float(segjax.intensity(0.83, 19.4, c0=1 - 1e-12, grid=SMALL, warn=False)) / 1e-12
    at_top = float(segjax.intensity(0.83, 19.4, c0=top, grid=SMALL, warn=False)) / (1 - top)
    assert at_top == pytest.approx(near, rel=1e-3)


def test_profile_intensity_stays_in_the_unit_interval_and_refuses_a_single_species():
    x = np.linspace(0.0, 1.0, 11)
    # One station a hair below 1 (β = 1.1e-16, weight w = 1/20): I_d = β (1 − w) / (1 − w β),
    # where the mean rounded to 1 and I_d came out inf.
    beta = 1.0 - (1.0 - 1e-16)
    value = float(segjax.intensity_from_profile(x, np.r_[np.ones(10), 1.0 - beta]))
    assert value == pytest.approx(beta * (1 - 0.05) / (1 - 0.05 * beta), rel=1e-12)
    # Within the accepted rounding outside [0, 1]: fully segregated, I_d = 1, not 1.000004.
    assert float(segjax.intensity_from_profile([0.0, 1.0], [1 + 1e-6, -1e-6])) == 1.0
    # The two species' labels do not matter: c and 1 − c have one I_d.
    c = np.clip(np.linspace(-0.2, 1.3, 11), 0, 1)
    assert float(segjax.intensity_from_profile(x, c)) == pytest.approx(
        float(segjax.intensity_from_profile(x, 1 - c)), rel=1e-14)
    for deposit in (np.full(11, 1e-320), np.ones(11), np.zeros(11)):
        with pytest.raises(ValueError, match="holds one species only"):
            segjax.intensity_from_profile(x, deposit)


def test_a_number_too_large_for_a_float_is_named_not_an_overflow_error():
    huge = 10**400
    for parse in (lambda v: parse_number(v), lambda v: parse_quantity(v, "length", "m")):
        with pytest.raises(UnitError, match=r"^100000000000… \(401 characters\) is too large"):
            parse(huge)


def test_a_root_search_cut_short_warns_and_says_its_value_is_not_the_root():
    with pytest.warns(RuntimeWarning, match=r"stopped after max_iterations=1 at 1 of 1 "
                                            r"condition\(s\) with \|I_d − level\| up to"):
        cut = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, grid=SMALL, max_iterations=1)
    assert not bool(cut.converged)
    assert abs(float(cut.intensity) - segjax.MIXED_THRESHOLD) > 1e-3
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        full = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, grid=SMALL)
    assert bool(full.converged) and float(full.value) != float(cut.value)


def test_ragged_lists_and_text_axes_are_refused_by_name():
    for call, name in ((lambda: segjax.solve([1.0, [2.0, 3.0]], 10.0, grid=SMALL), "lam"),
                       (lambda: segjax.intensity(1.0, [[1.0, 2.0], [3.0]], grid=SMALL), "pe"),
                       (lambda: segjax.tabulated_intensity([1.0, [2.0, 3.0]], 10.0), "lam"),
                       (lambda: segjax.phase_map("lam", [1.0, [2.0, 3.0]], "pe", [1.0, 2.0],
                                                 grid=SMALL, progress=False), "lam values")):
        with pytest.raises(ValueError, match=rf"^{name} must be a number or a rectangular "
                                             "array of numbers.*rows differ in length"):
            call()
    with pytest.raises(ValueError, match=r"^lam values must be a number or an array of numbers"):
        segjax.phase_map("lam", ["a", "b"], "pe", [1.0, 2.0], grid=SMALL, progress=False)


def test_overflowing_conversions_name_their_inputs():
    with pytest.raises(ValueError, match=r"v_r = q / \(L cos α\) overflows to inf at q = 0.001, "
                                         r"L = 9.99989e-321"):
        segjax.rise_velocity_from_flow_rate(1e-3, 1e-320)
    with pytest.raises(ValueError, match=r"v_r = ṁ / \(ρ f T W\) overflows.* W = 9.99989e-321"):
        segjax.flow_rate_from_mass_feed(0.02, 0.5, rho=2500, f=0.6, T=9e-3, W=1e-320)
    with pytest.raises(ValueError, match=r"x must step by at least 1e-300"):
        segjax.intensity_from_profile(np.linspace(0, 1e-310, 11), np.linspace(0, 1, 11))


def test_switches_and_numpy_scalars():
    grid = segjax.Grid(startup_steps=np.int64(2), safeguard=np.True_, num_x=np.int64(96))
    assert grid == segjax.Grid() and hash(grid) == hash(segjax.Grid())
    assert type(grid.num_x) is int and type(grid.safeguard) is bool
    with pytest.raises(ValueError, match="codegen must be True or False; got 'no'"):
        segjax.configure_cpu(2, codegen="no")
    with pytest.raises(ValueError, match="path must name a folder"):
        segjax.enable_compilation_cache("")


def test_critical_mass_feed_names_its_own_keywords_and_bracket_units():
    bin_ = dict(rho=2500.0, f=0.6, T=9e-3, W=0.44)
    with pytest.raises(TypeError, match=r"critical_mass_feed\(\) got an unexpected keyword "
                                        r"argument 'foo'"):
        segjax.critical_mass_feed(1e-3, 2e-3, 0.5, foo=1, **bin_)
    with pytest.raises(ValueError, match=r"bracket \(1e-30, 0.01\) kg/s is the rise velocities"):
        segjax.critical_mass_feed(1e-3, 2e-3, 0.5, bracket=(1e-30, 1e-2), grid=SMALL, **bin_)


def test_figure_and_band_arguments_are_checked_before_any_work():
    from segjax import plotting
    from segjax.fitting import predictive_curves

    with pytest.raises(ValueError, match=r"mixtures must be one or more pairs"):
        plotting.figure10a(mixtures=((1e-3,),))
    with pytest.raises(ValueError, match=r"mixtures must be one or more pairs"):
        plotting.figure10a(mixtures=())
    with pytest.raises(ValueError, match=r"levels must be in \(0, 1\)"):
        plotting.figure9(levels=1.5)
    with pytest.raises(ValueError, match=r"probabilities must be in \[0, 1\]"):
        predictive_curves(None, [], probabilities=(0.5, 1.5))
    with pytest.raises(ValueError, match=r"alpha_deg must be a single number"):
        segjax.phase_map("v_r", [1e-3, 2e-3], "L", [0.5, 1.0], d_s=1e-3, d_l=2e-3,
                         alpha_deg=np.array([10.0, 20.0]), grid=SMALL, progress=False)


def test_posterior_draw_counts_are_checked_by_name():
    # critical_rate_distribution(draws=0) said "d_s, d_l, L, level, alpha_deg hold no point".
    from types import SimpleNamespace

    from segjax.fitting._posterior_result import Posterior

    draws = SimpleNamespace(flat_log_draws=np.arange(20.0).reshape(4, 5))
    assert Posterior.thinned(draws, 2).shape == (2, 5)
    for count in (0, -3, 2.5):
        with pytest.raises(ValueError, match=rf"draws must be a positive integer.*{count}"):
            Posterior.thinned(draws, count)


def test_an_observation_sets_feed_below_the_floor_is_named_before_the_fit(tmp_path):
    # It ended as "the misfit is not finite ... try another initial guess".
    from segjax.fitting import ObservationSet, load_observations
    from segjax.fitting._data import checked_set

    good = ObservationSet(name="a", kind="intensity", conditions={"d_s": 1e-3, "d_l": 2e-3,
                                                                  "q": 8e-4, "L": 0.5},
                          sweep=None, x=None, values=np.array([0.4]), sigma=np.array([0.02]))
    assert checked_set(good).c0 == 0.5
    with pytest.raises(ValueError, match=r"c0 must be a number in \[1e-150, 1\).*1e-310"):
        checked_set(dataclasses.replace(good, c0=1e-310))
    (tmp_path / "a.json").write_text(
        '{"kind": "intensity", "conditions": {"d_s": 0.001, "d_l": 0.002, "q": 8e-4, '
        '"L": 0.5}, "value": 0.4, "uncertainty": 0.02, "c0": 1e-310}', encoding="utf-8")
    with pytest.raises(ValueError, match=r"c0 = 1e-310 is outside \[1e-150, 1\)"):
        load_observations(tmp_path)


def test_fitting_functions_name_an_argument_of_the_wrong_kind():
    # Each raised AttributeError ('str' object has no attribute 'grid' / 'name').
    from segjax.fitting import intensity_uncertainty, write_observation_set

    with pytest.raises(ValueError, match="result must be a FitResult"):
        intensity_uncertainty("r", 1e-3, 2e-3, 8e-4, 0.5)
    with pytest.raises(ValueError, match="expected an ObservationSet"):
        write_observation_set("x", "unused-folder")
    from segjax.fitting import sample_posterior  # BlackJAX is in the test extra

    with pytest.raises(ValueError, match="fit_result must be None or a FitResult"):
        sample_posterior([], fit_result="x")
