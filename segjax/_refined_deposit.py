"""Deposits of given heaps refined to a tolerance, each with an estimate of its L1 error.

A fit compares the deposit c(x, −1) with digitized or simulated profiles, so what it feels of
the grid's error is the deposit's, not I_d's: on the default grid at (Λ, Pe) = (3, 50),
(10, 100), (30, 1000) the deposit is off by 1.0e-2 to 1.3e-2 in L1 (its front sits in the
wrong place) where ``Grid.stiff()`` is within 8e-5. :func:`refined_deposit` climbs the
refinement ladder of :func:`segjax.refined_intensity` (front stations with moving z nodes,
512 × 64 … 4096 × 512) until both estimates are within their tolerances:

- I_d: e_k of ``segjax._refine.error_estimate`` (2 |I_k − I_{k−1}|, or 3 × the larger of
  it and |I_{k−1} − I_{k−2}| / 8);
- the deposit, in L1 (∫₀¹ |c_k − c_conv| dx, the piecewise-linear deposit between its
  stations, as a fit interpolates it)::

      d_k = ∫₀¹ |c_k − c_{k−1}| dx
      E_k = 2 d_k                     where 2 d_k ≤ d_{k−1} ≤ 8 d_k (three grids, observed
                                      order 1 to 3)
      E_k = 3 max(d_k, d_{k−1} / 8)   otherwise (3 d_k with two grids only)

  the I_d rule with norms in place of signed differences: a norm has no sign, so "monotone"
  is the shrinking of the difference alone (by 2 to 8 per doubling, as for I_d).

The integral of |c_k − c_{k−1}| is exact for the two piecewise-linear deposits (their stations
merged; on each interval the difference is linear, and where it changes sign the two
triangles are integrated separately).

As for I_d, a point whose status on its grid says ``resolved`` needs no estimate (at
tolerances ≥ the validated 1e-3 and 2e-3 only; below them every point climbs): measured on
the 40 × 40 (Λ, Pe) plane against 4096 × 512 (``benchmarks/status_deposit.py``), the 665
deposits the default grid calls resolved are within 1.1e-3 in L1 (99 % within 7.7e-4) at
c0 = 1/2, the 526 at c0 = 0.9 within 7.3e-5.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._climb import climb
from ._grid import Grid
from ._refine import (
    TWO_GRID_FACTOR,
    accepted,
    default_ladder,
    error_estimate,
    padded_calls,
    three_grid_estimate,
)
from ._refined import check_refine_inputs
from ._solve import SolveStatus
from ._solve import solve as solve_heap
from ._validate import check_bool, check_number

DEPOSIT_TOLERANCE = 2e-3
"""Default L1 tolerance of the deposit, ∫₀¹ |c − c_conv| dx."""

DEPOSIT_STATUS_TOLERANCE = 2e-3
"""The deposit L1 error that ``SolveStatus.resolved`` was measured to bound on the 40 × 40
(Λ, Pe) plane (``benchmarks/status_deposit.py``); below it every point needs an estimate."""


class RefinedDeposit(NamedTuple):
    """Deposits (and I_d) refined to tolerances.

    Per-point arrays have the broadcast shape of (Λ, Pe); ``x``, ``weights`` and ``deposit``
    are tuples with one NumPy array per point, in the C order of that shape (the grids differ
    from point to point, and with them the number of deposit points).

    Attributes:
        x: each heap's deposit points x_n / L.
        weights: their quadrature weights (Σ = 1; I_d = Σ w (c − c̄)² / (c̄ (1 − c̄))).
        deposit: c(x_n, −1) of the species solved for.
        intensity: I_d of that solve.
        error: the estimated |I_d error| (NaN: the grid's status accepted it), as in
            :class:`segjax.RefinedIntensity`.
        deposit_error: the estimated ∫ |c − c_conv| dx (NaN likewise).
        resolved: True where both are accepted: I_d as in :func:`segjax.refined_intensity`
            (its estimate within ``tolerance``, or at a tolerance ≥ 1e-3 its grid's status
            says resolved), and the deposit likewise (its estimate within
            ``deposit_tolerance``, or at a deposit tolerance ≥ 2e-3 that status).
        level: which grid gave each point: 0 the first grid, k the k-th of the ladder.
        status: the :class:`segjax.SolveStatus` of that solve.
        tolerance, deposit_tolerance: what was asked for.
        grids: the first grid, then the ladder (``grids[level]`` gave each point).
    """

    x: tuple
    weights: tuple
    deposit: tuple
    intensity: np.ndarray
    error: np.ndarray
    deposit_error: np.ndarray
    resolved: np.ndarray
    level: np.ndarray
    status: SolveStatus
    tolerance: float
    deposit_tolerance: float
    grids: tuple


def deposit_distance(x_a, c_a, x_b, c_b) -> float:
    """∫₀¹ |c_a − c_b| dx of two piecewise-linear deposits on their own points (exact)."""
    x = np.union1d(x_a, x_b)
    diff = np.interp(x, x_a, c_a) - np.interp(x, x_b, c_b)
    left, right, dx = diff[:-1], diff[1:], np.diff(x)
    same = left * right >= 0.0
    size = np.abs(left) + np.abs(right)
    with np.errstate(invalid="ignore", divide="ignore"):
        crossing = np.where(size > 0.0, (left**2 + right**2) / (2.0 * size), 0.0)
    return float(np.sum(dx * np.where(same, 0.5 * size, crossing)))


def deposit_distances(x_a, c_a, x_b, c_b) -> np.ndarray:
    """:func:`deposit_distance` of each pair of rows (sequences of per-heap arrays)."""
    return np.array([deposit_distance(*rows) for rows in zip(x_a, c_a, x_b, c_b, strict=True)])


def deposit_estimate(finer, lower, lowest=None) -> np.ndarray:
    """E_k of the module docstring from the L1 distances ``finer`` = d_k and ``lower`` =
    d_{k−1} (arrays; ``lower`` None: two grids only)."""
    estimate = TWO_GRID_FACTOR * np.asarray(finer)
    if lower is None:
        return estimate
    return three_grid_estimate(finer, lower)  # norms: no direction to compare


@functools.lru_cache(maxsize=16)
def _deposit_solver(grid: Grid):
    def heaps(lam, pe, c0):
        s = solve_heap(lam, pe, c0=c0, grid=grid, warn=False)
        x = jnp.broadcast_to(s.x, s.deposit.shape)  # stations shared by the batch, or not
        return x, s.weights, s.deposit, s.intensity, s.status

    return jax.jit(heaps)


def _solve_deposits(lam, pe, c0, grid: Grid, progress=False):
    """(x, weights, deposit, I_d, status) (NumPy, points first) at flat (Λ, Pe) on ``grid``,
    in padded batches (at most four compiled sizes per grid)."""
    x, weights, deposit, intensity, status = padded_calls(
        _deposit_solver(grid), lam, pe, c0, progress=progress,
        description=f"deposits on {grid.num_x} × {grid.num_z}")
    return x, weights, deposit, intensity, SolveStatus(*status)


def refined_deposit(lam, pe, *, c0=0.5, species="small", tolerance=1e-3,
                    deposit_tolerance=DEPOSIT_TOLERANCE, grid: Grid | None = None,
                    ladder=None, progress=False) -> RefinedDeposit:
    """Deposits c(x, −1) at (Λ, Pe), each on the coarsest grid that reaches both tolerances.

    Args:
        lam, pe, c0, species, grid, ladder: as in :func:`segjax.refined_intensity`.
        tolerance: the I_d error to reach, in (0, 1) (default 1e-3).
        deposit_tolerance: the deposit's L1 error ∫₀¹ |c − c_conv| dx to reach, in (0, 1)
            (default 2e-3).
        progress: show a progress bar per grid.

    Returns:
        :class:`RefinedDeposit`.

    Host-side (concrete inputs only; for gradients solve on one fixed grid with
    :func:`segjax.solve`). Cost: the solves of :func:`segjax.refined_intensity` with the
    deposit kept (num_x + 1 values per point), and a first call's compilation per grid.

    Example:
        At (Λ, Pe) = (3, 50) the default grid's deposit is off by 1e-2 in L1:

        >>> import segjax
        >>> r = segjax.refined_deposit(3.0, 50.0)  # doctest: +SKIP
        >>> float(r.deposit_error) <= 2e-3, int(r.level) > 0  # doctest: +SKIP
        (True, True)
    """
    lam, pe, signed, shape, grid, ladder = check_refine_inputs(
        lam, pe, c0=c0, species=species, tolerance=tolerance, grid=grid,
        ladder=default_ladder() if ladder is None else ladder, function="refined_deposit")
    check_number("deposit_tolerance", deposit_tolerance, low=0.0, high=1.0)
    check_bool("progress", progress)
    pe = pe.ravel()
    c0 = float(c0)
    x, weights, deposit, value, status = _solve_deposits(signed, pe, c0, grid, progress)
    x, weights, deposit = list(x), list(weights), list(deposit)  # per point: grids differ
    fields = [np.array(a) for a in status]
    n = value.size
    i_error = np.full(n, np.nan)
    d_error = np.full(n, np.nan)
    level = np.zeros(n, int)

    def accept(resolved, i_err, d_err):
        return (accepted(resolved, i_err, tolerance)
                & accepted(resolved, d_err, deposit_tolerance, DEPOSIT_STATUS_TOLERANCE))

    def solve_on(k, rung, points):
        return _solve_deposits(signed[points], pe[points], c0, rung, progress)

    def judge(k, points, finer, lower, lowest):
        fx, fw, fd, fi, fs = finer
        lx, _, ld, li, _ = lower
        distance = deposit_distances(fx, fd, lx, ld)
        lower_distance = None if lowest is None else deposit_distances(lx, ld, lowest[0],
                                                                       lowest[2])
        ie = error_estimate(fi, li, None if lowest is None else lowest[3])
        de = deposit_estimate(distance, lower_distance)
        for j, point in enumerate(points):
            x[point], weights[point], deposit[point] = fx[j], fw[j], fd[j]
        value[points], i_error[points], d_error[points], level[points] = fi, ie, de, k
        for field, new in zip(fields, fs, strict=True):
            field[points] = np.asarray(new)
        return accept(fs.resolved, ie, de) & np.isfinite(fi)

    climb(ladder, solve_on, accept(status.resolved, i_error, d_error), judge, first_grid=grid)
    resolved = accept(SolveStatus(*fields).resolved, i_error, d_error)
    return RefinedDeposit(
        x=tuple(x), weights=tuple(weights), deposit=tuple(deposit),
        intensity=value.reshape(shape), error=i_error.reshape(shape),
        deposit_error=d_error.reshape(shape), resolved=resolved.reshape(shape),
        level=level.reshape(shape), status=SolveStatus(*(f.reshape(shape) for f in fields)),
        tolerance=float(tolerance), deposit_tolerance=float(deposit_tolerance),
        grids=(grid, *ladder))
