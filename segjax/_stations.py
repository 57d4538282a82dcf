"""x stations that follow each heap's deposit front (``Grid(grading="front")``).

Where segregation is strong (Λ·Pe ≳ 100) the deposit c(x, −1) is a step: the small grains
form a bottom layer that the bed consumes, and when it is used up (at x_f ≈ c0 in the fully
segregated limit, by mass balance) the deposit drops from ≈ 1 to ≈ 0 over a width of order
1/(Λ Pe h(−1)) in z, a few 10⁻³ in x. The quadratic stations x = ξ² are ≈ 1.5·10⁻² apart there
(96 steps): the front is smeared over several stations, the march falls back to first order,
and I_d is 1–5·10⁻² short (measured at Λ·Pe ≥ 100 on the 12 × 12 plane of
``benchmarks/plane.py``). These stations keep the quadratic grading's resolution of the feed
and put a share of them around the front, per heap:

1. two pre-passes on coarse grids (``PREPASS_GRID``: 64 × 16, and the same with half the
   stations, 32 × 16; backward Euler; together 1/3 of the default grid's cells) give the
   deposit. On each, the front is where y = ±(c − c0) (the sign that of the first departure:
   + for the small grains) falls through the middle of its drop after its maximum, between
   the maximum and the lowest value after it (linear interpolation between the stations).
   Backward Euler is first order in x and its front is late by about C Δx (on 32 × 16 by
   2·10⁻² at the median of the plane's strong fronts): the two positions extrapolate to
   x_f = 2 x_64 − x_32 (median error 2·10⁻³, against 2·10⁻² for the crossing on 32 stations
   alone and 1.2·10⁻² for the midpoint of the steepest coarse interval used before; measured
   against 1536 stations on the 12 × 12 plane). The width is w = ¼ drop / slope on the 64
   stations (the steepest descent), clipped to [``MIN_WIDTH``, ``MAX_WIDTH``];
2. the stations equidistribute the density ρ(x) = (1 − s) ρ_q(x) + s ρ_f(x), ρ_q = 1/(2√x)
   the quadratic grading's and ρ_f a Cauchy (Lorentz) density of centre x_f and width w
   truncated to [0, 1], with share s = ``FRONT_SHARE`` · min(1, drop): a heap without a front
   keeps the quadratic stations. In ξ = √x the cumulative share is

       F(ξ) = (1 − s) ξ + s [atan((ξ² − x_f)/w) − a₀] / [atan((1 − x_f)/w) − a₀],
       a₀ = atan(−x_f/w),

   strictly increasing; station n is ξ_n = F⁻¹(n/N) (safeguarded Newton), x_n = ξ_n², and
   1 − x_n = (1 − ξ_n)(1 + ξ_n) without cancellation at the wall.

Inside the domain of the table of ``segjax._front_table`` (|Λ| ∈ [1e-4, 1e4],
Pe ∈ [1e-2, 1e6], c0 ∈ [0.01, 0.99]) the three numbers are not measured per solve but read
off splines through the pre-passes' measurements at the table's nodes: the pre-passes cost
nothing there, the stations are a smooth function of (Λ, Pe, c0), and :func:`front_stations`
differentiates the inversion, so that ``jax.grad`` of a solve includes the stations' motion.

Outside it the pre-passes measure them per solve, and the stations are a piecewise-constant
function of (Λ, Pe, c0): the front's position is rounded to a multiple of
``POSITION_STEP``, its share and width to a few levels (``SHARE_LEVELS``,
``WIDTH_LEVELS``; :func:`round_cluster`). Between the jumps the stations do not move, so the
derivative of the solve on them (no derivative through the pre-passes, which would double the
gradient's compile time) is the derivative of the computed I_d, as central differences see
it. Where a rounded value changes, the stations jump, and I_d with them by
about the grid's own error (the derivative does not see the jump).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

FRONT_SHARE = 0.5
"""Share of the stations given to the front of a fully segregated deposit (drop = 1)."""

MIN_WIDTH = 4e-3
"""Narrowest front cluster (half width at half maximum of ρ_f, in x)."""

MAX_WIDTH = 5e-2
"""Widest front cluster."""

SHARE_LEVELS = 5
"""Levels of the front's share above 0 (0.1, 0.2, …, 0.5 of the stations)."""

WIDTH_LEVELS = 8
"""Log-spaced levels of the front's width from ``MIN_WIDTH`` to ``MAX_WIDTH``."""

PREPASS_GRID = (64, 16)
"""(num_x, num_z) of the finer pre-pass that locates the front; the other has half its
stations (``prepass_grids``)."""

POSITION_STEP = 2.0**-10
"""The front's position is rounded to a multiple of this (about a quarter of ``MIN_WIDTH``)."""

EXTRAPOLATION_LIMIT = 0.1
"""Where the two pre-passes place the front farther apart than this, or the coarser one's drop
is less than half the finer one's (they saw different fronts, or the coarser one none), the
finer one's position is taken as it is."""

PREPASS_SCHEME = dict(scheme="backward_euler", safeguard=False, newton_iterations=4)
"""The pre-pass's scheme: backward Euler (bounded wherever its Newton iteration converges)
without the safeguard's retries, which would double the compile time of a solve. A column it
leaves non-finite places no front (the quadratic stations)."""

_TABLE = 257
"""Points of the table of F in ξ that brackets each station."""

_ITERATIONS = 6
"""Safeguarded Newton iterations for each station inside its bracket."""


def prepass_grids():
    """(num_x, num_z) of the two pre-passes: ``PREPASS_GRID`` and the same with half the
    stations."""
    num_x, num_z = PREPASS_GRID
    return PREPASS_GRID, (num_x // 2, num_z)


class _Drop(NamedTuple):
    """A coarse deposit seen from its front: y = ±(c − c0) (the sign that of the first
    departure: + for the small grains), whether each row is finite, the index of the maximum
    of y, the stations from it on, the maximum and the lowest value after it; rows (B, P)."""

    y: jnp.ndarray
    finite: jnp.ndarray
    peak: jnp.ndarray
    after: jnp.ndarray
    top: jnp.ndarray
    low: jnp.ndarray


def _drop(deposit, c0) -> _Drop:
    """:class:`_Drop` of deposits (B, P) with feed c0 (B,)."""
    finite = jnp.all(jnp.isfinite(deposit), axis=1)
    deposit = jnp.where(jnp.isfinite(deposit), jnp.clip(deposit, 0.0, 1.0), c0[:, None])
    departure = deposit - c0[:, None]
    # The deposit departs from c0 first in the direction of the species that settles
    # (up for the small grains): y rises to a peak, then falls where there is a front.
    y = jnp.sign(departure[:, 1:2]) * departure
    peak = jnp.argmax(y, axis=1)
    after = jnp.arange(y.shape[1])[None, :] >= peak[:, None]
    top = jnp.take_along_axis(y, peak[:, None], axis=1)[:, 0]
    low = jnp.min(jnp.where(after, y, jnp.inf), axis=1)
    return _Drop(y, finite, peak, after, top, low)


def _crossing(x, drop: _Drop):
    """Where y first falls below the middle of its drop after its maximum, interpolated
    linearly between the stations ``x`` (P,)."""
    y = drop.y
    middle = 0.5 * (drop.top + drop.low)
    below = jnp.clip(jnp.argmax(drop.after & (y < middle[:, None]), axis=1), 1, x.shape[0] - 1)
    left = jnp.take_along_axis(y, (below - 1)[:, None], axis=1)[:, 0]
    right = jnp.take_along_axis(y, below[:, None], axis=1)[:, 0]
    gap = left - right
    fraction = jnp.clip((left - middle) / jnp.where(gap > 0, gap, 1.0), 0.0, 1.0)
    return x[below - 1] + fraction * (x[below] - x[below - 1])


def half_drop_crossing(x, deposit, c0):
    """Where y = ±(c − c0) first falls below the middle of its drop after its maximum,
    interpolated linearly between the stations ``x`` (P,); ``deposit`` (B, P), c0 (B,).
    Returns (B,); meaningful where the deposit has a front (``front_parameters``)."""
    return _crossing(x, _drop(deposit, c0))


def front_parameters(x, deposit, c0, x_half, deposit_half):
    """Position, width and drop of the front of coarse deposits, as measured (not rounded).

    Args:
        x: the finer pre-pass's stations, (P,).
        deposit: c(x, −1) at them, (B, P).
        c0: the feed concentration, (B,).
        x_half, deposit_half: the same on the pre-pass with half the stations.

    Returns:
        ``(position, width, drop)``, each (B,): x_f and w of the module docstring (w not yet
        clipped) and the deposit's drop after its maximum, 0 where the deposit has no front
        (its maximum at the end wall, or a non-finite pass).
    """
    fine, half = _drop(deposit, c0), _drop(deposit_half, c0)
    slope = -jnp.diff(fine.y, axis=1) / jnp.diff(x)[None, :]
    slope = jnp.where(fine.after[:, :-1], slope, -jnp.inf)
    drop = jnp.clip(fine.top - fine.low, 0.0, 1.0)
    width = 0.25 * drop / jnp.maximum(jnp.max(slope, axis=1), 1e-12)
    fine_x, half_x = _crossing(x, fine), _crossing(x_half, half)
    # The coarser pass must see the same front: a drop of at least half the finer one's, near.
    trusted = (half.finite & (half.top - half.low >= 0.5 * drop)
               & (jnp.abs(fine_x - half_x) <= EXTRAPOLATION_LIMIT))
    position = jnp.where(trusted, 2.0 * fine_x - half_x, fine_x)
    has_front = (fine.peak < x.shape[0] - 1) & fine.finite
    return position, width, jnp.where(has_front, drop, 0.0)


def cluster(position, width, drop):
    """The cluster of stations that :func:`front_parameters` asks for: the position clipped
    into (0, 1), the width into [``MIN_WIDTH``, ``MAX_WIDTH``], and the share
    s = ``FRONT_SHARE`` · min(1, drop); continuous in the three."""
    position = jnp.clip(position, POSITION_STEP, 1.0 - POSITION_STEP)
    width = jnp.clip(width, MIN_WIDTH, MAX_WIDTH)
    return position, width, FRONT_SHARE * jnp.clip(drop, 0.0, 1.0)


def round_cluster(position, width, share):
    """The cluster rounded: the position to a multiple of ``POSITION_STEP``, the share to
    ``SHARE_LEVELS`` and the width to ``WIDTH_LEVELS`` levels (piecewise constant, derivative
    zero)."""
    position = POSITION_STEP * jnp.round(position / POSITION_STEP)
    share = FRONT_SHARE * jnp.round(share / FRONT_SHARE * SHARE_LEVELS) / SHARE_LEVELS
    step = jnp.log(MAX_WIDTH / MIN_WIDTH) / (WIDTH_LEVELS - 1)
    width = MIN_WIDTH * jnp.exp(step * jnp.round(jnp.log(width / MIN_WIDTH) / step))
    return position, width, share


def _cumulative(xi, position, width, share):
    """F(ξ) of the module docstring and dF/dξ (broadcasting)."""
    low = jnp.arctan(-position / width)
    span = jnp.arctan((1.0 - position) / width) - low
    ratio = (xi * xi - position) / width
    value = (1.0 - share) * xi + share * (jnp.arctan(ratio) - low) / span
    slope = (1.0 - share) + share * (2.0 * xi / width) / (1.0 + ratio * ratio) / span
    return value, slope


def front_stations(num_x, position, width, share, dtype):
    """The num_x + 1 stations of each heap and 1 − x at them, each (num_x + 1, B).

    Differentiable in the position, width and share: station n solves F(ξ_n) = n/N, so
    ξ̇_n = −(∂F/∂(x_f, w, s) · (ẋ_f, ẇ, ṡ)) / F'(ξ_n) (the implicit function theorem; the
    Newton iterations that find ξ_n are not differentiated).

    Args:
        num_x: number of x steps.
        position, width, share: x_f, w and s per heap, (B,) (see :func:`cluster`).
        dtype: the solve's dtype.
    """
    position, width, share = (jnp.asarray(a, dtype)[None, :] for a in (position, width, share))
    fixed = [jax.lax.stop_gradient(a) for a in (position, width, share)]

    def cumulative(xi):
        return _cumulative(xi, *fixed)

    target = jnp.linspace(0.0, 1.0, num_x + 1, dtype=dtype)[:, None]
    # Bracket each station between two points of a table of F (``_TABLE`` points in ξ), then
    # safeguarded Newton inside the bracket (a step that would leave it bisects it).
    table = jnp.linspace(0.0, 1.0, _TABLE, dtype=dtype)[:, None]
    values, _ = cumulative(table)  # (_TABLE, B), increasing in ξ
    # The number of table values below each target, per heap, by a binary search. (Counted
    # as a sum of comparisons, an array (_TABLE, num_x + 1, B), it took 214 ms for 1600 heaps
    # on 96 stations and 217 ms for 144 on 1024, against 8 and 3 ms searched: 0.13 ms per heap,
    # where the default grid's whole solve takes 0.2–0.3.) cummax: the search wants sorted
    # values, which F's rounding could in principle break.
    upper = jax.vmap(functools.partial(jnp.searchsorted, side="left"), in_axes=(1, None),
                     out_axes=1)(jax.lax.cummax(values, axis=0), target[:, 0])  # (num_x + 1, B)
    upper = jnp.clip(upper, 1, _TABLE - 1)
    a = jnp.take_along_axis(jnp.broadcast_to(table, values.shape), upper - 1, axis=0)
    b = a + 1.0 / (_TABLE - 1)
    f_a = jnp.take_along_axis(values, upper - 1, axis=0)
    f_b = jnp.take_along_axis(values, upper, axis=0)
    start = a + (b - a) * jnp.clip((target - f_a) / (f_b - f_a), 0.0, 1.0)

    def newton(state):
        xi, a, b = state
        value, slope = cumulative(xi)
        below = value < target
        a, b = jnp.where(below, xi, a), jnp.where(below, b, xi)
        step = xi - (value - target) / slope
        inside = (step >= a) & (step <= b)
        new = jnp.where(inside, step, 0.5 * (a + b))
        # converged to rounding: stay (a rounding-sized step just outside the bracket would
        # otherwise bisect it, far from the root)
        done = jnp.abs(value - target) <= 8.0 * jnp.finfo(dtype).eps
        return jnp.where(done, xi, new), a, b

    # A loop, not unrolled: unrolled, XLA's CPU loop emitters (``segjax.configure_cpu()``'s
    # code-generation flags) fuse the iterations into one expression in which each iterate is
    # recomputed for every use (≈ 870 000 lines of LLVM IR for one fusion; the compile of a
    # gradient on these stations took over ten minutes, against 4 s).
    xi = jax.lax.fori_loop(0, _ITERATIONS, lambda _, state: newton(state), (start, a, b))[0]
    # The derivative: F(ξ; p) − F(ξ; p) is 0 in value, ∂F/∂p · ṗ in tangent.
    value, slope = _cumulative(xi, position, width, share)
    xi = xi - (value - jax.lax.stop_gradient(value)) / jax.lax.stop_gradient(slope)
    xi = xi.at[0].set(0.0).at[-1].set(1.0)
    return xi * xi, (1.0 - xi) * (1.0 + xi)
