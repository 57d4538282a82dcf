"""Stability of the solver on the corners and the stiffest points of the (Λ, Pe) atlas.

A slice of ``benchmarks/stability_atlas.py``: at Λ ∈ {1e-4, 1e3} × Pe ∈ {1e-2, 1e5} and at the
stiff points (30, 1000) and (100, 1e4), on the default grid ``segjax.Grid()``, the solution of

    ∂x(u c) + ∂z [w c − Λ h c (1 − c) − (1/Pe) ∂z c] = 0,   c(0, z) = c0,

must be finite, stay in [0, 1] (a concentration), conserve mass exactly with the solver's own
weights (Σ_n w_n c(x_n, −1) = c0: every small grain fed in is deposited), have finite
gradients ∂I_d/∂Λ, ∂I_d/∂Pe, and flag every point where its I_d is off by more than 1e-3.

The slow test checks the default grid's accuracy claim, |I_d(default) − I_d(fine)| ≤ 1e-3, over
the paper's physical range (glass spheres, d 0.5–4 mm, 1 < R < 3, v_r 0.1–100 mm/s,
L 0.1–30 m), where Λ·Pe ≈ 2–40.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax
from segjax import Grid

C0 = 0.5
POINTS = [(1e-4, 1e-2), (1e-4, 1e5), (1e3, 1e-2), (1e3, 1e5), (30.0, 1000.0), (100.0, 1e4)]
IDS = [f"lam={lam:g}-pe={pe:g}" for lam, pe in POINTS]
LAM = np.array([p[0] for p in POINTS])
PE = np.array([p[1] for p in POINTS])
BOUND_TOL = 1e-9
MASS_TOL = 1e-10
ACCURACY = 1e-3


def finer(grid: Grid, factor: int) -> Grid:
    return dataclasses.replace(grid, num_x=factor * grid.num_x, num_z=factor * grid.num_z)


@pytest.fixture(scope="module")
def solution():
    return segjax.solve(LAM, PE, c0=C0, grid=Grid(), return_field=True, warn=False)


@pytest.fixture(scope="module")
def gradients():
    def single(lam, pe):
        return segjax.intensity(lam, pe, c0=C0, grid=Grid(), warn=False)

    # jit around the vmapped gradient: one compiled program instead of op-by-op dispatch.
    grad = jax.jit(jax.vmap(jax.grad(single, argnums=(0, 1))))
    g_lam, g_pe = grad(jnp.asarray(LAM), jnp.asarray(PE))
    return np.asarray(g_lam), np.asarray(g_pe)


@pytest.mark.parametrize("index", range(len(POINTS)), ids=IDS)
def test_finite(solution, index):
    for name in ("field", "deposit", "weights", "intensity"):
        values = np.asarray(getattr(solution, name)[index])
        assert np.all(np.isfinite(values)), f"{name} has non-finite entries at {POINTS[index]}"


@pytest.mark.parametrize("index", range(len(POINTS)), ids=IDS)
def test_field_is_a_concentration(solution, index):
    field = np.asarray(solution.field[index])
    below, above = float(-np.min(field)), float(np.max(field) - 1.0)
    assert below <= BOUND_TOL and above <= BOUND_TOL, (
        f"field leaves [0, 1] at {POINTS[index]}: min {np.min(field):.3g}, "
        f"max {np.max(field):.3g}")


@pytest.mark.parametrize("index", range(len(POINTS)), ids=IDS)
def test_mass_balance(solution, index):
    deposited = np.sum(np.asarray(solution.weights[index]) * np.asarray(solution.deposit[index]))
    np.testing.assert_allclose(deposited, C0, rtol=0, atol=MASS_TOL,
                               err_msg=f"mass balance at {POINTS[index]}")


@pytest.mark.parametrize("index", range(len(POINTS)), ids=IDS)
def test_gradients_finite(gradients, index):
    g_lam, g_pe = gradients
    assert np.isfinite(g_lam[index]) and np.isfinite(g_pe[index]), (
        f"dI_d/dlam = {g_lam[index]}, dI_d/dpe = {g_pe[index]} at {POINTS[index]}")


def test_large_errors_are_flagged(solution):
    """No silent wrong number: where the default grid's I_d differs from a 4× finer grid's by
    more than 1e-3, ``status.resolved`` must be false."""
    fine = segjax.intensity(LAM, PE, c0=C0, grid=finer(Grid(), 4), warn=False)
    error = np.abs(np.asarray(solution.intensity) - np.asarray(fine))
    resolved = np.asarray(solution.status.resolved)
    silent = [(POINTS[i], float(error[i])) for i in range(len(POINTS))
              if resolved[i] and not error[i] <= ACCURACY]
    assert not silent, f"unflagged I_d errors above {ACCURACY:g}: {silent}"


def physical_sample(count=40, seed=2015):
    """Glass spheres across the paper's range, plus the 16 corners of (d_s, R, v_r, L)."""
    rng = np.random.default_rng(seed)
    ratio = np.exp(rng.uniform(np.log(1.05), np.log(2.95), count))
    d_s = np.exp(rng.uniform(np.log(0.5e-3), np.log(4e-3 / ratio)))
    v_r = np.exp(rng.uniform(np.log(1e-4), np.log(0.1), count))
    length = np.exp(rng.uniform(np.log(0.1), np.log(30.0), count))
    corners = np.array(np.meshgrid([1.05, 2.95], [0.0, 1.0], [1e-4, 0.1], [0.1, 30.0],
                                   indexing="ij")).reshape(4, -1)
    corner_ratio = corners[0]
    corner_ds = np.where(corners[1] == 0.0, 0.5e-3, 4e-3 / corner_ratio)
    ratio = np.concatenate([ratio, corner_ratio])
    d_s = np.concatenate([d_s, corner_ds])
    v_r = np.concatenate([v_r, corners[2]])
    length = np.concatenate([length, corners[3]])
    q = segjax.flow_rate_from_rise_velocity(v_r, length)
    lam, pe = segjax.dimensionless(d_s, d_s * ratio, q, length)
    return np.asarray(lam), np.asarray(pe)


@pytest.mark.slow
def test_default_grid_accuracy_over_physical_range():
    lam, pe = physical_sample()
    default = np.asarray(segjax.intensity(lam, pe, c0=C0, grid=Grid(), warn=False))
    fine = np.asarray(segjax.intensity(lam, pe, c0=C0, grid=finer(Grid(), 8), warn=False))
    worst = int(np.argmax(np.abs(default - fine)))
    np.testing.assert_allclose(
        default, fine, rtol=0, atol=ACCURACY,
        err_msg=f"worst at lam={lam[worst]:.4g}, pe={pe[worst]:.4g} (lam*pe="
                f"{lam[worst] * pe[worst]:.3g})")


# Points of the (Λ, Pe) plane where the default grid passed every other criterion of
# ``resolved`` (cell Péclet 1.6–2.0, no fallback, Newton converged) yet was off by 1.1–1.2e-3:
# the x stations were too few for the deposit's front (benchmarks/plane.py, 40 × 40).
X_LIMITED = [(1.13, 28.9), (0.554, 58.8), (0.889, 34.6),
             (0.517947467923121, 51.7947467923121)]  # jump 0.099, off by 1.02e-3 (feeds.py)


def test_front_crossing_too_few_stations_is_flagged():
    """Where the deposit jumps by more than ``DEPOSIT_JUMP_LIMIT`` between stations, resolved
    is false; and at the x-limited points above, the flag is false or the value within 1e-3 of
    a Richardson-extrapolated 1024 × 384 solve."""
    lam, pe = (np.array(a) for a in zip(*X_LIMITED, strict=True))
    solution = segjax.solve(lam, pe, c0=C0, warn=False)
    jump = np.max(np.abs(np.diff(np.asarray(solution.deposit), axis=-1)), axis=-1)
    np.testing.assert_allclose(np.asarray(solution.status.deposit_jump), jump, rtol=1e-12)
    resolved = np.asarray(solution.status.resolved)
    assert not np.any(resolved & (jump > segjax._solve.DEPOSIT_JUMP_LIMIT))
    assert np.all(np.asarray(solution.status.deposit_jump_limit)
                  == segjax._solve.DEPOSIT_JUMP_LIMIT)  # c0 = 1/2: the rising half
    reference = segjax.intensity(lam, pe, c0=C0, grid=Grid.accurate(), richardson=True,
                                 warn=False)
    error = np.abs(np.asarray(solution.intensity) - np.asarray(reference))
    silent = [(X_LIMITED[i], float(error[i])) for i in range(len(X_LIMITED))
              if resolved[i] and not error[i] <= ACCURACY]
    assert not silent, f"unflagged I_d errors above {ACCURACY:g}: {silent}"


def test_deposit_jump_of_the_fitted_march_counts_stage_points():
    """TR-BDF2 returns the deposit at stations and stage points: the status's jump is the
    largest change between consecutive ones."""
    grid = Grid(flux="fitted", scheme="tr_bdf2")
    solution = segjax.solve(np.array([1.0, 3.0]), np.array([30.0, 50.0]), c0=C0, grid=grid,
                            warn=False)
    jump = np.max(np.abs(np.diff(np.asarray(solution.deposit), axis=-1)), axis=-1)
    np.testing.assert_allclose(np.asarray(solution.status.deposit_jump), jump, rtol=1e-12)


# Default-grid points that the status called resolved when the jump limit did not depend on
# the feed, yet off by 1.4e-3 (c0 = 0.8) and 2.1e-3 (c0 = 0.9) in I_d: where the rising species
# is a minority its deposit at the end wall is a short stretch (status_derivatives.py --c0).
MINORITY_RISING = [(0.889, 20.3, 0.8), (0.702, 24.2, 0.9), (0.346, 49.2, 0.9)]


def test_a_minority_rising_species_tightens_the_jump_limit():
    """At these points resolved is now false, or the value within 1e-3 of a Richardson-
    extrapolated 1024 × 384 solve; the same limit holds for the large-particle equation of
    the mirrored feed (the species that rises is what counts), and for c0 ≤ 1/2 it is
    ``DEPOSIT_JUMP_LIMIT``."""
    lam, pe, c0 = (np.array(a) for a in zip(*MINORITY_RISING, strict=True))
    status = segjax.intensity(lam, pe, c0=c0, return_status=True, warn=False)[1]
    value = segjax.intensity(lam, pe, c0=c0, warn=False)
    reference = segjax.intensity(lam, pe, c0=c0, grid=Grid.accurate(), richardson=True,
                                 warn=False)
    resolved = np.asarray(status.resolved)
    error = np.abs(np.asarray(value) - np.asarray(reference))
    assert np.all(error > ACCURACY)  # what the old limit let through
    assert not resolved.any()
    limit = np.asarray(status.deposit_jump_limit)
    np.testing.assert_allclose(limit, segjax._solve.DEPOSIT_JUMP_LIMIT * np.sqrt(2.0 * (1.0 - c0)),
                               rtol=1e-12)
    mirrored = segjax.intensity(lam, pe, c0=1.0 - c0, species="large", return_status=True,
                                warn=False)[1]
    np.testing.assert_allclose(np.asarray(mirrored.deposit_jump_limit), limit, rtol=1e-12)
    half = segjax.intensity(lam, pe, c0=np.array([0.5, 0.3, 0.1]), return_status=True,
                            warn=False)[1]
    assert np.all(np.asarray(half.deposit_jump_limit) == segjax._solve.DEPOSIT_JUMP_LIMIT)


FINE_Z_CELLS = [(30.0, 100.0), (79.0, 100.0)]


@pytest.mark.parametrize("grid", [Grid(num_z=384),
                                  Grid(num_z=384, flux="fitted", scheme="tr_bdf2")],
                         ids=["capped-cn", "fitted-tr_bdf2"])
def test_strong_segregation_on_fine_z_cells_stays_bounded(grid):
    """96 × 384 at Λ = 30 and 79, Pe = 100: Λ h Δx / Δz ≫ 1, where Newton from the previous
    column cycles or diverges, the backward-Euler retry's too (before the continuation in
    the step length: I_d = 1.13 and 1.74, fields outside [0, 1] by 20 and 88, returned with
    a warning). Now every step converges, the field stays a concentration, the deposit keeps
    its mass, and I_d lies between the default grid's value and 1 (it rises with num_z
    towards the converged ≈ 0.999)."""
    lam, pe = (np.array(a) for a in zip(*FINE_Z_CELLS, strict=True))
    solution = segjax.solve(lam, pe, c0=C0, grid=grid, warn=False)
    status = solution.status
    assert np.all(np.asarray(status.converged))
    assert np.all(np.asarray(status.bound_violation) <= BOUND_TOL)
    deposited = np.sum(np.asarray(solution.weights) * np.asarray(solution.deposit), axis=-1)
    np.testing.assert_allclose(deposited, C0, rtol=0, atol=MASS_TOL)
    value = np.asarray(segjax.intensity(lam, pe, c0=C0, grid=grid, warn=False))
    default = np.asarray(segjax.intensity(lam, pe, c0=C0, warn=False))
    assert np.all((default < value) & (value <= 1.0)), (default, value)


def test_start_up_steps_are_checked():
    """The two backward-Euler start-up steps of Crank–Nicolson were never checked: at
    (Λ, Pe) = (79, 100) on the default grid the first step's Newton iteration stopped at an
    increment of 6e-5 (tolerance 1e-6), at 15 % of the 40 × 40 (Λ, Pe) plane somewhere.
    Now it is redone like any rejected step."""
    status = segjax.intensity(79.0, 100.0, c0=C0, return_status=True, warn=False)[1]
    assert bool(status.converged)
    assert float(status.newton_increment) <= Grid().tolerances()[1]


def test_steps_solved_by_continuation_keep_their_derivative():
    """At (Λ, Pe) = (30, 100) on 96 × 384 steps are solved by continuation in the step
    length; the column it returns is the backward-Euler root, so ``jax.grad`` (the implicit
    derivative of that root) agrees with central differences of the same grid."""
    grid = Grid(num_z=384)

    def value(lam, pe):
        return segjax.intensity(lam, pe, c0=C0, grid=grid, warn=False)

    d_lam, d_pe = jax.grad(value, argnums=(0, 1))(30.0, 100.0)
    step = 1e-4
    fd_lam = (value(30.0 * (1 + step), 100.0) - value(30.0 * (1 - step), 100.0)) / (60.0 * step)
    fd_pe = (value(30.0, 100.0 * (1 + step)) - value(30.0, 100.0 * (1 - step))) / (200.0 * step)
    np.testing.assert_allclose(float(d_lam), float(fd_lam), rtol=1e-6)
    np.testing.assert_allclose(float(d_pe), float(fd_pe), rtol=1e-6)


def test_the_default_grid_stays_bounded_at_a_minority_rising_feed():
    """At c0 = 0.9 the stability atlas's corner Λ = 1e3 left [0, 1] by up to 3.0 on the
    default grid (its backward-Euler retries did not converge; 21 of 144 points of the atlas's
    range, all flagged, `benchmarks/grid_robustness.py`): now bounded and converged."""
    lam, pe = np.array([1e3, 1e3, 231.0]), np.array([3.51, 15.2, 285.0])
    solution = segjax.solve(lam, pe, c0=0.9, warn=False, return_field=True)
    field = np.asarray(solution.field)
    assert np.all(np.asarray(solution.status.converged))
    assert -BOUND_TOL <= field.min() and field.max() <= 1.0 + BOUND_TOL
    deposited = np.sum(np.asarray(solution.weights) * np.asarray(solution.deposit), axis=-1)
    np.testing.assert_allclose(deposited, 0.9, rtol=0, atol=MASS_TOL)


DIFFUSION_DOMINATED = [(0.0143, 1.27e4, 0.99), (0.00412, 6.61e4, 0.9)]


@pytest.mark.parametrize("lam, pe, c0", DIFFUSION_DOMINATED)
def test_diffusion_dominated_points_are_warned_about(lam, pe, c0):
    """At cell Péclet 130–690 the default grid is off by more than 1e-3 (against 384 × 192,
    itself still too diffusive there) while 3 |I_h − I_2h| stays below 1e-3: the warning was
    silent. It now reports where the numerical diffusion dominates."""
    with pytest.warns(UserWarning, match="numerical diffusion exceeds 1/Pe"):
        value = segjax.intensity(lam, pe, c0=c0)
    finer = segjax.intensity(lam, pe, c0=c0, grid=Grid(num_x=384, num_z=192), warn=False)
    half = segjax.intensity(lam, pe, c0=c0, grid=Grid().coarsened(), warn=False)
    assert abs(float(value) - float(finer)) > ACCURACY
    assert 3.0 * abs(float(value) - float(half)) < ACCURACY  # what the old rule looked at


def test_the_default_grid_is_smooth_where_a_newton_only_retry_would_jump():
    """On fixed nodes every rejected step is redone by backward Euler, including the steps whose
    Newton iteration alone had not converged. Continued by Crank–Nicolson instead, as on moving
    nodes, such a step converges for some Λ and not for others: at (438, 0.273) the fallback
    count went 41 → 45 within a relative change of 1e-4 in Λ, and I_d jumped by 3.4e-4. The
    atlas's central differences (relative step 1e-4) then missed jax.grad by 100 %. Here they
    must agree to 1 %."""
    lam, pe = 437.5479375074189, 0.2728333376486768  # a point of the 40 × 40 atlas
    step = 1e-4
    lams = jnp.array([lam * (1 - step), lam, lam * (1 + step)])
    values, status = segjax.intensity(lams, jnp.full(3, pe), warn=False, return_status=True)
    assert len(set(np.asarray(status.fallback_steps).tolist())) == 1
    central = float(values[2] - values[0]) / (2 * step * lam)
    derivative = float(jax.grad(lambda a: segjax.intensity(a, pe, warn=False))(lam))
    assert abs(derivative - central) <= 0.01 * abs(derivative), (derivative, central)
