"""z nodes that follow the layer from station to station (``Grid(z_grading="interface")``).

Where Λ·Pe is large the segregated layer's interface, of width ~ 1/(Λ Pe h), is thinner than a
uniform z cell, and it moves through the layer as x grows. On 48 uniform nodes the node values
then misplace its mass by a fraction of a cell: at x converged (2048 stations) that alone is a
−1.3e-2 error in I_d at (Λ, Pe) = (1, 300), −2.1e-2 at (1, 1000), −2.6e-2 at (3, 1000).
Static node maps do not cure it (``benchmarks/z_maps.py``): refined at the bed they help
where a front crosses the bed and hurt where Λ is small. Here each heap's nodes move.

Placement. Before each step the nodes for the new station are chosen from the current column
c_n(z): the monitor

    M(z) = 1 + β |∂z c| / ∫ |∂z c| dz,   β = SHARE · clip((P − 2)/2, 0, 1)

(P: the heap's cell Péclet number on uniform nodes, Pe max (|w| + |Λ| H) / N_z; so β = 0 and
the nodes stay uniform wherever uniform nodes resolve the layer, and half of them follow ∂z c
from P = 4 on), capped so that no interval is finer than 1/κ of the uniform one
(``REFINEMENT_LIMIT``), piecewise constant over the current intervals and smoothed by
``SMOOTHING_PASSES`` passes of the filter (1, 2, 1)/4, is equidistributed: z_i* = Z(i/N_z),
Z the inverse of the normalised ∫ M dz. The nodes then move only part of the way,
z_{n+1} = z_n + r (z* − z_n) with r = min(1, Δx/ℓ), ℓ = ``RELAXATION_LENGTH``: the capped
flux adds the diffusion ½ |ω_f| Δz_f of the motion relative to the faces, so nodes that jump
with every step smear the layer they follow (measured with a NumPy prototype of this scheme,
2048 × 48: r = 1 left (3, 1000) at −3.6e-2, r = 0.3 at −6.4e-3).
The nodes are placed from the solution without being differentiated (``stop_gradient``):
``jax.grad`` is the derivative of the march on the nodes it used.

The march on moving nodes (arbitrary Lagrangian–Eulerian form). Integrating
∂x(u c) + ∂z F = 0 over the region swept by dual cell i between the stations,

    M_i' c_i' − M_i c_i + Σ_faces ± [Ω_f c_f + Δx (F − w c)_f] = 0,
    M_i = ∫_cell u dz = Ψ(b_{i+1/2}) − Ψ(b_{i−1/2}),   Ψ(z, x) = (1 − x) A e^{kz},

where b are the cell boundaries (midpoints of the nodes) and Ω_f = ∫ (w − u db/dx) dx the
volume flux through the moving face. Along a face that moves linearly between the stations,
d/dx Ψ(b(x), x) = u b' − A e^{kb} = u b' − w − A, so exactly

    Ω_f = Ψ(b_f, x) − Ψ(b_f', x') − A Δx.

Then M' − M + (Ω_{i+1/2} − Ω_{i−1/2}) = 0 identically: a uniform c stays a discrete steady
state (the geometric conservation law), and the deposit's mass balance is as exact as on fixed
nodes. The step is the θ-step of ``step`` with w_f replaced by ω_f = Ω_f/Δx at both stations,
H, Δz and the cell integrals taken at each station's own nodes; the bed (z = −1) and the
free surface (z = 0) do not move. The capped flux's speed bound uses |ω_f| + |Λ h_f|.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._flow import AMPLITUDE, SHEAR_DECAY
from .column import Column

SHARE = 1.0
"""β: the monitor's weight on |∂z c| (1: half the nodes follow the layer, half are uniform)."""

REFINEMENT_LIMIT = 16.0
"""κ: no interval is placed finer than 1/κ of the uniform one (the monitor's |∂z c| term is
capped accordingly). Without a cap the nodes gather into the layer they sharpen until a step
moves them by tens of intervals, and Newton fails there."""

SMOOTHING_PASSES = 4
"""Passes of the (1, 2, 1)/4 filter over the monitor: neighbouring cells differ in size by a
bounded ratio."""

RELAXATION_LENGTH = 1e-3
"""ℓ: the nodes move the fraction min(1, Δx/ℓ) of the way to their equidistributed places per
step (measured on 10 stiff heaps, 96 to 2048 stations: 1e-3 and 3e-3 gave the same within
their spread; 1 per step was worse at 2048 stations)."""


@dataclasses.dataclass(frozen=True)
class MovingColumn(Column):
    """A :class:`Column` whose nodes are those of one station of each heap: every field an
    array leaf, Δz one per interval, shapes (N_z, B) and (N_z + 1, B); ``w_faces`` holds the
    face velocity relative to the moving face, ω_f (module docstring); ``shear_intervals``
    is None (only the fitted flux, not available on moving nodes, reads it)."""


jax.tree_util.register_dataclass(
    MovingColumn, data_fields=["dz", "inflow_volume", "w_faces", "shear_faces",
                               "shear_intervals", "w_bottom"], meta_fields=[])


class ColumnPair(NamedTuple):
    """The z grids of the two stations of a step on moving nodes."""

    now: MovingColumn
    next: MovingColumn


def uniform_nodes(num_z, batch, dtype):
    """The starting nodes z_i = −1 + i/N_z of every heap, shape (N_z + 1, B)."""
    nodes = jnp.linspace(-1.0, 0.0, num_z + 1, dtype=dtype)
    return jnp.broadcast_to(nodes[:, None], (num_z + 1, batch))


def need(cell_peclet):
    """The monitor's weight per heap, from the cell Péclet number of the uniform nodes:
    0 where they resolve the layer (≤ 2: the nodes stay uniform), rising to β at 4."""
    return SHARE * jnp.clip(0.5 * (cell_peclet - 2.0), 0.0, 1.0)


def place_nodes(v, nodes, dx, share=SHARE):
    """The next station's nodes from the current columns ``v`` on ``nodes`` (both
    (N_z + 1, B)), the step length ``dx`` (scalar or (1, B)) and the monitor's weight
    ``share`` (β, scalar or (1, B)); not differentiated."""
    v, nodes = jax.lax.stop_gradient(v), jax.lax.stop_gradient(nodes)
    spacing = jnp.diff(nodes, axis=0)
    slope = jnp.abs(jnp.diff(v, axis=0)) / spacing
    total = jnp.sum(slope * spacing, axis=0, keepdims=True)
    # M ≤ (1 + β) κ: an interval no finer than 1/κ of the uniform one (∫ M dz = 1 + β).
    share = jax.lax.stop_gradient(share)
    cap = ((1.0 + share) * REFINEMENT_LIMIT - 1.0) / jnp.maximum(share, 1e-12)
    monitor = 1.0 + share * jnp.minimum(slope / jnp.maximum(total, jnp.finfo(v.dtype).tiny),
                                        cap)
    monitor = jnp.where(total > 1e-12, monitor, 1.0)  # a flat column: uniform nodes
    for _ in range(SMOOTHING_PASSES):
        padded = jnp.concatenate([monitor[:1], monitor, monitor[-1:]])
        monitor = 0.25 * padded[:-2] + 0.5 * padded[1:-1] + 0.25 * padded[2:]
    cumulative = jnp.concatenate([jnp.zeros_like(monitor[:1]),
                                  jnp.cumsum(monitor * spacing, axis=0)])
    cumulative = cumulative / cumulative[-1:]
    targets = jnp.linspace(0.0, 1.0, nodes.shape[0], dtype=v.dtype)
    placed = jax.vmap(jnp.interp, in_axes=(None, 1, 1), out_axes=1)(targets, cumulative, nodes)
    rate = jnp.minimum(1.0, jax.lax.stop_gradient(dx) / RELAXATION_LENGTH)
    moved = nodes + rate * (placed - nodes)
    return moved.at[0].set(-1.0).at[-1].set(0.0)


def _boundaries(nodes):
    return jnp.concatenate([nodes[:1], 0.5 * (nodes[1:] + nodes[:-1]), nodes[-1:]])


class NodeGeometry(NamedTuple):
    """What a station's z grid takes from its nodes, computed once per station: the march
    carries it from the step that placed the nodes to the step that starts from them (a step
    then evaluates three transcendental functions per node, where evaluating both stations'
    grids and the one at rest afresh took twelve).

    Attributes:
        nodes: the nodes, (N_z + 1, B).
        faces: the interior faces z_f, midpoints of the nodes, (N_z, B).
        growth: e^{k z_f} at the faces, (N_z, B).
        w_boundaries: w = A (e^{kb} − 1) at the cell boundaries b (the bed, the faces, the
            free surface), (N_z + 2, B).
    """

    nodes: jnp.ndarray
    faces: jnp.ndarray
    growth: jnp.ndarray
    w_boundaries: jnp.ndarray


def node_geometry(nodes) -> NodeGeometry:
    """:class:`NodeGeometry` of ``nodes`` (N_z + 1, B)."""
    k, a = float(SHEAR_DECAY), float(AMPLITUDE)  # Python floats: the dtype of the nodes
    faces = 0.5 * (nodes[1:] + nodes[:-1])
    # The bed's w is set to the very number the outflow uses: the deposit's mass balance
    # needs the two to agree to the last bit, and XLA may evaluate expm1 to a different ulp
    # in another fused kernel (carried from step to step, they did not: mass then drifted by
    # ~1e-14 over a march instead of a few 1e-16).
    w = a * jnp.expm1(k * _boundaries(nodes))
    return NodeGeometry(nodes=nodes, faces=faces, growth=jnp.exp(k * faces),
                        w_boundaries=w.at[0].set(_bed_velocity(nodes.dtype)).at[-1].set(0.0))


def _bed_velocity(dtype):
    """w(−1) = A (e^{−k} − 1): one number for the bed's cell boundary and its outflow."""
    k, a = float(SHEAR_DECAY), float(AMPLITUDE)
    return a * jnp.expm1(-k * jnp.ones((), dtype))


def _column(geometry: NodeGeometry, relative) -> MovingColumn:
    """The station's grid, with the step's relative face velocity ``relative``."""
    k, a = float(SHEAR_DECAY), float(AMPLITUDE)
    return MovingColumn(
        dz=jnp.diff(geometry.nodes, axis=0), inflow_volume=jnp.diff(geometry.w_boundaries, axis=0),
        w_faces=relative, shear_faces=a * k**2 * geometry.growth,
        shear_intervals=None,  # the fitted flux's; moving nodes use the capped one
        w_bottom=_bed_velocity(geometry.nodes.dtype))


def columns_between(now: NodeGeometry, after: NodeGeometry, phi_next, dx) -> ColumnPair:
    """The two stations' z grids of a step from the nodes of ``now`` to those of ``after``,
    with the relative face velocity ω_f = Ω_f/Δx of the step (module docstring)."""
    k, a = float(SHEAR_DECAY), float(AMPLITUDE)
    # Ω/Δx = (φ e^{kb} − φ' e^{kb'}) A/Δx − A, written without cancellation:
    # = A e^{kb} (φ − φ')/Δx − A − φ' A e^{kb} (e^{k(b' − b)} − 1)/Δx, and φ − φ' = Δx.
    # (A (e^{kb} − 1) at the faces is w there: the interior of w_boundaries.)
    grow = now.growth * jnp.expm1(k * (after.faces - now.faces))
    relative = now.w_boundaries[1:-1] - phi_next * a * grow / dx
    return ColumnPair(_column(now, relative), _column(after, relative))


def columns_at_rest(now: NodeGeometry) -> ColumnPair:
    """The z grid of a step whose nodes do not move, for both stations: ω_f = w_f."""
    column = _column(now, now.w_boundaries[1:-1])
    return ColumnPair(column, column)
