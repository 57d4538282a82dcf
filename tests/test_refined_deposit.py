"""Deposits refined to a tolerance (``segjax.refined_deposit``, ``segjax._refined_deposit``).

Checked: the L1 distance of two piecewise-linear deposits is exact (crossings included); the
estimate's rule; on a cheap ladder (48 × 24 → 96 × 48 → 192 × 96) every value and estimate is
that of direct solves on the rungs, resolved points keep the first grid, every refined deposit
carries the fed mass, the large species' deposit is the complement; bad input names its
parameter. Slow: on the real ladder the deposit at (3, 50) is within 2e-3 in L1 of 4096 × 512
and its estimate bounds the error, where the default grid is 5× off.
"""

import dataclasses

import jax
import numpy as np
import pytest

import segjax
from segjax import Grid
from segjax._refine import default_ladder, error_estimate
from segjax._refined_deposit import deposit_distance, deposit_estimate

BASE = Grid(num_x=48, num_z=24)
LADDER = (Grid(num_x=96, num_z=48), Grid(num_x=192, num_z=96))
LAM = np.array([0.1, 1.0, 3.0, 3.0])
PE = np.array([10.0, 30.0, 50.0, 300.0])
CHEAP = dict(grid=BASE, ladder=LADDER)


@pytest.fixture(scope="module")
def refined():
    return segjax.refined_deposit(LAM, PE, **CHEAP)


def _direct(grid, lam, pe, species="small"):
    s = segjax.solve(lam, pe, grid=grid, warn=False, species=species)
    x = np.broadcast_to(np.asarray(s.x), np.shape(s.deposit))
    return x, np.asarray(s.deposit), np.asarray(s.intensity), np.asarray(s.status.resolved)


def test_distance_is_exact_for_piecewise_linear_deposits():
    # |x − 1/2| on [0, 1]: the difference crosses zero inside an interval of both meshes.
    assert deposit_distance([0, 1], [0, 1], [0, 1], [0.5, 0.5]) == pytest.approx(0.25, 1e-15)
    # The same line on other points: no distance.
    assert deposit_distance([0, 1], [0, 1], [0, 0.3, 1], [0, 0.3, 1]) == pytest.approx(0, abs=1e-16)
    # A step resolved on two meshes, against a dense trapezoidal sum of |c_a − c_b|.
    x_a, x_b = np.linspace(0, 1, 7), np.sort(np.r_[0, 1, np.random.default_rng(1).random(9)])
    c_a, c_b = np.tanh(20 * (x_a - 0.4)), np.tanh(18 * (x_b - 0.45))
    dense = np.linspace(0, 1, 200_001)
    diff = np.abs(np.interp(dense, x_a, c_a) - np.interp(dense, x_b, c_b))
    assert deposit_distance(x_a, c_a, x_b, c_b) == pytest.approx(np.trapezoid(diff, dense), 1e-8)
    assert deposit_distance(x_a, c_a, x_b, c_b) == deposit_distance(x_b, c_b, x_a, c_a)


def test_estimate_rule():
    np.testing.assert_allclose(deposit_estimate([1e-3, 1e-3], None), [3e-3, 3e-3])
    # shrinking 2- to 8-fold (observed order 1 to 3) earns 2; less keeps 3; more takes
    # the distance as at least a third-order step from the one before, d_{k−1} / 8
    np.testing.assert_allclose(
        deposit_estimate([1e-3, 1e-3, 1e-3, 1e-3, 0.0], [2e-3, 1.9e-3, 8e-3, 9e-3, 4e-3]),
        [2e-3, 3e-3, 2e-3, 3.375e-3, 1.5e-3])


def test_values_and_estimates_are_those_of_the_rungs(refined):
    x0, c0, i0, resolved0 = _direct(BASE, LAM, PE)
    assert resolved0.any() and (~resolved0).any()  # the case mixes both
    np.testing.assert_array_equal(refined.level[resolved0], 0)
    assert np.all(refined.level[~resolved0] >= 1)
    assert np.all(np.isnan(refined.deposit_error[resolved0]))
    grids = [BASE.coarsened().coarsened(), BASE.coarsened(), BASE, *LADDER]
    solves = [_direct(g, LAM, PE) for g in grids]  # rung k at index k + 2
    for j in range(LAM.size):
        k = int(refined.level[j])
        x, c, value, _ = solves[k + 2]
        np.testing.assert_allclose(refined.deposit[j], c[j], rtol=0, atol=1e-13)
        np.testing.assert_allclose(refined.x[j], x[j], rtol=0, atol=1e-15)
        assert refined.intensity[j] == pytest.approx(value[j], abs=1e-13)
        if k == 0:
            continue
        lower, lowest = solves[k + 1], solves[k]
        if k == 1:  # the first rung's estimate: its own half and quarter grid
            lower, lowest = _direct(LADDER[0].coarsened(), LAM, PE), \
                _direct(LADDER[0].coarsened().coarsened(), LAM, PE)
        d_k = deposit_distance(x[j], c[j], lower[0][j], lower[1][j])
        d_before = deposit_distance(lower[0][j], lower[1][j], lowest[0][j], lowest[1][j])
        assert refined.deposit_error[j] == pytest.approx(
            float(deposit_estimate([d_k], [d_before])[0]), rel=1e-9)
        assert refined.error[j] == pytest.approx(
            float(error_estimate(np.array([value[j]]), np.array([lower[2][j]]),
                                 np.array([lowest[2][j]]))[0]), rel=1e-9)
    status = [_direct(([BASE, *LADDER])[int(k)], lam, pe)[3]
              for k, lam, pe in zip(refined.level, LAM, PE, strict=True)]
    with np.errstate(invalid="ignore"):
        accepted = (refined.error <= 1e-3) & (refined.deposit_error <= 2e-3)
    np.testing.assert_array_equal(refined.resolved, np.ravel(status) | accepted)


def test_every_refined_deposit_carries_the_fed_mass(refined):
    for w, c in zip(refined.weights, refined.deposit, strict=True):
        assert float(np.sum(w * c)) == pytest.approx(0.5, abs=1e-12)


def test_large_species_deposit_is_the_complement(refined):
    large = segjax.refined_deposit(LAM, PE, species="large", **CHEAP)
    np.testing.assert_array_equal(large.level, refined.level)
    for small_c, large_c in zip(refined.deposit, large.deposit, strict=True):
        np.testing.assert_allclose(large_c, 1.0 - small_c, rtol=0, atol=1e-9)


def test_extreme_cases_stay_bounded_and_say_where_they_are_not_resolved():
    """Λ to 1e3, Pe to 1e5 on the cheap ladder: deposits in [0, 1] to 1e-9 with the fed mass,
    finite estimates; a point the top rung leaves above the tolerance is not resolved."""
    lam, pe = np.array([1e3, 1e3, 1e-4, 1e-2]), np.array([1e5, 1e-2, 1e5, 1e-2])
    r = segjax.refined_deposit(lam, pe, **CHEAP)
    for w, c in zip(r.weights, r.deposit, strict=True):
        assert np.all(np.isfinite(c)) and -1e-9 <= c.min() and c.max() <= 1 + 1e-9
        assert float(np.sum(w * c)) == pytest.approx(0.5, abs=1e-12)
    top = r.level == len(LADDER)
    with np.errstate(invalid="ignore"):
        over = (r.error > 1e-3) | (r.deposit_error > 2e-3)
    assert np.any(top & over) and not np.any(r.resolved[top & over])
    assert np.all(np.isfinite(r.deposit_error[r.level > 0]))


@pytest.mark.parametrize("options, name", [
    (dict(deposit_tolerance=0.0), "deposit_tolerance"),
    (dict(deposit_tolerance=1.5), "deposit_tolerance"),
    (dict(tolerance=-1.0), "tolerance"),
    (dict(species="medium"), "species"),
    (dict(grid="fine"), "grid"),
    (dict(deposit_tolerance="2e-3"), "deposit_tolerance must be a single number"),
    (dict(progress="no"), "progress must be True or False"),
])
def test_bad_input_names_the_parameter(options, name):
    with pytest.raises(ValueError, match=name):
        segjax.refined_deposit(1.0, 10.0, **{**CHEAP, **options})


def test_traced_input_is_refused():
    with pytest.raises(ValueError, match="concrete .refined_deposit runs on the host"):
        jax.jit(lambda a: segjax.refined_deposit(a, 10.0, **CHEAP).intensity)(1.0)


@pytest.mark.slow  # ≈ 30 s: the real ladder's compilation
def test_stiff_deposit_within_tolerance_on_the_real_ladder():
    top = default_ladder()[-1]
    lam, pe = 3.0, 50.0
    r = segjax.refined_deposit(lam, pe)
    x, c, _, _ = _direct(top, np.array([lam]), np.array([pe]))
    error = deposit_distance(r.x[0], r.deposit[0], x[0], c[0])
    dx, dc, _, _ = _direct(Grid(), np.array([lam]), np.array([pe]))
    default_error = deposit_distance(dx[0], dc[0], x[0], c[0])
    assert int(r.level) >= 1 and bool(r.resolved)
    assert error <= 2e-3 and error <= float(r.deposit_error)
    assert default_error > 5 * 2e-3
    assert dataclasses.replace(top) == r.grids[-1]
