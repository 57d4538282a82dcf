"""The fit as evidence: gradients against finite differences, recovery of known constants
within the reported errors, the (2, 1, 3) degeneracy of concentration data, the delta method,
one compilation per fit, and reports that never overwrite without being told to."""

import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax
from segjax import ScalingConstants
from segjax.fitting import (
    IdentifiabilityWarning,
    fit,
    intensity_uncertainty,
    propagate_uncertainty,
    refit_shipped_data,
    synthetic_set,
    write_report,
)
from segjax.fitting._loss import build_problem, loss_and_gradient, residual_jacobian
from segjax.fitting._optimize import _update

GRID = segjax.Grid(num_x=48, num_z=24, safeguard=False)
PAPER = np.array(segjax.PAPER_CONSTANTS)
TRUE = ScalingConstants(*(PAPER * np.array([1.10, 0.92, 1.08, 0.90, 1.05])))
START = ScalingConstants(*(np.array(TRUE) * np.array([1.35, 0.70, 1.30, 1.40, 0.68])))
DEPOSIT_CONDITIONS = [  # (d_s, d_l, q, L), SI: moderate segregation, few points clipped
    (1.0e-3, 1.5e-3, 1.2e-3, 0.50),
    (1.0e-3, 2.0e-3, 2.0e-3, 0.50),
    (1.5e-3, 2.5e-3, 3.0e-3, 0.40),
    (2.0e-3, 3.0e-3, 1.5e-3, 0.30),
]
FLOW_RATES = np.geomspace(4e-4, 6e-3, 6)


def compilations():
    """Entries in the compilation caches of the fit's jitted functions (one per trace)."""
    return {"jacobian": residual_jacobian._cache_size(),
            "gradient": loss_and_gradient._cache_size(), "update": _update._cache_size()}


def make_sets(seed, constants=TRUE, kinematic=True):
    rng = np.random.default_rng(seed)
    sets = [synthetic_set(f"deposit{k}", "deposit", dict(zip(("d_s", "d_l", "q", "L"), c,
                                                             strict=True)),
                          x=np.linspace(0.03, 0.97, 20), uncertainty=0.02, constants=constants,
                          rng=rng, grid=GRID)
            for k, c in enumerate(DEPOSIT_CONDITIONS)]
    if kinematic:
        for kind, sigma in (("delta", "5%"), ("D", "10%")):
            sets.append(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                      x=FLOW_RATES, uncertainty=sigma, constants=constants,
                                      rng=rng, grid=GRID))
    return sets


# -- gradients --------------------------------------------------------------------------------
CONDITIONS = tuple(jnp.asarray(a) for a in zip(*[(1.0e-3, 1.5e-3, 1.2e-3, 0.5),
                                                 (1.0e-3, 2.0e-3, 8.2e-4, 0.5),
                                                 (1.5e-3, 3.0e-3, 3.0e-3, 0.4)], strict=True))
PROBE = jnp.asarray(np.random.default_rng(7).standard_normal(GRID.num_x + 1))


def outputs(a, d_s, d_l, q, L):
    """(Σ_n p_n c(x_n, −1), I_d): a random projection of the deposit, and I_d."""
    lam, pe = segjax.dimensionless(d_s, d_l, q, L, ScalingConstants.from_array(a))
    solution = segjax.solve(lam, pe, grid=GRID, warn=False)
    return jnp.stack([solution.deposit @ PROBE, solution.intensity], axis=-1)


def central_differences(a0, grid_outputs, h_relative=1e-5):
    """∂(outputs)/∂a by central differences, shape (conditions, 2, 5)."""
    h = h_relative * np.asarray(a0)
    columns = []
    for k in range(5):
        step = jnp.asarray(np.eye(5)[k] * h[k])
        columns.append((grid_outputs(a0 + step, *CONDITIONS)
                        - grid_outputs(a0 - step, *CONDITIONS)) / (2 * h[k]))
    return np.stack([np.asarray(c) for c in columns], axis=-1)


def assert_matches(ad, finite_difference):
    # ≤ 1e-6 relative to the largest derivative of each output (deposit probe, I_d).
    scale = np.max(np.abs(finite_difference), axis=(0, 2), keepdims=True)
    np.testing.assert_allclose(np.asarray(ad) / scale, finite_difference / scale, rtol=0,
                               atol=1e-6)


def test_gradients_through_vmap_match_central_differences():
    """grad(vmap): reverse mode over a batch of three conditions, as a fit differentiates."""
    a0 = jnp.asarray(PAPER)
    batched = jax.vmap(outputs, in_axes=(None, 0, 0, 0, 0))
    reverse_of_batch = jax.jacrev(lambda a: batched(a, *CONDITIONS))(a0)
    assert_matches(reverse_of_batch, central_differences(a0, jax.jit(outputs)))


@pytest.mark.slow
def test_per_condition_gradients_match_central_differences_and_grad_of_vmap():
    """vmap(grad): per-condition reverse-mode gradients; equal to grad(vmap) to rounding."""
    a0 = jnp.asarray(PAPER)
    batch_of_reverse = jax.vmap(jax.jacrev(outputs), in_axes=(None, 0, 0, 0, 0))(
        a0, *CONDITIONS)
    assert_matches(batch_of_reverse, central_differences(a0, jax.jit(outputs)))
    batched = jax.vmap(outputs, in_axes=(None, 0, 0, 0, 0))
    reverse_of_batch = jax.jacrev(lambda a: batched(a, *CONDITIONS))(a0)
    np.testing.assert_allclose(reverse_of_batch, batch_of_reverse, rtol=1e-12, atol=1e-14)


@pytest.mark.slow
def test_gradients_at_the_default_grid_with_safeguard_match_central_differences():
    def default_outputs(a, d_s, d_l, q, L):
        lam, pe = segjax.dimensionless(d_s, d_l, q, L, ScalingConstants.from_array(a))
        solution = segjax.solve(lam, pe, warn=False)
        probe = jnp.cos(3.0 * jnp.asarray(segjax.Grid().x_stations()))
        return jnp.stack([solution.deposit @ probe, solution.intensity], axis=-1)

    a0 = jnp.asarray(PAPER)
    reverse = jax.jacrev(lambda a: default_outputs(a, *CONDITIONS))(a0)
    per_condition = jax.vmap(jax.jacrev(default_outputs), in_axes=(None, 0, 0, 0, 0))(
        a0, *CONDITIONS)
    finite_difference = central_differences(a0, jax.jit(default_outputs))
    assert_matches(reverse, finite_difference)
    assert_matches(per_condition, finite_difference)


# -- recovery ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recovery_fits():
    before = compilations()["jacobian"]
    results = [fit(make_sets(seed), initial=START, grid=GRID, progress=False)
               for seed in (11, 12, 13)]
    assert compilations()["jacobian"] - before <= 1  # three fits, one compilation
    return results


def test_recovery_within_reported_standard_errors(recovery_fits):
    assert all(abs(s / t - 1) >= 0.3 for s, t in zip(START, TRUE, strict=True))
    z = []
    for result in recovery_fits:
        assert result.converged and result.determined
        fitted, error = np.array(result.constants), np.array(result.standard_errors)
        assert np.all(error / fitted < 0.2), "standard errors too loose to mean anything"
        z.append((fitted - np.array(TRUE)) / error)
    z = np.array(z)
    assert np.all(np.abs(z) < 3.0), z
    assert np.mean(z**2) < 3.0, z  # errors not underestimated as a whole


def test_result_holds_residuals_per_set_and_history(recovery_fits):
    result = recovery_fits[0]
    assert set(result.residuals) == {"deposit0", "deposit1", "deposit2", "deposit3", "delta",
                                     "D"}
    chi2 = sum(float(r @ r) for r in result.residuals.values())
    np.testing.assert_allclose(chi2, result.chi2, rtol=1e-12)
    np.testing.assert_allclose(result.loss, 0.5 * result.chi2, rtol=1e-15)
    loss = result.history["loss"]
    assert len(loss) == result.steps + 1 and loss[-1] < 0.05 * loss[0]
    assert np.all(np.diff(loss) <= 1e-9 * loss[0])  # the Armijo search never goes uphill
    np.testing.assert_allclose(result.history["constants"][0], np.array(START), rtol=1e-14)
    assert result.dof == 92 - 5


def test_restarts_are_reproducible_with_a_fixed_seed(recovery_fits):
    sets = make_sets(11)
    runs = [fit(sets, initial=START, grid=GRID, progress=False, restarts=2, seed=5)
            for _ in range(2)]
    np.testing.assert_array_equal(np.array(runs[0].constants), np.array(runs[1].constants))
    assert runs[0].loss <= recovery_fits[0].loss * (1 + 1e-9)


@pytest.mark.parametrize("bad, words", [
    ({"optimizer": "sgd"}, "optimizer must be one of"),
    ({"gradient": "sideways"}, "gradient must be one of"),
    ({"max_steps": 0}, "max_steps must be an integer >= 1"),
    ({"fixed": {"C_X": 1.0}}, "fixed names a constant that does not exist: 'C_X'"),
    ({"fixed": {"C_D": -1.0}}, "fixed['C_D'] must be a finite number > 0"),
    ({"fixed": list(segjax.CONSTANT_NAMES)}, "nothing is left to fit"),
    ({"initial": ScalingConstants(C_S=0.0)}, "initial.C_S must be in (0, inf); got 0.0"),
    ({"initial": ScalingConstants(beta_D=-1.0)}, "initial.beta_D must be in (0, inf)"),
    ({"initial": (0.26, 4.1, 0.35, 0.055, 1.42)}, "initial must be a segjax.ScalingConstants"),
    ({"on_ridge": "ignore"}, "on_ridge must be 'warn' or 'raise'"),
    ({"restarts": -1}, "restarts must be an integer >= 0"),
])
def test_bad_fit_arguments_name_the_parameter(bad, words):
    with pytest.raises(ValueError) as info:
        fit(kinematic_sets(0), grid=GRID, progress=False, **bad)
    assert words in str(info.value)


@pytest.mark.slow
def test_reverse_mode_fit_reaches_the_forward_mode_optimum(recovery_fits):
    result = fit(make_sets(11), initial=START, grid=GRID, progress=False, gradient="reverse",
                 tolerance=1e-12)
    np.testing.assert_allclose(np.array(result.constants), np.array(recovery_fits[0].constants),
                               rtol=1e-5)


# -- degeneracy -------------------------------------------------------------------------------
RIDGE = np.array([2.0, 1.0, 0.0, 3.0, 0.0])  # (log C_S, log C_δ, log β_δ, log C_D, log β_D)


@pytest.fixture(scope="module")
def deposits_only():
    sets = make_sets(11, kinematic=False)
    with pytest.warns(IdentifiabilityWarning, match="undetermined"):
        result = fit(sets, initial=START, grid=GRID, progress=False)
    return sets, result


def test_deposits_alone_report_the_213_direction(deposits_only):
    _, result = deposits_only
    ident = result.identifiability
    assert ident.rank == 4 and not result.determined
    assert ident.eigenvalues[0] < 1e-10 * ident.eigenvalues[-1]
    v = ident.eigenvectors[:, 0]
    expected = RIDGE / np.linalg.norm(RIDGE)
    angle = np.degrees(np.arccos(min(1.0, abs(v @ expected))))
    assert angle < 1.0, angle
    restricted = v[[0, 1, 3]] / np.linalg.norm(v[[0, 1, 3]])
    angle_213 = np.degrees(np.arccos(min(1.0, abs(restricted @ np.array([2, 1, 3]))
                                     / np.sqrt(14.0))))
    assert angle_213 < 1.0, angle_213
    errors = np.array(result.standard_errors)
    assert np.all(np.isinf(errors[[0, 1, 3]])) and np.all(np.isfinite(errors[[2, 4]]))
    # The point returned is the ridge point nearest the initial guess, not an arbitrary one.
    step = result.theta - np.log(np.array(START))
    np.testing.assert_allclose(step @ expected, 0.0, atol=1e-10)


def test_loss_is_invariant_along_the_ridge(deposits_only):
    sets, result = deposits_only
    problem, _ = build_problem(sets, GRID)

    def loss_at(theta):
        _, r, _ = residual_jacobian(jnp.asarray(theta), problem, grid=GRID)
        return 0.5 * float(jnp.sum(r * r))

    base = loss_at(result.theta)
    along = [loss_at(result.theta + t * RIDGE) for t in (-0.4, -0.1, 0.15, 0.4)]
    np.testing.assert_allclose(along, base, rtol=1e-12)
    across = loss_at(result.theta + 0.05 * np.array([1.0, -2.0, 0.0, 0.0, 0.0]))
    assert across > base + 1.0  # a direction off the ridge costs χ²


def test_ridge_can_raise_and_fixing_a_constant_breaks_it(deposits_only):
    sets, _ = deposits_only
    with pytest.raises(ValueError, match="undetermined"):
        fit(sets, initial=START, grid=GRID, progress=False, on_ridge="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        held = fit(sets, initial=START, fixed={"C_delta": TRUE.C_delta}, grid=GRID,
                   progress=False)
    assert held.determined and held.fixed == ("C_delta",)
    assert held.constants.C_delta == pytest.approx(TRUE.C_delta, rel=1e-14)
    assert held.standard_errors.C_delta == 0.0
    fitted, error = np.array(held.constants), np.array(held.standard_errors)
    free = [0, 2, 3, 4]
    assert np.all(np.abs(fitted[free] - np.array(TRUE)[free]) < 3.0 * error[free])


def test_intensity_uncertainty_is_finite_on_the_ridge_and_matches_the_delta_method(
        deposits_only):
    _, result = deposits_only
    d_s, d_l, q, L = (np.array(a) for a in zip(*DEPOSIT_CONDITIONS[:2], strict=True))
    value, std = intensity_uncertainty(result, d_s, d_l, q, L)
    assert np.all(np.isfinite(std)) and np.all(std > 0)
    # Delta method by hand: central differences in the free log-constants.
    free = list(result.free)
    h = 1e-5

    def intensity_at(theta):
        lam, pe = segjax.dimensionless(d_s, d_l, q, L, ScalingConstants(*np.exp(theta)))
        return np.asarray(segjax.intensity(lam, pe, grid=GRID, warn=False))

    np.testing.assert_allclose(value, intensity_at(result.theta), rtol=1e-12)
    gradient = np.stack([(intensity_at(result.theta + h * e) - intensity_at(result.theta - h * e))
                         / (2 * h) for e in np.eye(5)], axis=-1)
    assert np.max(np.abs(gradient @ RIDGE)) < 1e-6 * np.max(np.abs(gradient))
    covariance = result.covariance[np.ix_(free, free)]
    by_hand = np.sqrt(np.einsum("bi,ij,bj->b", gradient[:, free], covariance, gradient[:, free]))
    np.testing.assert_allclose(std, by_hand, rtol=1e-5)


def delta_of(constants, d_s, d_l, q):
    return segjax.kinematics(d_s, d_l, q, constants).delta


def test_delta_method_on_the_layer_depth_matches_the_closed_form(recovery_fits):
    # log δ = log C_δ + β_δ log Q + log d̄, so in θ = log-constants
    # var(log δ) = Σ_CC + 2 β_δ log Q Σ_Cβ + (β_δ log Q)² Σ_ββ.
    result = recovery_fits[0]
    d_s, d_l, q = 1e-3, 2e-3, np.geomspace(1e-4, 1e-2, 5)
    value, std = propagate_uncertainty(result, delta_of, d_s, d_l, q)
    d_mean = 0.5 * (d_s + d_l)
    slope = result.constants.beta_delta * np.log(q / np.sqrt(9.81 * d_mean**3))
    S = result.covariance
    closed = value * np.sqrt(S[1, 1] + 2 * slope * S[1, 2] + slope**2 * S[2, 2])
    np.testing.assert_allclose(std, closed, rtol=1e-10)


# -- compilation ------------------------------------------------------------------------------
def test_fifty_adam_steps_compile_once(recovery_fits):
    counts = compilations()
    solves = segjax._solve.TRACE_COUNT["solve"]
    with pytest.warns(RuntimeWarning, match="did not converge"):
        result = fit(make_sets(21), initial=START, grid=GRID, optimizer="adam", max_steps=50,
                     tolerance=1e-30, progress=False)
    assert result.steps == 50 and len(result.history["loss"]) == 51
    assert result.history["loss"][-1] < result.history["loss"][0]
    assert compilations()["update"] - counts["update"] == 1
    assert compilations()["jacobian"] - counts["jacobian"] <= 1
    assert segjax._solve.TRACE_COUNT["solve"] - solves <= 1
    counts = compilations()
    with pytest.warns(RuntimeWarning, match="did not converge"):
        fit(make_sets(22), initial=START, grid=GRID, optimizer="adam", max_steps=50,
            tolerance=1e-30, progress=False)
    assert compilations() == counts  # new data, same shapes: nothing is compiled again


# -- reports ----------------------------------------------------------------------------------
def kinematic_sets(seed):
    rng = np.random.default_rng(seed)
    sets = [synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q", x=FLOW_RATES,
                          uncertainty=sigma, constants=TRUE, rng=rng, grid=GRID)
            for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "5%"))]
    return sets


def test_report_is_written_once_and_replaced_only_when_told(tmp_path):
    sets = kinematic_sets(3)
    result = fit(sets, grid=GRID, progress=False)  # δ, D, |S| alone: no march, all determined
    assert result.determined
    json_path, png_path = write_report(result, sets, tmp_path)
    record = json.loads(json_path.read_text())
    assert png_path.stat().st_size > 10_000
    for name in segjax.CONSTANT_NAMES:
        np.testing.assert_allclose(record["constants"][name]["value"],
                                   getattr(result.constants, name), rtol=1e-15)
    assert record["identifiability"]["rank"] == 5
    assert [s["name"] for s in record["observation_sets"]] == ["delta", "D", "S"]
    before = (json_path.read_bytes(), png_path.read_bytes())
    with pytest.raises(FileExistsError, match="overwrite"):
        write_report(result, sets, tmp_path)
    assert (json_path.read_bytes(), png_path.read_bytes()) == before
    write_report(result, sets, tmp_path, overwrite=True, extra={"note": "second"})
    assert json.loads(json_path.read_text())["note"] == "second"


def test_lbfgs_fit_traces_the_model_once():
    """The L-BFGS line search evaluates its trials with the fit's compiled Jacobian: a fit of
    new shapes traces the march once (optax's own line search traced it a second time)."""
    sets = make_sets(31, kinematic=False)[:3]  # shapes no other test fits
    solves = segjax._solve.TRACE_COUNT["solve"]
    result = fit(sets, initial=START, grid=GRID, fixed=("C_delta", "C_D"), progress=False)
    assert segjax._solve.TRACE_COUNT["solve"] - solves == 1
    assert result.converged and result.history["loss"][-1] < 0.05 * result.history["loss"][0]


def test_report_curves_reuse_the_fits_compiled_jacobian(recovery_fits):
    from segjax.fitting._curves import model_with_uncertainty
    from segjax.fitting._report import _curve

    result, sets = recovery_fits[0], make_sets(11)
    templates = [_curve(s) for s in sets]
    counts, solves = compilations(), segjax._solve.TRACE_COUNT["solve"]
    value, std, _ = model_with_uncertainty(result, sets, templates)
    assert compilations() == counts and segjax._solve.TRACE_COUNT["solve"] == solves
    # The same numbers as one problem of the templates' own shapes (compiled anew).
    problem, _ = build_problem(templates, GRID)
    problem = problem._replace(observed=jnp.zeros_like(problem.observed),
                               sigma=jnp.ones_like(problem.sigma))
    J, r, _ = residual_jacobian(jnp.asarray(result.theta), problem, grid=GRID)
    np.testing.assert_allclose(value, np.asarray(r), rtol=1e-12, atol=1e-15)
    reference = propagate_uncertainty(
        result, lambda c, p: segjax.fitting.predictions(c, p, GRID), problem)[1]
    np.testing.assert_allclose(std, reference, rtol=1e-9)
    assert value.size > sum(s.num_points for s in sets)  # dense curves, more than the data


def test_refit_refuses_an_existing_report_before_any_work(tmp_path):
    (tmp_path / "fit_report.png").write_bytes(b"not mine")
    counts = compilations()
    with pytest.raises(FileExistsError, match="fit_report.png exists"):
        refit_shipped_data(tmp_path, quick=True, progress=False)
    assert (tmp_path / "fit_report.png").read_bytes() == b"not mine"
    assert not (tmp_path / "fit_report.json").exists()
    assert compilations() == counts


@pytest.mark.slow
def test_refit_shipped_data_quick_recovers_the_paper(tmp_path):
    result = refit_shipped_data(tmp_path, quick=True, progress=False)
    record = json.loads((tmp_path / "fit_report.json").read_text())
    assert result.determined and record["determined"]
    for name, paper, value, error in zip(segjax.CONSTANT_NAMES, PAPER, result.constants,
                                         result.standard_errors, strict=True):
        assert abs(value - paper) < 4 * error, name
    assert set(record["intensity_with_uncertainty"]) == {"fig7_R1.5", "fig7_R2"}


def test_line_search_backtracks_and_recovers_from_an_ascent_direction():
    """Armijo backtracking on ℓ = ½|θ|²: a too-long step is halved until ℓ falls enough, and a
    direction that does not descend (a stale curvature pair) is replaced by −∇ℓ."""
    from segjax.fitting._optimize import ARMIJO, _line_search

    def evaluate(theta):
        return 0.5 * float(theta @ theta), theta.copy(), None

    theta = np.array([1.0, -2.0])
    value, g, _ = evaluate(theta)
    for direction in (-8.0 * g, 0.3 * g):  # overshooting descent; ascent
        new, (new_value, new_g, _), accepted = _line_search(theta, value, g, direction,
                                                            evaluate)
        assert accepted
        assert new_value < value
        step = new - theta
        assert new_value <= value + ARMIJO * float(g @ step) + 1e-15
        np.testing.assert_allclose(new_g, new)  # the accepted trial's own evaluation


def test_deposit_observations_on_stations_per_heap():
    """With grading 'front' the model interpolates each heap's deposit on its own stations."""
    sets = make_sets(11, kinematic=False)
    grid = segjax.Grid(num_x=48, num_z=24, grading="front")
    problem, layout = build_problem(sets, grid)
    model = np.asarray(segjax.fitting._loss.predictions(ScalingConstants(), problem, grid))
    checked = 0
    by_name = {s.name: s for s in sets}
    for name, kind, where in zip(layout.names, layout.kinds, layout.slices, strict=True):
        if kind != "deposit":
            continue
        s = by_name[name]
        d_s, d_l, q, L = s.control_parameters()
        lam, pe = segjax.dimensionless(d_s[0], d_l[0], q[0], L[0], ScalingConstants())
        solution = segjax.solve(lam, pe, c0=s.c0, grid=grid, warn=False)
        expected = np.interp(s.x, np.asarray(solution.x), np.asarray(solution.deposit))
        if s.species == "large":
            expected = 1.0 - expected
        np.testing.assert_allclose(model[where], expected, rtol=0, atol=1e-12)
        checked += 1
    assert checked >= 2


def test_a_flat_direction_that_is_no_symmetry_keeps_the_optimum():
    """Two D values leave three directions of the five constants undetermined, but D depends
    on β_δ and β_D through Q^β: the flat directions at the optimum are curved. Moving the
    optimum along them back to the initial guess (what is right on the exact
    (a² C_S, a C_δ, a³ C_D) ridge) raised χ² from 1e-12 to 6.5, and the fit returned a point
    that did not fit its data. The optimiser's point is kept, and said so."""
    sets = [synthetic_set("D", "D", {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                          x=np.array([8e-4, 3e-3]), uncertainty="5%", rng=None)]
    initial = segjax.PAPER_CONSTANTS._replace(C_D=0.2, beta_D=0.8, beta_delta=0.6)
    with pytest.warns(IdentifiabilityWarning, match=r"determine only 2 of the 5 .* Returned: "
                                                    r"the optimiser's point"):
        result = segjax.fit(sets, initial=initial, progress=False)
    assert result.chi2 < 1e-6 and not result.determined


def test_intensity_uncertainty_refuses_a_feed_outside_the_unit_interval(recovery_fits):
    """c0 = 1.5 returned NaN with a standard error of 0: a confident nothing."""
    result = recovery_fits[0]
    with pytest.raises(ValueError, match="c0 must be in"):
        intensity_uncertainty(result, 1e-3, 2e-3, 8.2e-4, 0.5, c0=1.5)


def test_a_negative_seed_is_named():
    """It was NumPy's 'expected non-negative integer', after the data had loaded."""
    with pytest.raises(ValueError, match="seed must be an integer >= 0; got -1"):
        fit([], seed=-1)


def test_switches_that_are_not_true_or_false_are_refused(tmp_path):
    """Any truthy value was a True: overwrite="no" replaced an existing report (write_report,
    write_posterior_report, refit_shipped_data), quick="no" made a quick fit,
    scale_by_chi2="yes" and check="no" were taken; sample_posterior took seed=-1, which fit
    refuses."""
    from segjax.fitting import write_posterior_report

    sets = kinematic_sets(0)
    for bad in ({"scale_by_chi2": "yes"}, {"progress": "no"}):
        (name, value), = bad.items()
        with pytest.raises(ValueError, match=f"{name} must be True or False; got {value!r}"):
            fit(sets, grid=GRID, **{"progress": False, **bad})
    mine = tmp_path / "fit_report.json"
    mine.write_text("mine")
    calls = [lambda: refit_shipped_data(tmp_path, overwrite="no", progress=False),
             lambda: write_report(None, sets, tmp_path, overwrite="no"),
             lambda: write_posterior_report(None, sets, tmp_path, overwrite="no")]
    for call in calls:
        with pytest.raises(ValueError, match="overwrite must be True or False; got 'no'"):
            call()
    assert mine.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == [
        "fit_report.json"]
    with pytest.raises(ValueError, match="quick must be True or False; got 'yes'"):
        refit_shipped_data(tmp_path / "new", quick="yes", progress=False)
    pytest.importorskip("blackjax")
    from segjax.fitting import sample_posterior

    for bad, match in (({"seed": -1}, "seed must be an integer >= 0; got -1"),
                       ({"check": "no"}, "check must be True or False; got 'no'"),
                       ({"progress": 1}, "progress must be True or False; got 1")):
        with pytest.raises(ValueError, match=match):
            sample_posterior(sets, **bad)


def test_a_held_constant_that_is_not_a_number_is_named():
    """fixed={"C_S": "x"} was NumPy's TypeError from isfinite; True was held at 1."""
    for value in ("x", True):
        with pytest.raises(ValueError, match=rf"fixed\['C_S'\] must be a finite number > 0; "
                                             rf"got {value!r}"):
            fit(kinematic_sets(0), grid=GRID, fixed={"C_S": value}, progress=False)


_CONDITIONS = {"d_s": 1e-3, "d_l": 2e-3, "q": 8e-4}


@pytest.mark.parametrize("change, match", [
    (dict(values=np.array([0.01, 0.02]), sigma=0.001),
     "without a sweep a delta set is a single value; got 2 values"),  # IndexError in _loss
    (dict(kind="intensity", conditions={"d_s": 1e-3, "d_l": 2e-3, "L": 0.5}, sweep="v_r",
          values=np.array([0.5, 0.5]), sigma=np.array([0.01, 0.01])),
     "sweep 'v_r' needs x, the swept values"),  # a TypeError
    (dict(x=np.array([8e-4])), "x holds swept values but sweep is None"),
    (dict(kind="deposit", x=np.array([0.1, 0.5]), values=np.array([0.5, 0.5]),
          sigma=np.array([0.01, 0.01])),
     "conditions lack 'L'; they need d_s, d_l, L"),  # "the misfit is not finite"
    (dict(sigma=np.array([1e-320])),
     r"sigma must be > 0 and at least 1e-15 × \|value\|: .*got 1e-320 at index 0"),  # same
    (dict(conditions={**_CONDITIONS, "q": True}),
     r"conditions\['q'\] must be a single number \(SI: m²/s; True and False are switches"),
    (dict(conditions={**_CONDITIONS, "foo": 1}), "conditions: unknown condition 'foo'"),
    (dict(conditions={**_CONDITIONS, "d_s": "1 mm"}),
     r"conditions\['d_s'\] must be a single number \(SI: m; a string with a unit such as "
     r"'1 mm' is read from sidecar files only\); got '1 mm'"),  # "could not convert string"
    (dict(conditions={**_CONDITIONS, "v_r": 1e-3, "L": 0.5}),
     r"conditions: give exactly one of q, v_r, m_dot \(found \['q', 'v_r'\]\)"),
    (dict(conditions={"d_s": 1e-3, "d_l": 2e-3, "L": 0.5, "m_dot": 0.01}),
     "conditions lack 'rho': m_dot needs rho, f, T and W"),
])
def test_bad_observation_sets_built_in_python_are_named(change, match):
    """Each passed the checks of a set built in Python and failed deep in the fit, or was
    fitted (q = True as 1 m²/s, an unknown condition ignored)."""
    from segjax.fitting import ObservationSet

    bad = ObservationSet(**{**dict(name="a", kind="delta", conditions=_CONDITIONS, sweep=None,
                                   x=None, values=np.array([0.01]), sigma=np.array([0.001])),
                            **change})
    other = ObservationSet(name="s", kind="S", conditions=_CONDITIONS, sweep=None, x=None,
                           values=np.array([1.8e-4]), sigma=np.array([1e-5]))
    with pytest.raises(ValueError, match=f"observation set 'a': {match}"):
        fit([bad, other], grid=segjax.Grid(num_x=24, num_z=12), max_steps=1, progress=False)


def test_observation_sets_of_one_name_are_refused():
    """Two sets named 's' were fitted, and the second's residuals replaced the first's."""
    import dataclasses

    sets = kinematic_sets(0)
    with pytest.raises(ValueError, match=r"distinct names; repeated: \['delta'\] \(2 sets"):
        fit([*sets, dataclasses.replace(sets[1], name="delta")], grid=GRID, progress=False)


def test_a_report_that_cannot_be_written_as_asked_is_refused_before_any_work(tmp_path):
    """extra={"constants": 3} replaced the report's constants; the sets of another fit (a
    set left out) raised KeyError of its name; a file as the folder FileExistsError from
    mkdir; extra={"x": object()} a TypeError after the folder was made, left empty; a folder
    or a dangling link where a report file goes failed after the model curves."""
    from segjax.fitting._report import REPORT_KEYS

    sets = kinematic_sets(3)
    result = fit(sets, grid=GRID, progress=False)
    new = tmp_path / "new"
    for options, match in [
        (dict(extra={"note": "mine", "constants": 3}),
         r"extra would replace the report's own entries \['constants'\]"),
        (dict(extra={"x": object()}), r"extra\['x'\] cannot be written as JSON"),
        (dict(extra=[("note", 1)]), "extra must be a dict"),
        (dict(sets=sets[:1]), r"sets must be the 3 observation sets of the fit \(delta, D, S\); "
                              r"missing \['D', 'S'\]"),
        (dict(out_dir=tmp_path / "afile"), r"out_dir '.*afile' exists and is not a folder"),
        (dict(out_dir=tmp_path / "afile" / "sub"), r"'.*afile' exists and is not a folder"),
    ]:
        (tmp_path / "afile").write_text("mine")
        arguments = {"sets": sets, "out_dir": new, **options}
        with pytest.raises(ValueError, match=match):
            write_report(result, arguments.pop("sets"), arguments.pop("out_dir"), **arguments)
        assert not new.exists(), options
    (tmp_path / "folder" / "fit_report.json").mkdir(parents=True)
    (tmp_path / "link").mkdir()
    (tmp_path / "link" / "fit_report.png").symlink_to(tmp_path / "gone.png")
    for out, match in (("folder", "fit_report.json is a folder where the report writes a file"),
                       ("link", "fit_report.png is a link to a missing file")):
        for overwrite in (False, True):
            with pytest.raises(ValueError, match=match):
                write_report(result, sets, tmp_path / out, overwrite=overwrite)
    record = json.loads(write_report(result, sets, new, extra={"note": 1})[0].read_text())
    assert set(record) == set(REPORT_KEYS) - {"intensity_with_uncertainty"} | {"note"}
