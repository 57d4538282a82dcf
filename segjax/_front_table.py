"""Where each heap's front stations cluster, read off a table instead of measured per solve.

``Grid(grading="front")`` clusters a share of each heap's x stations around its deposit front
(``segjax._stations``). The front's position x_f, its width w and the deposit's drop are
measured on two coarse backward-Euler pre-passes (``_stations.front_parameters``). Measured
per solve, they cost about one default solve at small batches, and they carry no derivative:
so that ``jax.grad`` is the derivative of the computed I_d, they are rounded, the stations
are piecewise constant in (Λ, Pe, c0), and I_d jumps where a rounded value changes.

Those three numbers depend on (Λ, Pe, c0) alone (the pre-passes' grids are fixed), smoothly.
This module reads them off a table of the pre-passes' own measurements, made once by
``benchmarks/make_front_table.py`` and shipped in ``segjax/data/front_table.npz``:

- nodes 1/8 decade apart in |Λ| over [1e-4, 1e4] and in Pe over [1e-2, 1e6] (the stability
  atlas's range and a decade beyond its upper ends), and 17 feeds uniform in logit
  c0 = ln(c0 / (1 − c0)) over [0.01, 0.99] (c0 of the species solved for: by the symmetry
  c ↦ 1 − c, Λ ↦ −Λ of the equation the large species' front is the small one's at 1 − c0);
- at each node the measured x_f, w and drop (in float32; the drop 0 where there is no front),
  read as x_f, ln w (w clipped first to [``MIN_WIDTH``, ``MAX_WIDTH``], and ``MAX_WIDTH``
  where there is no front) and the drop;
- read by tensor-product cubic splines (``segjax._spline``, as the tabulated intensity), then
  clipped as the measured values are (``_stations.cluster``).

Inside the table's domain the stations are then a smooth function of (Λ, Pe, c0): the
derivative of a solve on them includes the stations' motion (``_stations.front_stations``
differentiates the inversion), and I_d has no jumps from the stations. Outside it the
pre-passes still measure the front (rounded, as before). The table is a snapshot of the
pre-passes: ``tests/test_front_table.py`` re-measures some of its nodes and fails where the
solver no longer agrees with it.
"""

from __future__ import annotations

import functools
from importlib import resources
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._spline import TensorSpline, logit
from ._stations import MAX_WIDTH, MIN_WIDTH, cluster

FRONT_TABLE_FILE = "front_table.npz"
"""The table's file in ``segjax/data``."""

LOG_LAM_NODES = np.linspace(-4.0, 4.0, 65)
LOG_PE_NODES = np.linspace(-2.0, 6.0, 65)
FEED_NODES = 1.0 / (1.0 + np.exp(-np.linspace(-np.log(99.0), np.log(99.0), 17)))
"""The table's nodes: log10 |Λ|, log10 Pe, and the feed (uniform in logit c0)."""

LAM_SPAN = (10.0 ** LOG_LAM_NODES[0], 10.0 ** LOG_LAM_NODES[-1])
PE_SPAN = (10.0 ** LOG_PE_NODES[0], 10.0 ** LOG_PE_NODES[-1])
FEED_SPAN = (0.01, 0.99)
"""Where the table answers: |Λ|, Pe, and c0 of the species solved for."""


class FrontTable(NamedTuple):
    """The shipped table's splines of x_f, ln w and the drop (the file also holds the solver
    fingerprint and the command that made it)."""

    position: TensorSpline
    log_width: TensorSpline
    drop: TensorSpline


def table_values(position, width, drop):
    """The values a table stores at its nodes, from measured (x_f, w, drop) (NumPy): x_f,
    ln w with w clipped to [``MIN_WIDTH``, ``MAX_WIDTH``] and ``MAX_WIDTH`` where there is no
    front, and the drop."""
    front = drop > 0
    width = np.where(front, np.clip(width, MIN_WIDTH, MAX_WIDTH), MAX_WIDTH)
    return position, np.log(width), drop


def stored_table() -> dict:
    """The arrays of ``segjax/data/front_table.npz``: the nodes, the measured position, width
    and drop (float32), the solver fingerprint and the command that made it."""
    with resources.files("segjax").joinpath("data", FRONT_TABLE_FILE).open("rb") as handle:
        return dict(np.load(handle))


def stored_values(data: dict):
    """:func:`table_values` of the measurements in ``data`` (:func:`stored_table`), in
    float64."""
    return table_values(*(data[name].astype(float) for name in ("position", "width", "drop")))


@functools.lru_cache(maxsize=1)
def front_table() -> FrontTable:
    """The table of ``segjax/data/front_table.npz`` and its splines (read once)."""
    data = stored_table()
    axes = (LOG_LAM_NODES, LOG_PE_NODES, logit(FEED_NODES))
    for name, nodes in zip(("log_lam", "log_pe", "c0"), (LOG_LAM_NODES, LOG_PE_NODES,
                                                        FEED_NODES), strict=True):
        if not np.allclose(data[name], nodes, rtol=0, atol=1e-12):
            raise ValueError(f"{FRONT_TABLE_FILE}: its {name} nodes are not the module's")
    values = stored_values(data)
    splines = []
    # On the device once, and concrete even where the first call is inside a trace.
    with jax.ensure_compile_time_eval():
        for value in values:
            spline = TensorSpline.interpolating(axes, value)
            splines.append(spline._replace(starts=jnp.asarray(spline.starts),
                                           steps=jnp.asarray(spline.steps),
                                           coefficients=jnp.asarray(spline.coefficients)))
    return FrontTable(*splines)


def inside_table(lam, inv_pe, c0):
    """Where (Λ, 1/Pe, c0) lie in the table's domain (arrays of one shape; Λ signed, c0 of
    the species solved for)."""
    feed = jnp.where(lam < 0, 1.0 - c0, c0)
    magnitude = jnp.abs(lam)
    return ((magnitude >= LAM_SPAN[0]) & (magnitude <= LAM_SPAN[1])
            & (inv_pe >= 1.0 / PE_SPAN[1]) & (inv_pe <= 1.0 / PE_SPAN[0])
            & (feed >= FEED_SPAN[0]) & (feed <= FEED_SPAN[1]))


def tabulated_cluster(lam, inv_pe, c0):
    """The front cluster (x_f, w, s) of ``_stations.cluster`` read off the table, and where
    the heaps lie inside it; each (B,). Differentiable in Λ, 1/Pe, c0 inside; outside the
    values are those of a point of the domain, and carry no derivative."""
    inside = inside_table(lam, inv_pe, c0)
    # Outside, a harmless point: its logarithms' derivatives would be NaN at Λ = 0 or c0 = 1,
    # and NaN times the zero cotangent of the unselected branch is still NaN.
    safe_lam = jnp.where(inside, jnp.abs(lam), 1.0)
    safe_inv_pe = jnp.where(inside, inv_pe, 1.0)
    safe_feed = jnp.where(inside, jnp.where(lam < 0, 1.0 - c0, c0), 0.5)
    points = jnp.stack([jnp.log10(safe_lam), -jnp.log10(safe_inv_pe), logit(safe_feed)],
                       axis=-1)
    table = front_table()
    position, log_width, drop = (jax.vmap(spline)(points)
                                 for spline in (table.position, table.log_width, table.drop))
    return (*cluster(position, jnp.exp(log_width), drop), inside)
