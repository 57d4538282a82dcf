"""Stations that follow each heap's deposit front: ``Grid(grading="front")``."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax
from segjax import Grid
from segjax._stations import (
    FRONT_SHARE,
    MAX_WIDTH,
    MIN_WIDTH,
    POSITION_STEP,
    cluster,
    front_parameters,
    front_stations,
    half_drop_crossing,
    prepass_grids,
    round_cluster,
)

FRONT = Grid(grading="front")
QUADRATIC = Grid(grading="quadratic")


def _rounded_front(*deposits):
    """The rounded cluster of a heap outside the front table, as ``segjax._solve`` makes it."""
    return round_cluster(*cluster(*front_parameters(*deposits)))


def test_without_a_front_the_stations_are_the_quadratic_ones():
    x, phi = front_stations(96, jnp.array([0.5]), jnp.array([0.01]), jnp.array([0.0]),
                            jnp.float64)
    quadratic = QUADRATIC.x_stations()
    np.testing.assert_allclose(np.asarray(x[:, 0]), quadratic, rtol=0, atol=1e-11)
    xi = np.linspace(0.0, 1.0, 97)
    np.testing.assert_allclose(np.asarray(phi[:, 0]), (1.0 - xi) * (1.0 + xi), atol=1e-11)


def test_stations_cluster_around_the_front_and_keep_the_feed_graded():
    position, width = jnp.array([0.5, 0.3]), jnp.array([0.005, 0.01])
    x, phi = front_stations(96, position, width, jnp.array([0.5, 0.5]), jnp.float64)
    x, phi = np.asarray(x), np.asarray(phi)
    assert np.all(np.diff(x, axis=0) > 0)
    assert np.all(x[0] == 0.0) and np.all(x[-1] == 1.0)
    np.testing.assert_allclose(phi, 1.0 - x, atol=1e-15)
    for k in range(2):
        inside = np.sum(np.abs(x[:, k] - float(position[k])) <= float(width[k]))
        # the Cauchy density holds half its mass within ± w: ≈ 0.5 · 0.5 · 96 = 24 stations
        # there, against ≈ 1 for the quadratic grid
        assert inside >= 20
    # the feed keeps half the quadratic grading's resolution: x_1 = (1/96)² / (1/2)²
    assert x[1, 0] < 4.5 / 96**2


@pytest.mark.parametrize("num_x, dtype, tolerance", [(96, "float64", 1e-13),
                                                     (1024, "float64", 1e-13),
                                                     (96, "float32", 2e-6)])
def test_each_station_inverts_the_cumulative_share(num_x, dtype, tolerance):
    # ξ_n = F⁻¹(n / N) (module docstring of segjax._stations): the bracket search and the
    # safeguarded Newton iteration inside it, at fronts anywhere in the heap, narrow and wide.
    rng = np.random.default_rng(3)
    batch = 64
    position = rng.uniform(0.0, 1.0, batch)
    width = np.exp(rng.uniform(np.log(MIN_WIDTH), np.log(MAX_WIDTH), batch))
    share = rng.choice([0.0, 0.1, 0.3, FRONT_SHARE], batch)
    x, _ = front_stations(num_x, jnp.asarray(position), jnp.asarray(width), jnp.asarray(share),
                          jnp.dtype(dtype))
    xi = np.sqrt(np.asarray(x, np.float64))
    low = np.arctan(-position / width)
    span = np.arctan((1.0 - position) / width) - low
    cumulative = (1.0 - share) * xi + share * (np.arctan((xi**2 - position) / width) - low) / span
    target = np.linspace(0.0, 1.0, num_x + 1)[:, None]
    np.testing.assert_allclose(cumulative, np.broadcast_to(target, cumulative.shape), rtol=0,
                               atol=tolerance)


def _largest_intermediate(jaxpr):
    """The most elements of any value a jaxpr (and the jaxprs inside it) computes."""
    largest = 0
    for equation in jaxpr.eqns:
        for out in equation.outvars:
            largest = max(largest, int(np.prod(getattr(out.aval, "shape", ()))))
        for param in equation.params.values():
            for inner in param if isinstance(param, (list, tuple)) else [param]:
                inner = getattr(inner, "jaxpr", inner)
                if hasattr(inner, "eqns"):
                    largest = max(largest, _largest_intermediate(inner))
    return largest


def test_placing_the_stations_holds_no_array_larger_than_the_stations():
    # The bracket of each station in the table of F is searched, not counted: a count of the
    # comparisons held 257 × (num_x + 1) × B values (for 1600 heaps on 96 stations 320 MB,
    # as long to compute as the default grid's march).
    batch, num_x = 64, 1024
    leaves = (jnp.full(batch, 0.5), jnp.full(batch, 0.01), jnp.full(batch, 0.5))
    closed = jax.make_jaxpr(lambda p, w, s: front_stations(num_x, p, w, s, jnp.float64))(*leaves)
    assert _largest_intermediate(closed.jaxpr) <= (num_x + 1) * batch


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_front_is_extrapolated_from_the_two_prepasses(sign):
    """Each pre-pass (backward Euler, first order in x) sees the front late by C Δx; the two
    extrapolate to where it is. A deposit stepping at 0.4 + 0.6/N on N stations is placed at
    0.4, where either pass alone is more than 9e-3 off."""
    (fine_x, _), (coarse_x, _) = prepass_grids()
    c0 = jnp.array([0.5, 0.5])

    def deposits(num_x):
        x = jnp.asarray(Grid(num_x=num_x, grading="quadratic").x_stations())
        step = 0.5 + sign * 0.5 * jnp.tanh((0.4 + 0.6 / num_x - x) / 0.03)
        return x, jnp.stack([step.at[0].set(0.5), jnp.full_like(x, 0.5)])

    (x, deposit), (x_half, deposit_half) = deposits(fine_x), deposits(coarse_x)
    position, width, share = _rounded_front(x, deposit, c0, x_half, deposit_half)
    assert abs(float(position[0]) - 0.4) < 2e-3
    for single in (half_drop_crossing(x, deposit, c0),
                   half_drop_crossing(x_half, deposit_half, c0)):
        assert abs(float(single[0]) - 0.4) > 9e-3
    steps = float(position[0]) / POSITION_STEP
    assert steps == pytest.approx(round(steps), abs=1e-9)
    assert float(share[0]) == pytest.approx(FRONT_SHARE, rel=1e-12)
    assert float(share[1]) == 0.0
    assert MIN_WIDTH <= float(width[0]) <= MAX_WIDTH
    # a coarser pass without that front (flat): the finer pass's own position is kept
    flat_half = jnp.full_like(deposit_half, 0.5)
    alone, _, _ = _rounded_front(x, deposit, c0, x_half, flat_half)
    assert abs(float(alone[0]) - float(half_drop_crossing(x, deposit, c0)[0])) <= POSITION_STEP


def test_the_stations_move_smoothly_with_the_parameters():
    """Inside the table of ``segjax._front_table`` the cluster is a smooth function of
    (Λ, Pe, c0): a relative change of 1e-4 in Λ moves the stations, by less than 1e-5, and
    I_d along a line in Λ has no jumps. On the line, 81 values of Λ in [0.08, 0.16] at
    Pe = 100 where the drop passes 0.3, its second differences stay within twice their
    median (1.15 times); with the cluster measured by the pre-passes and rounded, where the
    rounded share changed, I_d jumped and the largest was 11 times the median."""
    grid = Grid(num_x=48, num_z=16, grading="front")
    a = np.asarray(segjax.solve(3.0, 50.0, grid=grid, warn=False).x)
    b = np.asarray(segjax.solve(3.0 * (1 + 1e-4), 50.0, grid=grid, warn=False).x)
    assert 0.0 < np.max(np.abs(a - b)) < 1e-5
    far = segjax.solve(0.05, 50.0, grid=grid, warn=False).x
    assert np.max(np.abs(np.asarray(far) - a)) > 1e-3
    values = np.asarray(segjax.intensity(np.geomspace(0.08, 0.16, 81), 100.0, grid=grid,
                                         warn=False))
    second = np.abs(np.diff(values, 2))
    assert np.max(second) <= 2.0 * np.median(second)


@pytest.mark.parametrize("lam, pe, c0", [(100.0, 1000.0, 0.5), (10.0, 300.0, 0.3),
                                         (30.0, 100.0, 0.7)])
def test_the_stations_gather_where_the_deposit_drops(lam, pe, c0):
    """Where segregation is strong the deposit drops from ≈ 1 to ≈ 0 within a few 1e-3 of x:
    the stations around the drop are about as close as anywhere in the cluster, not the
    quadratic grading's 1.5e-2 (with the front located by one 32 × 16 pre-pass the cluster
    sat past the drop, and the stations there were 3.0 and 3.2 times the cluster's closest at
    (100, 1000) and (30, 100); now 1.05 and 1.3)."""
    solution = segjax.solve(lam, pe, c0=c0, grid=FRONT, warn=False)
    x, deposit = np.asarray(solution.x), np.asarray(solution.deposit)
    peak = int(np.argmax(deposit))
    middle = 0.5 * (deposit[peak] + deposit[peak:].min())
    drop = peak + int(np.argmax(deposit[peak:] < middle))  # the first station past the drop
    assert deposit[peak] > 0.95 and deposit[drop - 1] > middle > deposit[drop]
    spacing = np.diff(x)
    cluster = spacing[x[:-1] > 0.1]  # past the feed's own fine stations
    assert spacing[drop - 1] < 2.0 * cluster.min()


def test_front_stations_resolve_the_front_in_x():
    """At strong segregation and moderate Pe the error of the default grid is the front's in
    x: with the stations that follow it, 96 steps come within 1e-3 of 2048 quadratic steps on
    the same z grid, where the quadratic 96 are more than 5e-3 off."""
    lam, pe = jnp.array([30.0, 100.0]), jnp.array([10.0, 1.0])
    converged_in_x = segjax.intensity(lam, pe, grid=Grid(num_x=2048, grading="quadratic"),
                                      warn=False)
    quadratic = segjax.intensity(lam, pe, grid=QUADRATIC, warn=False)
    front = segjax.intensity(lam, pe, grid=FRONT, warn=False)
    assert np.all(np.abs(np.asarray(quadratic - converged_in_x)) > 5e-3)
    assert np.all(np.abs(np.asarray(front - converged_in_x)) < 1e-3)


def test_mass_and_bounds_at_extreme_cases():
    lam = jnp.array([100.0, 30.0, 1e-3, 10.0])
    pe = jnp.array([1e4, 1000.0, 1.0, 100.0])
    solution = segjax.solve(lam, pe, grid=FRONT, warn=False)
    deposit = np.asarray(solution.deposit)
    assert np.all(np.isfinite(deposit))
    mass = np.sum(np.asarray(solution.weights) * deposit, axis=-1)
    np.testing.assert_allclose(mass, 0.5, rtol=0, atol=1e-13)
    assert float(np.max(np.asarray(solution.status.bound_violation))) <= 1e-9
    assert np.all(np.diff(np.asarray(solution.x), axis=-1) > 0)
    assert np.asarray(solution.x).shape == (4, 97)


def test_the_large_species_has_the_same_stations_and_intensity():
    small = segjax.solve(10.0, 100.0, grid=FRONT, warn=False)
    large = segjax.solve(10.0, 100.0, species="large", grid=FRONT, warn=False)
    np.testing.assert_allclose(np.asarray(large.x), np.asarray(small.x), atol=1e-14)
    np.testing.assert_allclose(np.asarray(large.deposit), 1.0 - np.asarray(small.deposit),
                               atol=1e-12)
    assert float(large.intensity) == pytest.approx(float(small.intensity), abs=1e-12)


def test_the_intensity_path_and_the_full_solve_agree():
    lam, pe = jnp.array([0.83, 10.0]), jnp.array([19.4, 100.0])
    lean = segjax.intensity(lam, pe, grid=FRONT, warn=False)
    full = segjax.solve(lam, pe, grid=FRONT, warn=False)
    np.testing.assert_allclose(np.asarray(lean), np.asarray(full.intensity), rtol=0,
                               atol=1e-15)


def test_a_sweep_over_the_plane_compiles_once():
    grid = Grid(num_x=40, num_z=16, grading="front")
    before = segjax._solve.TRACE_COUNT["solve"]
    for lam in (0.5, 5.0, 50.0):
        segjax.intensity(jnp.full((3,), lam), jnp.array([10.0, 100.0, 1000.0]), grid=grid,
                         warn=False)
    assert segjax._solve.TRACE_COUNT["solve"] - before == 1


def test_gradient_against_central_differences():
    """The stations are piecewise constant in the parameters: away from their jumps the
    gradient is the derivative of the computed I_d (and central differences agree)."""
    def intensity(lam, pe):
        return segjax.intensity(lam, pe, grid=FRONT, warn=False)

    for lam, pe in ((0.83, 19.4), (30.0, 10.0), (3.0, 50.0)):
        grad = jax.grad(intensity, argnums=(0, 1))(lam, pe)
        for k, (g, step) in enumerate(zip(grad, (lam * 1e-4, pe * 1e-4), strict=True)):
            plus = (lam + step, pe) if k == 0 else (lam, pe + step)
            minus = (lam - step, pe) if k == 0 else (lam, pe - step)
            difference = (intensity(*plus) - intensity(*minus)) / (2 * step)
            assert float(g) == pytest.approx(float(difference), rel=1e-5)


def test_vmap_is_the_batched_solve():
    lam, pe = jnp.array([0.3, 3.0, 30.0]), jnp.array([200.0, 50.0, 10.0])
    mapped = jax.vmap(lambda a, b: segjax.intensity(a, b, grid=FRONT, warn=False))(lam, pe)
    batched = segjax.intensity(lam, pe, grid=FRONT, warn=False)
    np.testing.assert_allclose(np.asarray(mapped), np.asarray(batched), rtol=0, atol=1e-14)


def test_vmap_on_front_stations_keeps_the_safeguards_conds():
    """A user's vmap is folded into the batch, so each ``lax.cond`` of the safeguard stays a
    cond (unfolded, vmap makes it a ``select`` that runs the retry at every step). On front
    stations, whose step lengths are per heap, the rule used to miss the stations and run
    unfolded: 0 conds against the batched call's 2."""
    grid = Grid(num_x=24, num_z=12, grading="front")
    lam, pe = jnp.array([0.3, 3.0, 30.0]), jnp.array([200.0, 50.0, 10.0])

    def conds(function):
        return str(jax.make_jaxpr(function)(lam, pe)).count("cond[")

    batched = conds(lambda a, b: segjax.intensity(a, b, grid=grid, warn=False))
    mapped = conds(jax.vmap(lambda a, b: segjax.intensity(a, b, grid=grid, warn=False)))
    assert batched > 0 and mapped == batched


def test_bad_uses_say_what_to_do():
    with pytest.raises(ValueError, match="grading 'front' needs flux='capped'"):
        Grid(grading="front", flux="fitted", scheme="tr_bdf2")
    with pytest.raises(ValueError, match="Solution.x"):
        FRONT.x_stations()
