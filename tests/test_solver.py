"""The forward model against exact properties: conservation, Λ = 0, bounds, symmetry,
the zero-flux column, convergence order, gradients, compile-once, bad input."""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import segjax
from segjax._flow import AMPLITUDE, SHEAR_DECAY, column_geometry, streamwise_profile
from segjax._numerics import Column, Physics, face_flux

SMALL = segjax.Grid(num_x=48, num_z=24)


def test_mass_balance_many_cases():
    rng = np.random.default_rng(1)
    lam = np.concatenate([10 ** rng.uniform(-3, 2, 40), [30.0, 100.0, -5.0, 0.0]])
    pe = np.concatenate([10 ** rng.uniform(-1, 3, 40), [1000.0, 1e4, 50.0, 10.0]])
    c0 = np.concatenate([rng.uniform(0.05, 0.95, 40), [0.5, 0.3, 0.7, 0.5]])
    sol = segjax.solve(lam, pe, c0=c0, warn=False)
    deposited = np.sum(np.asarray(sol.weights) * np.asarray(sol.deposit), axis=-1)
    np.testing.assert_allclose(deposited, c0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(sol.weights).sum(-1), 1.0, atol=1e-14)


def test_lambda_zero_is_uniform():
    for pe in (0.1, 10.0, 1e4):
        sol = segjax.solve(0.0, pe, c0=0.3, return_field=True)
        np.testing.assert_allclose(np.asarray(sol.field), 0.3, rtol=0, atol=1e-15)
        assert abs(float(sol.intensity)) < 1e-28


@pytest.mark.parametrize("lam, pe", [(0.83, 19.4), (3.0, 50.0), (30.0, 1000.0), (100.0, 1e4)])
def test_field_bounded_and_intensity_in_unit_interval(lam, pe):
    sol = segjax.solve(lam, pe, return_field=True, warn=False)
    field = np.asarray(sol.field)
    assert np.all(np.isfinite(field))
    assert field.min() >= -1e-9 and field.max() <= 1 + 1e-9
    assert 0.0 <= float(sol.intensity) <= 1.0
    assert float(sol.status.bound_violation) <= 1e-9


def test_stiff_case_is_flagged_not_silent():
    # ... and the advice names the preset that resolves it (Grid.accurate() does not).
    with pytest.warns(UserWarning, match=r"does not resolve.*Grid\.stiff\(\) where"):
        segjax.intensity(30.0, 1000.0)
    _, status = segjax.intensity(30.0, 1000.0, return_status=True, warn=False)
    assert not bool(status.resolved)


def _unresolved_warning(call):
    with pytest.warns(UserWarning, match="does not resolve") as caught:
        call()
    return " ".join(str(w.message) for w in caught)


def test_unresolved_intensity_names_the_table_only_where_it_reaches():
    # I_d alone, inside the table's domain: the warning names the table (with the count of
    # reported cases there); the large species is read through its feed (1 − 0.8 = 0.2 is in
    # [0.1, 0.9]). solve() returns a deposit the table does not hold, and a heap outside the
    # domain gains nothing from it: no hint there.
    lam, pe = np.array([1.0, 300.0]), np.array([300.0, 3e3])
    text = _unresolved_warning(lambda: segjax.intensity(lam, pe))
    assert "segjax.tabulated_intensity" in text and "1 of the 2 case(s)" in text
    text = _unresolved_warning(lambda: segjax.intensity(1.0, 300.0, c0=0.8, species="large"))
    assert "1 of the 1 case(s)" in text
    assert "tabulated_intensity" not in _unresolved_warning(lambda: segjax.solve(1.0, 300.0))
    assert "tabulated_intensity" not in _unresolved_warning(
        lambda: segjax.intensity(300.0, 3e3))
    assert "tabulated_intensity" not in _unresolved_warning(
        lambda: segjax.intensity(1.0, 300.0, c0=0.95))


def test_field_outside_bounds_is_not_resolved():
    # Without the safeguard no step is checked: at c0 = 0.01 Crank–Nicolson undershoots
    # (c ≈ −9e-7) where every other criterion passes (cell Péclet 0.97, Newton converged,
    # deposit jump 9e-3). The status must not call that field resolved; the same point with
    # the safeguard redoes the step, and a field within bounds stays resolved.
    lam, pe = 7.8476, 2.0691
    _, status = segjax.intensity(lam, pe, c0=0.01, grid=segjax.Grid(safeguard=False),
                                 return_status=True, warn=False)
    assert float(status.bound_violation) > 1e-7 > float(status.bound_limit)
    assert bool(status.converged) and float(status.cell_peclet) <= 2.0
    assert float(status.deposit_jump) <= float(status.deposit_jump_limit)
    assert not bool(status.resolved)
    with pytest.warns(UserWarning, match=r"field outside \[0, 1\] by up to 8\.9e-07"):
        segjax.intensity(lam, pe, c0=0.01, grid=segjax.Grid(safeguard=False))
    _, kept = segjax.intensity(0.83, 19.4, grid=segjax.Grid(safeguard=False),
                               return_status=True, warn=False)
    assert float(kept.bound_violation) <= float(kept.bound_limit) and bool(kept.resolved)


def test_species_symmetry():
    # The large-particle equation with c0 → 1 − c0 gives 1 − (small-particle deposit).
    for lam, pe, c0 in [(0.83, 19.4, 0.5), (2.0, 8.0, 0.3), (0.2, 100.0, 0.8)]:
        small = segjax.solve(lam, pe, c0=c0, grid=SMALL, return_field=True, warn=False)
        large = segjax.solve(lam, pe, c0=1 - c0, species="large", grid=SMALL, return_field=True,
                             warn=False)
        np.testing.assert_allclose(np.asarray(large.field), 1 - np.asarray(small.field),
                                   atol=1e-13)
        np.testing.assert_allclose(float(large.intensity), float(small.intensity), atol=1e-13)
        signed = segjax.solve(-lam, pe, c0=1 - c0, grid=SMALL, warn=False)
        np.testing.assert_allclose(np.asarray(signed.deposit), np.asarray(large.deposit),
                                   atol=1e-15)


def _zero_flux_profile(num_z, lam, pe, c_bottom):
    """March F_f(c_i, c_{i+1}) = 0 upwards with the solver's face flux, w switched off."""
    geometry = column_geometry(num_z)
    column = dataclasses.replace(Column.from_geometry(geometry, jnp.float64),
                                 w_faces=jnp.zeros(num_z), w_bottom=jnp.zeros(()))
    physics = Physics(lam=jnp.asarray(lam), inv_pe=jnp.asarray(1 / pe), c0=jnp.asarray(0.0))
    c = [c_bottom]
    for i in range(num_z):
        def flux(c_next, c_now=c[-1], i=i):
            value, _, _ = face_flux(jnp.asarray([c_now]), jnp.asarray([c_next]), 1.0, physics,
                                    dataclasses.replace(
                                        column, shear_faces=column.shear_faces[i:i + 1],
                                        w_faces=column.w_faces[i:i + 1]))
            return float(value[0])
        c.append(brentq(flux, 0.0, 1.0, xtol=1e-15))
    return geometry.z_nodes, np.array(c)


def test_column_operator_reproduces_zero_flux_state_second_order():
    # Constant D, shear-dependent percolation: logit c = logit c(-1) − Λ Pe ∫ H dz.
    lam, pe, c_bottom = 2.0, 3.0, 0.9
    errors = []
    sizes = [8, 16, 32, 64]
    for num_z in sizes:
        z, c = _zero_flux_profile(num_z, lam, pe, c_bottom)
        integral = AMPLITUDE * SHEAR_DECAY * (np.exp(SHEAR_DECAY * z) - np.exp(-SHEAR_DECAY))
        logit = np.log(c_bottom / (1 - c_bottom)) - lam * pe * integral
        exact = 1 / (1 + np.exp(-logit))
        errors.append(np.max(np.abs(c - exact)))
    order = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert errors[-1] < 1e-3
    assert 1.8 < order < 2.3, (errors, order)


def _order(sizes, errors):
    return -np.polyfit(np.log(sizes), np.log(np.abs(errors)), 1)[0]


def test_convergence_order_in_x():
    lam, pe, num_z = 0.83, 19.4, 24
    reference = float(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=2048, num_z=num_z)))
    sizes = [64, 128, 256]
    errors = [float(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=n, num_z=num_z)))
              - reference for n in sizes]
    assert 1.8 < _order(sizes, errors) < 2.3, errors


def test_convergence_order_in_z():
    # From 24 cells on: below, the cell Péclet number exceeds 2 and the flux adds diffusion.
    lam, pe, num_x = 0.83, 19.4, 256
    reference = float(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=num_x, num_z=384)))
    sizes = [24, 48, 96]
    errors = [float(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=num_x, num_z=n)))
              - reference for n in sizes]
    assert 1.8 < _order(sizes, errors) < 2.3, errors


def test_convergence_order_at_a_stiff_case():
    """(Λ, Pe) = (3, 50), Λ·Pe = 150: a front moves along the bed. On the default grid the
    safeguard redoes 56 steps by backward Euler and the cell Péclet number is 9; from
    384 × 192 on (1 fallback step, then none) the march is second order in I_d and in the
    deposit (L1 norm, compared at the coarse grid's stations, which the finer grid nests:
    x = ξ² with ξ uniform). Measured: ratios 4.03 and 4.07 between consecutive differences."""
    lam, pe = 3.0, 50.0
    solutions = [segjax.solve(lam, pe, grid=segjax.Grid(num_x=96 * k, num_z=48 * k),
                              warn=False) for k in (4, 8, 16)]
    values = [float(s.intensity) for s in solutions]

    def deposit_l1(coarse, fine):  # trapezoid rule on the coarse stations
        gap = np.abs(np.asarray(coarse.deposit) - np.asarray(fine.deposit)[::2])
        return float(np.sum(0.5 * np.diff(np.asarray(coarse.x)) * (gap[1:] + gap[:-1])))

    intensity_ratio = abs(values[0] - values[1]) / abs(values[1] - values[2])
    deposit_ratio = (deposit_l1(solutions[0], solutions[1])
                     / deposit_l1(solutions[1], solutions[2]))
    assert int(solutions[-1].status.fallback_steps) == 0
    assert 3.2 < intensity_ratio < 5.0, values  # 2^p with p in [1.7, 2.3]
    assert 3.2 < deposit_ratio < 5.0, deposit_ratio


def test_default_grid_reference_values():
    # I_d(0.83, 19.4) converges to ≈ 0.47997 (docs/measurements.md); the default grid: 1e-3.
    fine = float(segjax.intensity(0.83, 19.4, grid=segjax.Grid(num_x=1024, num_z=256)))
    assert abs(fine - 0.47997) < 5e-5
    assert abs(float(segjax.intensity(0.83, 19.4)) - fine) < 1e-3


def test_intensity_routes_agree():
    sol = segjax.solve(0.83, 19.4, grid=SMALL)
    lean = segjax.intensity(0.83, 19.4, grid=SMALL)
    from_deposit = segjax.intensity_of_segregation(sol.deposit, sol.weights)
    np.testing.assert_allclose([float(lean), float(from_deposit)], float(sol.intensity),
                               rtol=1e-12)


def test_gradient_matches_finite_differences():
    grid = SMALL

    def f(p):
        return segjax.intensity(p[0], p[1], grid=grid)

    point = jnp.array([0.83, 19.4])
    grad = np.asarray(jax.grad(f)(point))
    for i in range(2):
        h = 1e-5 * float(point[i])
        e = jnp.zeros(2).at[i].set(h)
        fd = (float(f(point + e)) - float(f(point - e))) / (2 * h)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-6)


@pytest.mark.filterwarnings("ignore:the grid")
def test_batched_gradient_matches_finite_differences():
    # A batch of 24 columns takes the cyclic-reduction path, whose derivative is a custom
    # JVP (the tangent system solved by LAPACK): it must be the derivative of the solution.
    # Some of these cases are unresolved on SMALL: grad must pass the warning check too.
    lam = jnp.linspace(0.2, 2.0, 24)
    pe = jnp.linspace(3.0, 30.0, 24)

    def f(lam, pe):
        return segjax.intensity(lam, pe, grid=SMALL)

    d_lam, d_pe = jax.grad(lambda a, b: jnp.sum(f(a, b) * jnp.arange(1.0, 25.0)),
                           argnums=(0, 1))(lam, pe)
    h_lam, h_pe = 1e-5 * lam, 1e-5 * pe
    fd_lam = (f(lam + h_lam, pe) - f(lam - h_lam, pe)) / (2 * h_lam) * jnp.arange(1.0, 25.0)
    fd_pe = (f(lam, pe + h_pe) - f(lam, pe - h_pe)) / (2 * h_pe) * jnp.arange(1.0, 25.0)
    np.testing.assert_allclose(d_lam, fd_lam, rtol=1e-6)
    np.testing.assert_allclose(d_pe, fd_pe, rtol=1e-6)
    tangent = jax.jvp(lambda a: f(a, pe), (lam,), (jnp.ones_like(lam),))[1]
    np.testing.assert_allclose(tangent, fd_lam / jnp.arange(1.0, 25.0), rtol=1e-6)


def test_batch_with_safeguard_retries_equals_single_solves():
    # 40 columns (retry chunks of 32, the second padded; with retry_chunks=16 chunks of 3):
    # stiff ones, which the safeguard redoes on many steps, mixed with smooth ones. Each
    # column must come out as if it were solved alone, and with the same number of fallback
    # steps, whatever the chunking.
    rng = np.random.default_rng(3)
    stiff = np.arange(40) % 3 == 0
    lam = np.where(stiff, rng.uniform(3.0, 30.0, 40), rng.uniform(0.1, 2.0, 40))
    pe = np.where(stiff, rng.uniform(100.0, 3000.0, 40), rng.uniform(2.0, 20.0, 40))
    batched, status = segjax.intensity(lam, pe, warn=False, return_status=True)
    assert int(np.sum(np.asarray(status.fallback_steps) > 0)) >= 10
    single = [segjax.intensity(a, b, warn=False, return_status=True)
              for a, b in zip(lam, pe, strict=True)]
    np.testing.assert_allclose(np.asarray(batched), [float(v) for v, _ in single],
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(status.fallback_steps),
                                  [int(s.fallback_steps) for _, s in single])
    by_three, status_3 = segjax.intensity(lam, pe, grid=segjax.Grid(retry_chunks=16),
                                          warn=False, return_status=True)
    np.testing.assert_allclose(np.asarray(by_three), np.asarray(batched), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(status_3.fallback_steps),
                                  np.asarray(status.fallback_steps))


def test_retry_chunks_batch_the_tridiagonal_solves_or_take_one_column():
    grid = segjax.Grid()
    assert [grid.retry_chunk_columns(b) for b in (1, 8, 15, 16, 24, 32, 40, 1600)] == \
        [1, 1, 1, 16, 24, 32, 32, 32]
    assert segjax.Grid(cyclic_reduction_min_batch=64).retry_chunk_columns(40) == 1
    # An integer keeps the earlier rule: that many chunks of ⌈B / n⌉ columns.
    assert [segjax.Grid(retry_chunks=16).retry_chunk_columns(b) for b in (8, 40, 144)] == \
        [1, 3, 9]


def test_one_compilation_for_a_sweep():
    grid = segjax.Grid(num_x=40, num_z=20)
    before = segjax._solve.TRACE_COUNT["solve"]
    for lam in np.linspace(0.1, 2.0, 10):
        segjax.intensity(float(lam), 5.0 + lam, grid=grid, warn=False)
    assert segjax._solve.TRACE_COUNT["solve"] - before == 1


def test_float32_option():
    grid32 = segjax.Grid(num_x=48, num_z=24, dtype="float32")
    with jax.numpy_dtype_promotion("standard"):
        value = segjax.intensity(0.83, 19.4, grid=grid32)
    assert value.dtype == jnp.float32
    np.testing.assert_allclose(float(value), float(segjax.intensity(0.83, 19.4, grid=SMALL)),
                               atol=1e-5)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(lam=float("nan"), pe=1.0), "lam"),
        (dict(lam=1.0, pe=0.0), "pe"),
        (dict(lam=1.0, pe=-3.0), "pe"),
        (dict(lam=1.0, pe=float("inf")), "pe"),
        (dict(lam=1.0, pe=1.0, c0=1.0), "c0"),
        (dict(lam=1.0, pe=1.0, c0=-0.1), "c0"),
        (dict(lam=1.0, pe=1.0, species="medium"), "species"),
        (dict(lam=1.0, pe=1.0, grid=(10, 10)), "grid"),
    ],
)
def test_bad_solver_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        segjax.solve(**kwargs)
    with pytest.raises(ValueError, match=name):
        segjax.intensity(**kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(num_x=0), "num_x"), (dict(num_x=10.5), "num_x"), (dict(num_z=-2), "num_z"),
        (dict(num_z=True), "num_z"), (dict(newton_iterations=0), "newton_iterations"),
        (dict(scheme="rk4"), "scheme"), (dict(grading="log"), "grading"),
        (dict(dtype="float16"), "dtype"), (dict(startup_steps=-1), "startup_steps"),
        (dict(newton_tolerance=0.0), "newton_tolerance"),
        (dict(bound_tolerance="small"), "bound_tolerance"),
        (dict(retry_iterations=0), "retry_iterations"), (dict(retry_chunks=2.0), "retry_chunks"),
        (dict(cyclic_reduction_min_batch=0), "cyclic_reduction_min_batch"),
        (dict(adjoint="backprop"), "adjoint"),
    ],
)
def test_bad_grid(kwargs, name):
    with pytest.raises(ValueError, match=name):
        segjax.Grid(**kwargs)


def test_grid_tolerances_follow_the_dtype_unless_given():
    assert segjax.Grid().tolerances() == (5e-10, 1e-6)
    assert segjax.Grid(dtype="float32").tolerances() == (1e-5, 1e-3)
    assert segjax.Grid(newton_tolerance=1e-8).tolerances() == (5e-10, 1e-8)
    assert segjax.Grid(newton_iterations=4).retry_newton_iterations() == 10
    assert segjax.Grid(retry_iterations=5).retry_newton_iterations() == 5


def test_resolved_case_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        segjax.solve(0.83, 19.4)


def test_richardson_removes_leading_error():
    fine = float(segjax.intensity(0.83, 19.4, grid=segjax.Grid(num_x=512, num_z=192),
                                  richardson=True))
    grid = segjax.Grid(num_x=96, num_z=48)
    plain = float(segjax.intensity(0.83, 19.4, grid=grid))
    extrapolated = float(segjax.intensity(0.83, 19.4, grid=grid, richardson=True))
    assert abs(extrapolated - fine) < abs(plain - fine) / 10


def test_backward_euler_extrapolates_in_x_at_its_own_order():
    """richardson=True on a backward-Euler grid halves num_x only and extrapolates at first
    order, 2 I_h − I_2h: the x error goes, and what is left falls faster than first order.
    The reference is Crank–Nicolson on the same z nodes, x converged (the two θ-schemes share
    the z discretisation, so their x limits are one). The second-order formula on the half
    grid in x and z (what richardson=True did for every scheme) stays first order here."""
    lam, pe, num_z = 0.83, 19.4, 24
    converged = float(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=1024, num_z=num_z)))
    errors, plain = [], []
    for num_x in (48, 96):
        grid = segjax.Grid(num_x=num_x, num_z=num_z, scheme="backward_euler")
        assert grid.richardson_half() == (dataclasses.replace(grid, num_x=num_x // 2), 1)
        value = float(segjax.intensity(lam, pe, grid=grid, richardson=True, warn=False))
        errors.append(abs(value - converged))
        plain.append(abs(float(segjax.intensity(lam, pe, grid=grid, warn=False)) - converged))
    assert errors[0] / errors[1] > 2.5, errors  # measured 3.3 (first order: 2)
    assert errors[1] < 0.15 * plain[1], (errors, plain)  # measured 1.9e-3 against 2.2e-2
    assert segjax.Grid(num_x=96, num_z=48).richardson_half() == (
        segjax.Grid(num_x=48, num_z=24), 2)


def test_backward_euler_is_never_called_resolved():
    """A backward-Euler grid is first order in x throughout: at (0.83, 19.4) on 96 × 48 it is
    off by 2e-2 with no step redone, no added diffusion and small deposit jumps, the checks
    a Crank–Nicolson grid is trusted by. Its status says so, and the warning says why."""
    grid = segjax.Grid(scheme="backward_euler")
    with pytest.warns(UserWarning, match="every x step is backward Euler"):
        value, status = segjax.intensity(0.83, 19.4, grid=grid, return_status=True)
    converged = float(segjax.intensity(0.83, 19.4, grid=segjax.Grid(num_x=512, num_z=48)))
    assert abs(float(value) - converged) > 1e-2
    assert int(status.fallback_steps) == 0 and float(status.cell_peclet) < 2
    assert bool(status.first_order) and not bool(status.resolved)
    _, default = segjax.intensity(0.83, 19.4, return_status=True)
    assert not bool(default.first_order) and bool(default.resolved)
    # Extrapolated in x alone, the half-grid difference estimates no z error: no estimate
    # is offered (3 × it missed the true error over the (Λ, Pe) plane), only the warning.
    with pytest.warns(UserWarning, match="extrapolates in x alone: the result has no error "
                                         "estimate"):
        _, extrapolated = segjax.intensity(0.83, 19.4, grid=grid, richardson=True,
                                           return_status=True)
    assert bool(extrapolated.first_order) and not bool(extrapolated.resolved)


@pytest.mark.slow
def test_backward_euler_on_moving_nodes_is_first_order_at_stiff_heaps():
    """Why the extrapolation works where fronts are sharp: backward Euler alone, on front
    stations and moving z nodes, converges at first order in x from 96 stations on at stiff
    heaps (successive differences halve; measured ratios 1.7–2.0), where Crank–Nicolson's
    mixture with its fallback does not have one order. Extrapolated from 96/192 and from
    192/384 stations, I_d agrees to 1e-3 and more than 3× closer than the plain solves on 192
    and 384 (measured 1.7e-4 against 6.1e-4)."""
    lam, pe = np.array([100.0, 30.0, 3.51]), np.array([6.58, 100.0, 534.0])

    def grid(num_x):
        return segjax.Grid(num_x=num_x, scheme="backward_euler", grading="front",
                           z_grading="interface")

    plain = np.array([np.asarray(segjax.intensity(lam, pe, grid=grid(n), warn=False))
                      for n in (96, 192, 384)])
    differences = np.diff(plain, axis=0)
    ratio = differences[0] / differences[1]
    assert np.all((ratio > 1.6) & (ratio < 2.6)), ratio
    coarse, fine = (np.asarray(segjax.intensity(lam, pe, grid=grid(n), richardson=True,
                                                warn=False)) for n in (192, 384))
    np.testing.assert_allclose(coarse, 2 * plain[1] - plain[0], rtol=0, atol=1e-12)
    assert np.max(np.abs(fine - coarse)) < 1e-3, fine - coarse
    assert np.max(np.abs(fine - coarse)) < np.max(np.abs(plain[2] - plain[1])) / 3


@pytest.mark.slow
def test_accurate_preset_reaches_1e6_on_smooth_cases():
    for lam, pe in [(0.83, 19.4), (0.1, 10.0), (1.0, 1.0)]:
        accurate = float(segjax.intensity(lam, pe, grid=segjax.Grid.accurate(), richardson=True))
        finer = float(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=2048, num_z=768),
                                       richardson=True))
        assert abs(accurate - finer) < 1e-6


def test_discrete_continuity_is_exact():
    # ∫ U dz over each dual cell equals the jump of w across it: the property that makes a
    # uniform column a discrete steady state (Λ = 0 → c ≡ c0 to rounding).
    geometry = column_geometry(10)
    edges = np.concatenate([[-1.0], (geometry.z_nodes[:-1] + geometry.z_nodes[1:]) / 2, [0.0]])
    integrals = [quad(streamwise_profile, a, b, epsabs=1e-14)[0]
                 for a, b in zip(edges[:-1], edges[1:], strict=True)]
    np.testing.assert_allclose(geometry.inflow_volume, integrals, rtol=1e-12)
    np.testing.assert_allclose(geometry.inflow_volume.sum(), 0.5, rtol=1e-14)  # ∫ u dz at x = 0
    np.testing.assert_allclose(geometry.w_bottom, -0.5, rtol=1e-14)


@pytest.mark.slow
def test_sharp_fronts_preset_agrees_with_a_finer_x_march():
    # (10, 100): sharp_fronts (8192 × 1024) against 4096 × 512 measured 1.7e-5 apart.
    preset = float(segjax.intensity(10.0, 100.0, grid=segjax.Grid.sharp_fronts()))
    other = float(segjax.intensity(10.0, 100.0, grid=segjax.Grid(num_x=4096, num_z=512)))
    assert abs(preset - other) < 1e-4


@pytest.mark.slow
def test_sharp_fronts_preset_within_1e3_at_the_stiff_corner():
    # (10, 1000): refined until no step falls back, I_d converges (32 768 × 1024 and × 2048
    # agree to 3e-5; benchmarks/sharp_front_reference.py goes on to 65 536 × 8192); the
    # sharp_fronts preset must be within 1e-3 of it (measured 2.5e-4), accurate() is not.
    fine, status = segjax.intensity(10.0, 1000.0, grid=segjax.Grid(num_x=32768, num_z=2048),
                                    warn=False, return_status=True)
    assert int(status.fallback_steps) == 0
    finer_x = segjax.intensity(10.0, 1000.0, grid=segjax.Grid(num_x=32768, num_z=1024),
                               warn=False)
    assert abs(float(fine) - float(finer_x)) < 5e-5
    preset = segjax.intensity(10.0, 1000.0, grid=segjax.Grid.sharp_fronts(), warn=False)
    assert abs(float(preset) - float(fine)) < 1e-3
    accurate = segjax.intensity(10.0, 1000.0, grid=segjax.Grid.accurate(), warn=False)
    assert abs(float(accurate) - float(fine)) > 1e-3
