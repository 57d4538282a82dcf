"""The fitted flux and the TR-BDF2 march: exactness, order, mass, bounds, derivatives."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax
from segjax import Grid
from segjax._flow import column_geometry, streamwise_profile
from segjax._numerics import Column, Physics
from segjax._numerics.fitted_flux import face_relation
from segjax._numerics.flux import face_flux

FITTED = Grid(flux="fitted", scheme="tr_bdf2")


def _equilibrium_column(num_z, lam, pe, c_bottom=1 - 1e-9):
    """logit c = −Λ Pe ∫ h dz + const at the nodes (1 − x = 1), and the column arrays."""
    geometry = column_geometry(num_z)
    column = Column.from_geometry(geometry, jnp.float64)
    shear_integral = streamwise_profile(geometry.z_nodes)  # ∫ H dz up to a constant
    logit = np.log(c_bottom / (1 - c_bottom)) - lam * pe * (shear_integral - shear_integral[0])
    c = 1.0 / (1.0 + np.exp(-logit))
    return geometry, column, c


def test_fitted_flux_exact_for_zero_flux_state_at_cell_peclet_50():
    num_z = 8
    lam, pe = 40.0, 4.0
    geometry, column, c = _equilibrium_column(num_z, lam, pe)
    cell_peclet = lam * pe * np.max(geometry.shear_intervals) * geometry.dz
    assert cell_peclet > 50
    c0 = 0.5
    physics = Physics(jnp.asarray(lam), jnp.asarray(1.0 / pe), jnp.asarray(c0))
    v = jnp.asarray(c - c0)
    # zero segregation–diffusion flux: the face flux is the advective part w_f v_f alone
    advective = column.w_faces * 0.5 * (v[:-1] + v[1:])
    relation, *_ = face_relation(v, advective, 1.0, physics, column)
    scale = lam * np.max(geometry.shear_intervals) / 4  # the largest segregation flux
    assert np.max(np.abs(np.asarray(relation))) < 1e-12 * scale
    # the capped flux at the same state is far from the zero-flux value (the test can fail)
    capped, _, _ = face_flux(v[:-1], v[1:], 1.0, physics, column)
    assert np.max(np.abs(np.asarray(capped - advective))) > 1e-2 * scale


def test_fitted_flux_is_central_where_resolved():
    """At small cell Péclet number the root of the relation is the central flux to O(Δz²)."""
    num_z = 400
    geometry = column_geometry(num_z)
    column = Column.from_geometry(geometry, jnp.float64)
    z = geometry.z_nodes
    c = 0.5 + 0.3 * np.sin(2 * z)
    lam, pe, c0 = 0.7, 3.0, 0.5
    physics = Physics(jnp.asarray(lam), jnp.asarray(1.0 / pe), jnp.asarray(c0))
    v = jnp.asarray(c - c0)
    flux = jnp.zeros(num_z)
    for _ in range(20):  # the scalar relations, solved by Newton
        relation, d_flux, _, _ = face_relation(v, flux, 1.0, physics, column)
        flux = flux - relation / d_flux
    z_face = 0.5 * (z[:-1] + z[1:])
    c_face = 0.5 + 0.3 * np.sin(2 * z_face)
    exact = (column.w_faces * (c_face - c0) - lam * geometry.shear_intervals * c_face * (1 - c_face)
             - (1 / pe) * 0.6 * np.cos(2 * z_face))
    assert np.max(np.abs(np.asarray(flux) - exact)) < 5e-5


@pytest.mark.parametrize("lam, pe", [(0.1, 10.0), (0.83, 19.4), (1.0, 1.0), (2.0, 5.0)])
def test_tr_bdf2_mass_to_rounding_and_bounds_on_smooth_cases(lam, pe):
    s = segjax.solve(lam, pe, grid=FITTED, return_field=True, warn=False)
    assert s.x.shape == (2 * FITTED.num_x + 1,)
    assert abs(float(jnp.sum(s.weights * s.deposit)) - 0.5) < 1e-13
    assert abs(float(jnp.sum(s.weights)) - 1.0) < 1e-13
    field = np.asarray(s.field)
    assert field.min() > -1e-9 and field.max() < 1 + 1e-9
    assert int(s.status.fallback_steps) == 0


def _order(values, reference):
    errors = np.abs(np.asarray(values) - reference)
    return np.log2(errors[:-1] / errors[1:])


# Both slow (13 s and 14 s; the suite's budget): the default scheme's orders in x and z stay
# in the default run (tests/test_solver.py).
@pytest.mark.parametrize("axis, sizes", [
    pytest.param("x", (16, 32, 64, 256), marks=pytest.mark.slow),
    pytest.param("z", (8, 16, 32, 128), marks=pytest.mark.slow)])
def test_tr_bdf2_second_order(axis, sizes):
    """Second order in x (at num_z = 24) and in z (at num_x = 128) on a smooth case."""
    lam, pe = 0.83, 19.4

    def grid(n):
        shape = {"num_x": n, "num_z": 24} if axis == "x" else {"num_x": 128, "num_z": n}
        return Grid(**shape, flux="fitted", scheme="tr_bdf2")

    values = [float(segjax.intensity(lam, pe, grid=grid(n), warn=False)) for n in sizes]
    order = _order(values[:-1], values[-1])
    assert np.all(order > 1.8), order


def test_fitted_bounds_and_mass_at_the_stiff_corner():
    s = segjax.solve(100.0, 1e4, grid=FITTED, return_field=True, warn=False)
    field = np.asarray(s.field)
    assert np.all(np.isfinite(field))
    assert abs(float(jnp.sum(s.weights * s.deposit)) - 0.5) < 1e-12
    assert field.min() > -1e-9 and field.max() < 1 + 1e-9
    assert 0.9 < float(s.intensity) <= 1.0


def test_fitted_pe_derivative_is_physical_at_high_cell_peclet():
    """∂I_d/∂Pe at (1, 300), where the capped flux loses it (cell Péclet > 2): forward mode
    through the unsafeguarded fitted march against central differences on a refined grid."""
    grid = Grid(flux="fitted", scheme="tr_bdf2", safeguard=False, newton_iterations=8)
    fine = Grid(num_x=384, num_z=192, flux="fitted", scheme="tr_bdf2", safeguard=False,
                newton_iterations=8)
    lam, pe, step = 1.0, 300.0, 0.3
    _, derivative = jax.jvp(lambda p: segjax.intensity(lam, p, grid=grid, warn=False),
                            (300.0,), (1.0,))
    difference = (float(segjax.intensity(lam, pe + step, grid=fine, warn=False))
                  - float(segjax.intensity(lam, pe - step, grid=fine, warn=False))) / (2 * step)
    capped = jax.jvp(lambda p: segjax.intensity(lam, p, warn=False), (300.0,), (1.0,))[1]
    assert abs(float(capped)) < 1e-3 * abs(difference)  # what the capped flux gives
    assert abs(float(derivative) - difference) < 0.2 * abs(difference)


def test_tr_bdf2_needs_the_fitted_flux():
    with pytest.raises(ValueError, match="tr_bdf2"):
        Grid(scheme="tr_bdf2")
    with pytest.raises(ValueError, match="flux"):
        Grid(flux="upwind")


# -- derivatives of the fitted march (implicit function theorem per stage) --------------------
SMALL_FITTED = Grid(num_x=48, num_z=24, flux="fitted", scheme="tr_bdf2")
# smooth, moderate, and stiff cases whose steps the safeguard redoes by backward Euler
DERIVATIVE_CASES = ((0.83, 19.4), (3.0, 50.0), (1.0, 300.0), (0.1, 1000.0), (30.0, 10.0))


def _fitted_intensity(lam, pe, grid=SMALL_FITTED):
    return segjax.intensity(lam, pe, grid=grid, warn=False)


@pytest.mark.parametrize("scheme", [
    # 21 s and 13 s, and the suite is at its budget; the fitted flux's Pe derivative at high
    # cell Péclet (test_fitted_pe_derivative_is_physical_at_high_cell_peclet) stays
    pytest.param("tr_bdf2", marks=pytest.mark.slow),
    pytest.param("crank_nicolson", marks=pytest.mark.slow)])
def test_fitted_gradient_matches_central_differences_with_safeguard_redos(scheme):
    grid = dataclasses.replace(SMALL_FITTED, scheme=scheme)
    lam, pe = (jnp.asarray(a) for a in zip(*DERIVATIVE_CASES, strict=True))
    fallbacks = np.asarray(segjax.solve(lam, pe, grid=grid, warn=False)
                           .status.fallback_steps)
    assert np.sum(fallbacks > 0) >= 3, fallbacks  # the redos' derivatives are exercised
    d_lam, d_pe = jax.grad(lambda a, b: jnp.sum(_fitted_intensity(a, b, grid)),
                           argnums=(0, 1))(lam, pe)
    h = 1e-6
    for derivative, shift, scale in ((d_lam, lambda s: (lam * (1 + s), pe), lam),
                                     (d_pe, lambda s: (lam, pe * (1 + s)), pe)):
        difference = (np.asarray(_fitted_intensity(*shift(h), grid))
                      - np.asarray(_fitted_intensity(*shift(-h), grid)))
        difference = difference / (2 * h * np.asarray(scale))
        np.testing.assert_allclose(np.asarray(derivative), difference, rtol=1e-5, atol=0)
    assert np.all(np.asarray(d_pe) > 0)  # 1/Pe is felt at every cell Péclet number


@pytest.mark.slow  # 21 s; the capped flux's jvp/grad/vmap agreement stays in the default run
def test_fitted_jvp_equals_grad_and_vmap_equals_the_batched_call():
    lam, pe = (jnp.asarray(a) for a in zip(*DERIVATIVE_CASES, strict=True))
    _, forward = jax.jvp(lambda p: _fitted_intensity(lam, p), (pe,), (jnp.ones_like(pe),))
    reverse = jax.grad(lambda p: jnp.sum(_fitted_intensity(lam, p)))(pe)
    np.testing.assert_allclose(np.asarray(forward), np.asarray(reverse), rtol=1e-10)
    mapped = jax.vmap(_fitted_intensity)(lam, pe)
    np.testing.assert_allclose(np.asarray(mapped), np.asarray(_fitted_intensity(lam, pe)),
                               rtol=0, atol=1e-13)


def test_fitted_reverse_mode_keeps_the_step_outputs_only():
    """A trace-only count: reverse mode stores a few column arrays per x step (the stage and
    new columns and face fluxes, the safeguard's choice), not the Newton iterations."""
    from jax._src.ad_checkpoint import saved_residuals

    batch = 8
    lam = jnp.linspace(0.5, 3.0, batch)

    def loss(lam):
        return jnp.sum(_fitted_intensity(lam, 10 * lam) ** 2)

    stored = sum(int(np.prod(aval.shape)) * aval.dtype.itemsize
                 for aval, _ in saved_residuals(loss, lam))
    per_step = stored / (SMALL_FITTED.num_x * (SMALL_FITTED.num_z + 1) * batch * 8)
    assert per_step <= 8, per_step


@pytest.mark.parametrize("scheme", [pytest.param("tr_bdf2", marks=pytest.mark.slow),  # 8 s
                                    "crank_nicolson", "backward_euler"])
def test_fitted_safeguard_redoes_only_the_rejected_columns(scheme):
    """A batch that mixes smooth and stiff heaps: the stiff columns are redone (in chunks), the
    smooth ones are not, each column's result is the one it gets alone, and every column keeps
    mass to rounding and bounds to 1e-9."""
    grid = Grid(num_x=48, num_z=24, flux="fitted", scheme=scheme)
    lam = np.array([0.83, 3.0, 0.1, 1.0, 30.0, 2.0])
    pe = np.array([19.4, 50.0, 10.0, 300.0, 10.0, 5.0])
    batch = segjax.solve(lam, pe, grid=grid, return_field=True, warn=False)
    fallbacks = np.asarray(batch.status.fallback_steps)
    assert fallbacks[[0, 2, 5]].max() == 0 and fallbacks[[1, 3, 4]].min() > 0, fallbacks
    mass = np.asarray(jnp.sum(batch.weights * batch.deposit, axis=-1))
    np.testing.assert_allclose(mass, 0.5, rtol=0, atol=1e-12)
    field = np.asarray(batch.field)
    assert field.min() > -1e-9 and field.max() < 1 + 1e-9
    for k in (1, 2, 4):
        alone = segjax.solve(lam[k], pe[k], grid=grid, warn=False)
        np.testing.assert_allclose(float(alone.intensity), float(batch.intensity[k]),
                                   rtol=0, atol=1e-13)
