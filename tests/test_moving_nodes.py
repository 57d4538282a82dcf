"""z nodes that follow the layer from station to station: ``Grid(z_grading="interface")``.

The march on moving nodes is the arbitrary Lagrangian–Eulerian form of the θ-step
(``segjax._numerics.moving_nodes``): it must keep the geometric conservation law exactly (the
cell integrals of u change by the net volume flux through the moving faces), mass to rounding,
bounds, a uniform feed at Λ = 0, reduce to the fixed-node march when the nodes do not move,
and be more accurate than uniform nodes where the layer is thinner than a cell.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax
import segjax._numerics.moving_nodes as moving_nodes
from segjax import Grid
from segjax._flow import column_geometry
from segjax._numerics.moving_nodes import (
    columns_at_rest,
    columns_between,
    node_geometry,
    place_nodes,
    uniform_nodes,
)

MOVING = Grid(num_x=384, z_grading="interface")
FIXED = Grid(num_x=384)
# Converged I_d (refinement with Richardson extrapolation; benchmarks/plane.py references).
CONVERGED = {(1.0, 300.0): 0.725080, (0.3, 200.0): 0.302135}


def _random_nodes(rng, num_z, batch):
    steps = rng.uniform(0.2, 1.0, (num_z, batch))
    nodes = np.concatenate([np.zeros((1, batch)), np.cumsum(steps, axis=0)])
    return jnp.asarray(-1.0 + nodes / nodes[-1])


def test_moving_faces_keep_the_geometric_conservation_law():
    """M_i' − M_i + Δx (ω_{i+1/2} − ω_{i−1/2}) = 0 for arbitrary node motion: the cell
    integrals of u change exactly by the volume swept through the faces."""
    rng = np.random.default_rng(3)
    now, after = _random_nodes(rng, 24, 5), _random_nodes(rng, 24, 5)
    x, dx = 0.3, 0.02
    pair = columns_between(node_geometry(now), node_geometry(after), 1.0 - x - dx, dx)
    mass_now = (1.0 - x) * pair.now.inflow_volume
    mass_next = (1.0 - x - dx) * pair.next.inflow_volume
    zero = jnp.zeros_like(pair.now.w_faces[:1])
    up = jnp.concatenate([pair.now.w_faces, zero])  # the free surface does not move
    down = jnp.concatenate([zero + pair.now.w_bottom, pair.now.w_faces])  # nor the bed
    imbalance = mass_next - mass_now + dx * (up - down)
    np.testing.assert_allclose(np.asarray(imbalance), 0.0, atol=1e-15)


def test_nodes_that_do_not_move_give_the_fixed_grid():
    """With nodes at rest the relative face velocity is w and the cells are the uniform
    ones: the same arrays as the fixed geometry."""
    nodes = uniform_nodes(32, 3, jnp.float64)
    pair = columns_at_rest(node_geometry(nodes))
    fixed = column_geometry(32)
    for name in ("inflow_volume", "w_faces", "shear_faces"):
        np.testing.assert_allclose(np.asarray(getattr(pair.next, name))[:, 0],
                                   getattr(fixed, name), rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(np.asarray(pair.next.dz), fixed.dz, rtol=1e-13)


def test_placed_nodes_are_ordered_and_gather_at_the_layer():
    nodes = uniform_nodes(48, 1, jnp.float64)
    v = 0.5 * jnp.tanh((nodes + 0.4) / 0.01)  # an interface at z = −0.4
    placed = np.asarray(place_nodes(v, nodes, 1.0))[:, 0]
    assert placed[0] == -1.0 and placed[-1] == 0.0 and np.all(np.diff(placed) > 0)
    near = np.sum(np.abs(placed + 0.4) < 0.05)
    assert near >= 12, near  # uniform nodes would put 5 there
    finest = np.min(np.diff(placed))
    assert finest >= (1.0 / 48) / moving_nodes.REFINEMENT_LIMIT * (1 - 1e-9)


@pytest.mark.parametrize("lam, pe", [(3.0, 50.0), (10.0, 1000.0), (100.0, 1e4)])
def test_mass_and_bounds_on_stiff_cases(lam, pe):
    solution = segjax.solve(lam, pe, grid=Grid(z_grading="interface"), warn=False,
                            return_field=True)
    deposited = float(np.sum(np.asarray(solution.weights) * np.asarray(solution.deposit)))
    # A few ulps of c0: with the bed's w in the carried node geometry evaluated apart from the
    # outflow's, the c0 part of the advection no longer cancelled to the last bit (1.2e-15 and
    # 1.4e-15 here at (10, 1000) and (100, 1e4); measured 2.2e-16 and 0 with one value).
    assert abs(deposited - 0.5) <= 6e-16
    field = np.asarray(solution.field)
    assert np.all(np.isfinite(field))
    assert bool(solution.status.converged)
    assert float(solution.status.bound_violation) <= 1e-9
    assert -1e-9 <= field.min() and field.max() <= 1 + 1e-9
    nodes = np.asarray(solution.z)
    assert nodes.shape == (97, 49) and np.all(np.diff(nodes, axis=-1) > 0)


def test_uniform_feed_without_segregation_stays_uniform():
    solution = segjax.solve(0.0, 50.0, grid=MOVING, warn=False, return_field=True)
    np.testing.assert_allclose(np.asarray(solution.field), 0.5, rtol=0, atol=1e-15)


@pytest.mark.slow  # two compiles, ~9 s; the geometry at rest is checked above
def test_at_rest_the_moving_march_is_the_fixed_one(monkeypatch):
    """Nodes that never move (an infinite relaxation length) give the fixed-node march."""
    monkeypatch.setattr(moving_nodes, "RELAXATION_LENGTH", float("inf"))
    jax.clear_caches()
    lam, pe = np.array([0.83, 3.0]), np.array([19.4, 50.0])
    at_rest = segjax.intensity(lam, pe, grid=Grid(z_grading="interface"), warn=False)
    jax.clear_caches()
    fixed = segjax.intensity(lam, pe, warn=False)
    np.testing.assert_allclose(np.asarray(at_rest), np.asarray(fixed), rtol=0, atol=1e-14)


def test_thin_layers_are_resolved_where_uniform_nodes_are_not():
    """At high Pe and moderate Λ the interface is thinner than a uniform cell. With 384
    quadratic stations (x nearly converged) uniform nodes are −1.3e-2 and −3.3e-3 off;
    moving nodes within 1e-3 (measured +1.3e-4 and −4.3e-4)."""
    lam, pe = (np.array(a) for a in zip(*CONVERGED, strict=True))
    reference = np.array(list(CONVERGED.values()))
    moving = np.asarray(segjax.intensity(lam, pe, grid=MOVING, warn=False)) - reference
    fixed = np.asarray(segjax.intensity(lam, pe, grid=FIXED, warn=False)) - reference
    assert np.all(np.abs(moving) <= 1e-3), moving
    assert np.all(np.abs(moving) * 5 <= np.abs(fixed)), (moving, fixed)


def test_gradient_is_that_of_the_march_on_its_nodes():
    """The nodes are not differentiated. At (Λ, Pe) = (2, 30) they move (by up to 0.36 of the
    layer) yet vary slowly with the parameters: jax.grad agrees with central differences of
    the computed I_d to within 1 % (measured 0.36 % in Λ, 0.06 % in Pe); vmap is the batched
    call."""
    grid = Grid(z_grading="interface")

    def f(lam, pe):
        return segjax.intensity(lam, pe, grid=grid, warn=False)

    lam, pe, step = 2.0, 30.0, 1e-4
    moved = np.asarray(segjax.solve(lam, pe, grid=grid, warn=False, return_field=True).z)
    assert np.max(np.abs(moved - np.linspace(-1.0, 0.0, 49))) > 0.1
    g_lam, g_pe = jax.grad(f, argnums=(0, 1))(lam, pe)
    fd_lam = (f(lam * (1 + step), pe) - f(lam * (1 - step), pe)) / (2 * step * lam)
    fd_pe = (f(lam, pe * (1 + step)) - f(lam, pe * (1 - step))) / (2 * step * pe)
    np.testing.assert_allclose(float(g_lam), float(fd_lam), rtol=1e-2)
    np.testing.assert_allclose(float(g_pe), float(fd_pe), rtol=1e-2)
    lams, pes = jnp.array([0.83, 1.0, 3.0]), jnp.array([19.4, 300.0, 50.0])
    np.testing.assert_allclose(np.asarray(jax.vmap(f)(lams, pes)), np.asarray(f(lams, pes)),
                               rtol=0, atol=1e-13)


def test_moving_nodes_need_the_capped_flux():
    with pytest.raises(ValueError, match="z_grading 'interface' needs flux='capped'"):
        Grid(flux="fitted", scheme="tr_bdf2", z_grading="interface")


@pytest.mark.slow  # 10 s; the stiff corners are also the slow test of tests/test_refine.py
def test_stiff_preset_within_1e3_at_the_extreme_corner():
    """(Λ, Pe) = (100, 1e4): Λ·Pe = 1e6, an interface ~1e-6 thick. I_d ≤ 1 always, and
    refining the preset's family raises I_d towards the converged value
    (``benchmarks/stiff_preset.py``: 0.99930 → 0.99975 at 16 384 × 512), so a preset I_d at
    or above 0.999 that a finer grid confirms from above is within 1e-3. Mass to rounding,
    bounds to 1e-9 on the same solve. Fails if the preset is the default grid (0.982) or
    the 96 × 48 moving-node grid (0.995)."""
    lam, pe = 100.0, 1e4
    preset = segjax.solve(lam, pe, grid=Grid.stiff(), warn=False)
    value = float(preset.intensity)
    finer = float(segjax.intensity(lam, pe, grid=Grid(num_x=2048, num_z=192, grading="front",
                                                      z_grading="interface"), warn=False))
    assert 0.999 <= value <= finer <= 1.0, (value, finer)
    deposited = float(np.sum(np.asarray(preset.weights) * np.asarray(preset.deposit)))
    assert abs(deposited - 0.5) <= 1e-13
    assert bool(preset.status.converged)
    assert float(preset.status.bound_violation) <= 1e-9
    deposit = np.asarray(preset.deposit)
    assert -1e-9 <= deposit.min() and deposit.max() <= 1 + 1e-9


def test_stiff_preset_extrapolated_reaches_the_points_the_preset_misses():
    """Where ``Grid.stiff()`` alone misses 1e-3 on the 40 × 40 plane (Λ ≈ 2.29, Pe ≈ 590–1000:
    the mixed layer under the interface), ``richardson=True`` — (4 I_h − I_2h)/3 against its
    half grid, 512 × 64 — is within 1e-3. Reference: ``benchmarks/plane.py --size 40``'s
    8192 × 1024 solves (uncertain by 4.4e-5 and 2.7e-5 from their half grids)."""
    reference = {(2.2854638641349907, 1000.0): 0.9687111, (2.2854638641349907, 587.8016072274912):
                 0.9665076}
    lam, pe = (np.array(a) for a in zip(*reference, strict=True))
    expected = np.array(list(reference.values()))
    plain = np.asarray(segjax.intensity(lam, pe, grid=Grid.stiff(), warn=False))
    extrapolated = np.asarray(segjax.intensity(lam, pe, grid=Grid.stiff(), warn=False,
                                               richardson=True))
    assert np.all(np.abs(plain - expected) > 1e-3), plain - expected  # measured 1.7e-3, 1.1e-3
    assert np.all(np.abs(extrapolated - expected) <= 1e-3), extrapolated - expected


def test_stiff_preset_within_1e3_at_the_stiff_corners():
    """Against converged I_d at the corners of Λ ≤ 10, Pe ≤ 1000 (32 768 × 4096 solves,
    ``benchmarks/sharp_front_reference.py``): the preset within 1e-3 at each (measured
    −6.0e-4, −4.3e-4, +1.5e-4; ``benchmarks/stiff_preset.py``), where the default is
    2.6–6.2e-2 off."""
    corners = {(10.0, 1000.0): 0.999590, (3.0, 1000.0): 0.993950, (1.0, 1000.0): 0.732607}
    lam, pe = (np.array(a) for a in zip(*corners, strict=True))
    value = np.asarray(segjax.intensity(lam, pe, grid=Grid.stiff(), warn=False))
    error = value - np.array(list(corners.values()))
    assert np.all(np.abs(error) <= 1e-3), error


def test_only_grids_as_fine_as_the_stiff_preset_call_their_status_conservative():
    """The warning says the flag is conservative (the error within ~1e-3 although unresolved)
    only on grids of ``Grid.stiff()``'s kind at least as fine as it. At (10, 1000) the same kind
    on 96 × 48 is more than 1e-3 off, and its warning said it was conservative all the same."""
    from segjax._solve import _advice

    coarse = Grid(grading="front", z_grading="interface")
    assert Grid.stiff().status_is_conservative()
    assert dataclasses.replace(Grid.stiff(), num_x=2048, num_z=256).status_is_conservative()
    for grid in (coarse, Grid(), dataclasses.replace(Grid.stiff(), num_z=64),
                 dataclasses.replace(Grid.stiff(), grading="quadratic"),
                 dataclasses.replace(Grid.stiff(), scheme="backward_euler")):
        assert not grid.status_is_conservative(), grid
    assert "conservative" in _advice(Grid.stiff())
    with pytest.warns(UserWarning) as caught:
        value = float(segjax.intensity(10.0, 1000.0, grid=coarse))
    assert abs(value - 0.99959) > 1e-3  # converged (refinement with Richardson extrapolation)
    message = " ".join(str(w.message) for w in caught)
    assert "conservative" not in message and "coarser than segjax.Grid.stiff()" in message


def test_shared_interpolation_is_that_of_jnp_interp():
    """The march interpolates two columns from one search (``march._interpolation``): it must
    give what ``jnp.interp`` gives for each, the end nodes and queries at nodes included."""
    import importlib

    march = importlib.import_module("segjax._numerics.march")
    rng = np.random.default_rng(7)
    old, new = _random_nodes(rng, 32, 6), _random_nodes(rng, 32, 6)
    new = new.at[5:9, 0].set(old[5:9, 0])  # queries exactly at nodes
    values = jnp.asarray(rng.standard_normal(old.shape))
    expected = jax.vmap(jnp.interp, in_axes=1, out_axes=1)(new, old, values)
    np.testing.assert_allclose(march._interpolation(new, old)(values), expected, rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(march._interpolation(old, old)(values), values, rtol=0,
                               atol=1e-15)
