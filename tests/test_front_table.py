"""The table of the front stations' cluster (``segjax._front_table``).

Checked: the shipped table is what the pre-passes measure now (a stale table fails); the
splines pass through its nodes; the stations' inversion has the derivative of central
differences; heaps outside the table get the pre-passes' rounded cluster, and a heap's
stations do not depend on the other heaps of its batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax
from segjax import Grid
from segjax._front_table import (
    FEED_NODES,
    LOG_LAM_NODES,
    LOG_PE_NODES,
    inside_table,
    stored_table,
    stored_values,
    tabulated_cluster,
)
from segjax._numerics import Physics
from segjax._solve import prepass_front
from segjax._stations import cluster, front_stations, round_cluster

FRONT = Grid(num_x=48, num_z=16, grading="front")


def _random_nodes(count, seed=0):
    rng = np.random.default_rng(seed)
    i, j, k = (rng.integers(0, len(axis), count) for axis in (LOG_LAM_NODES, LOG_PE_NODES,
                                                               FEED_NODES))
    return (i, j, k), 10.0 ** LOG_LAM_NODES[i], 10.0 ** LOG_PE_NODES[j], FEED_NODES[k]


def test_the_table_is_what_the_prepasses_measure():
    """64 random nodes measured again: the same position, width and drop to the table's
    float32 (relative 1e-6, 1e-9 absolute). Fails
    where the solver's pre-passes changed and the table was not made again
    (``python benchmarks/make_front_table.py --overwrite``)."""
    index, lam, pe, c0 = _random_nodes(64)
    measured = jax.jit(lambda p: prepass_front(p, Grid(grading="front")))(
        Physics(jnp.asarray(lam), jnp.asarray(1.0 / pe), jnp.asarray(c0)))
    stored = stored_table()
    for name, value in zip(("position", "width", "drop"), measured, strict=True):
        np.testing.assert_allclose(np.asarray(value), stored[name][index], rtol=1e-6,
                                   atol=1e-9, err_msg=name)
    assert np.sum(stored["drop"] > 0.5) > 1000  # most strong fronts are in it


def test_the_splines_pass_through_the_nodes():
    index, lam, pe, c0 = _random_nodes(200, seed=1)
    position, width, share, inside = tabulated_cluster(jnp.asarray(lam), jnp.asarray(1.0 / pe),
                                                       jnp.asarray(c0))
    assert bool(jnp.all(inside))
    stored = stored_table()
    values = stored_values(stored)
    expected = cluster(*(jnp.asarray(v[index]) for v in (values[0], np.exp(values[1]),
                                                         values[2])))
    for got, want in zip((position, width, share), expected, strict=True):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-9, atol=1e-9)


def test_the_large_species_reads_the_small_ones_front():
    lam, inv_pe, c0 = jnp.array([10.0, -10.0]), jnp.array([0.01, 0.01]), jnp.array([0.3, 0.7])
    position, width, share, inside = tabulated_cluster(lam, inv_pe, c0)
    for value in (position, width, share):
        assert float(value[0]) == pytest.approx(float(value[1]), rel=1e-12)
    assert bool(jnp.all(inside))
    outside = inside_table(jnp.array([10.0, 1e5, 10.0, 10.0]), jnp.array([0.01, 0.01, 1e-7, 0.01]),
                           jnp.array([0.5, 0.5, 0.5, 0.995]))
    assert np.asarray(outside).tolist() == [True, False, False, False]


def _central_difference(function, point, k, relative):
    """(f(p + h e_k) − f(p − h e_k)) / 2h with h = ``relative`` · p_k."""
    step = relative * point[k]
    plus, minus = list(point), list(point)
    plus[k] += step
    minus[k] -= step
    return (function(*plus) - function(*minus)) / (2 * step)


def test_the_inversion_has_the_derivative_of_central_differences():
    """x_n(x_f, w, s) solves F(√x_n) = n/N: its implicit derivative against central
    differences of the inversion itself, in each of the three."""
    base = (0.45, 0.01, 0.4)

    def stations(position, width, share):
        return front_stations(48, jnp.array([position]), jnp.array([width]),
                              jnp.array([share]), jnp.float64)[0][:, 0]

    derivatives = jax.jacfwd(stations, argnums=(0, 1, 2))(*base)
    for k, derivative in enumerate(derivatives):
        difference = _central_difference(stations, base, k, 1e-6)
        assert float(jnp.max(jnp.abs(difference))) > 1e-3  # the stations do move
        np.testing.assert_allclose(np.asarray(derivative), np.asarray(difference), rtol=1e-5,
                                   atol=1e-8)


@pytest.mark.parametrize("lam, pe, c0, species", [(3.0, 50.0, 0.5, "small"),
                                                  (10.0, 30.0, 0.3, "large")])
def test_the_gradient_follows_the_moving_stations(lam, pe, c0, species):
    """d I_d / d(Λ, Pe, c0) on front stations that move with the parameters: against central
    differences of the same solve (with the stations held, the derivative missed their
    motion)."""
    def intensity(lam, pe, c0):
        return segjax.intensity(lam, pe, c0=c0, species=species, grid=FRONT, warn=False)

    point = (lam, pe, c0)
    grad = jax.grad(intensity, argnums=(0, 1, 2))(*point)
    for k, g in enumerate(grad):
        difference = _central_difference(intensity, point, k, 1e-4)
        assert float(g) == pytest.approx(float(difference), rel=1e-4, abs=1e-8)


def test_outside_the_table_the_prepasses_place_the_stations():
    """Pe = 1e7 lies beyond the table: that heap's cluster is the pre-passes' rounded one,
    and a heap inside keeps the stations it has alone (a heap's stations never depend on the
    others of its batch)."""
    lam, pe = jnp.array([10.0, 10.0]), jnp.array([100.0, 1e7])
    both = np.asarray(segjax.solve(lam, pe, grid=FRONT, warn=False).x)
    alone = np.asarray(segjax.solve(10.0, 100.0, grid=FRONT, warn=False).x)
    np.testing.assert_allclose(both[0], alone, rtol=0, atol=1e-15)
    physics = Physics(lam, 1.0 / pe, jnp.full(2, 0.5))
    rounded = round_cluster(*cluster(*prepass_front(physics, FRONT)))
    expected = front_stations(FRONT.num_x, *rounded, jnp.float64)[0][:, 1]
    np.testing.assert_allclose(both[1], np.asarray(expected), rtol=0, atol=1e-15)
