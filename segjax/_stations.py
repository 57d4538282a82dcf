"""x stations that follow each heap's deposit front (``Grid(grading="front")``).

Where segregation is strong (Λ·Pe ≳ 100) the deposit c(x, −1) is a step: the small grains
form a bottom layer that the bed consumes, and when it is used up (at x_f ≈ c0 in the fully
segregated limit, by mass balance) the deposit drops from ≈ 1 to ≈ 0 over a width of order
1/(Λ Pe h(−1)) in z, a few 10⁻³ in x. The quadratic stations x = ξ² are ≈ 1.5·10⁻² apart there
(96 steps): the front is smeared over several stations, the march falls back to first order,
and I_d is 1–5·10⁻² short (measured at Λ·Pe ≥ 100 on the 12 × 12 plane of
``benchmarks/plane.py``). These stations keep the quadratic grading's resolution of the feed
and put a share of them around the front, per heap:

1. a pre-pass on a coarse grid (``PREPASS_GRID``: 32 × 16, backward Euler; 1/9 of the
   default grid's cells) gives the deposit; its front is the steepest descent of
   y = ±(c − c0) after the maximum of y (the sign that of the first departure: + for the
   small grains), at x_f;
   its width is w = ¼ drop / slope, clipped to [``MIN_WIDTH``, ``MAX_WIDTH``];
2. the stations equidistribute the density ρ(x) = (1 − s) ρ_q(x) + s ρ_f(x), ρ_q = 1/(2√x)
   the quadratic grading's and ρ_f a Cauchy (Lorentz) density of centre x_f and width w
   truncated to [0, 1], with share s = ``FRONT_SHARE`` · min(1, drop): a heap without a front
   keeps the quadratic stations. In ξ = √x the cumulative share is

       F(ξ) = (1 − s) ξ + s [atan((ξ² − x_f)/w) − a₀] / [atan((1 − x_f)/w) − a₀],
       a₀ = atan(−x_f/w),

   strictly increasing; station n is ξ_n = F⁻¹(n/N) (safeguarded Newton), x_n = ξ_n², and
   1 − x_n = (1 − ξ_n)(1 + ξ_n) without cancellation at the wall.

The stations are a piecewise-constant function of (Λ, Pe, c0): the front's position is the
midpoint of a coarse interval, its share and width are rounded to a few levels
(``SHARE_LEVELS``, ``WIDTH_LEVELS``). Between the jumps the stations do not move, so the
derivative of the solve on them (no derivative through the pre-pass, which would double the
gradient's compile time) is the derivative of the computed I_d, as central differences see
it. Where a level or the steepest interval changes, the stations jump, and I_d with them by
about the grid's own error (the derivative does not see the jump).
"""

from __future__ import annotations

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

PREPASS_GRID = (32, 16)
"""(num_x, num_z) of the pre-pass that locates the front."""

PREPASS_SCHEME = dict(scheme="backward_euler", safeguard=False, newton_iterations=4)
"""The pre-pass's scheme: backward Euler (bounded wherever its Newton iteration converges)
without the safeguard's retries, which would double the compile time of a solve. A column it
leaves non-finite places no front (the quadratic stations)."""

_TABLE = 257
"""Points of the table of F in ξ that brackets each station."""

_ITERATIONS = 6
"""Safeguarded Newton iterations for each station inside its bracket."""


def locate_front(x, deposit, c0):
    """Position, width and share of the front of coarse deposits.

    Args:
        x: the coarse stations, (P,).
        deposit: c(x, −1) at them, (B, P).
        c0: the feed concentration, (B,).

    Returns:
        ``(position, width, share)``, each (B,): x_f, w and s of the module docstring;
        piecewise constant in ``deposit`` (a midpoint of ``x``, rounded levels), so their
        derivative is zero.
    """
    finite = jnp.all(jnp.isfinite(deposit), axis=1)
    deposit = jnp.where(jnp.isfinite(deposit), jnp.clip(deposit, 0.0, 1.0), c0[:, None])
    departure = deposit - c0[:, None]
    # The deposit departs from c0 first in the direction of the species that settles
    # (up for the small grains): y rises to a peak, then falls where there is a front.
    sign = jnp.sign(departure[:, 1:2])
    y = sign * departure
    peak = jnp.argmax(y, axis=1)
    after = jnp.arange(x.shape[0])[None, :] >= peak[:, None]
    top = jnp.take_along_axis(y, peak[:, None], axis=1)[:, 0]
    low = jnp.min(jnp.where(after, y, jnp.inf), axis=1)
    slope = -jnp.diff(y, axis=1) / jnp.diff(x)[None, :]
    slope = jnp.where(after[:, :-1], slope, -jnp.inf)
    steepest = jnp.argmax(slope, axis=1)
    position = 0.5 * (x[steepest] + x[steepest + 1])
    drop = jnp.clip(top - low, 0.0, 1.0)
    width = jnp.clip(0.25 * drop / jnp.maximum(jnp.max(slope, axis=1), 1e-12),
                     MIN_WIDTH, MAX_WIDTH)
    has_front = (peak < x.shape[0] - 1) & finite
    # Quantized, so that the stations are piecewise constant in the parameters (see the module
    # docstring): the share in steps of FRONT_SHARE / SHARE_LEVELS, the width on a log scale.
    share = jnp.where(has_front, FRONT_SHARE * jnp.round(drop * SHARE_LEVELS) / SHARE_LEVELS,
                      0.0)
    step = jnp.log(MAX_WIDTH / MIN_WIDTH) / (WIDTH_LEVELS - 1)
    width = MIN_WIDTH * jnp.exp(step * jnp.round(jnp.log(width / MIN_WIDTH) / step))
    return position, width, share


def front_stations(num_x, position, width, share, dtype):
    """The num_x + 1 stations of each heap and 1 − x at them, each (num_x + 1, B).

    Args:
        num_x: number of x steps.
        position, width, share: x_f, w and s per heap, (B,) (see :func:`locate_front`).
        dtype: the solve's dtype.
    """
    position, width, share = (jnp.asarray(a, dtype)[None, :] for a in (position, width, share))
    low = jnp.arctan(-position / width)
    span = jnp.arctan((1.0 - position) / width) - low

    def cumulative(xi):
        ratio = (xi * xi - position) / width
        value = (1.0 - share) * xi + share * (jnp.arctan(ratio) - low) / span
        slope = (1.0 - share) + share * (2.0 * xi / width) / (1.0 + ratio * ratio) / span
        return value, slope

    target = jnp.linspace(0.0, 1.0, num_x + 1, dtype=dtype)[:, None]
    # Bracket each station between two points of a table of F (``_TABLE`` points in ξ), then
    # safeguarded Newton inside the bracket (a step that would leave it bisects it).
    table = jnp.linspace(0.0, 1.0, _TABLE, dtype=dtype)[:, None]
    values, _ = cumulative(table)  # (_TABLE, B), increasing in ξ
    upper = jnp.sum(values[:, None, :] < target[None, :, :], axis=0)  # (num_x + 1, B)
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
    xi = xi.at[0].set(0.0).at[-1].set(1.0)
    return xi * xi, (1.0 - xi) * (1.0 + xi)
