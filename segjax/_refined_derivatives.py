"""∂I_d/∂Λ and ∂I_d/∂Pe of refined values, and their refinement to a relative tolerance.

``segjax.refined_intensity(..., derivatives=True)`` returns the derivatives of each value by
forward mode on the grid that gave it. Where the default grid's numerical diffusion replaces
1/Pe its ∂I_d/∂Pe is lost (7e−32 at (Λ, Pe) = (1, 300) against the converged 3.58e−5), and a
grid that gives I_d within 1e−3 need not give its derivatives within a few per cent (512 × 64:
+4.6 % at (1, 300)). With ``derivative_tolerance=r`` the derivatives get an estimate of their
own, and I_d and both derivatives climb the ladder together (tangent solves on every rung,
whose primal is the I_d) until, on one rung, the I_d estimate is within its tolerance and
both derivatives are within r:

    E_k = 2 |Δ_k|                      (three rungs converging monotonically, observed order
                                        1 to 3; Δ_k = D_k − D_{k−1})
    E_k = 3 max(|Δ_k|, |Δ_{k−1}| / 8)   (otherwise)

(the I_d rule of ``segjax._refine.error_estimate``, applied to D = ∂I_d/∂Λ and ∂I_d/∂Pe on
rungs k, k − 1, k − 2: for the first rung its half and quarter grids), and a derivative is
accepted where

    E_k ≤ r |D_k|   or   E_k |p| ≤ LOG_DERIVATIVE_FLOOR   (p = Λ or Pe)

— the second for derivatives near zero (I_d saturated at 0 or 1), where a relative error has
no meaning and an error of 1e−4 in ∂I_d/∂ln p moves I_d by 1e−6 per per cent of p. The
value, its derivatives and their estimates all come from the rung that accepted them. Where
the first grid's status says ``resolved`` (at r ≥ 2 %) the derivatives need no estimate, and
on a rung its status stands in for their estimates likewise: at the 665 points of the 40 × 40
(Λ, Pe) plane that the default grid resolves (c0 = 1/2), its derivatives were within 0.63 % (Λ)
and 1.5 % (Pe) of ``Grid.accurate()`` extrapolated against its half grid
(``benchmarks/status_derivatives.py``; the worst of both at (0.17, 170); before the deposit
jump limit went from 0.1 to 0.09, 674 points and 1.9 % at (0.215, 143)): 2 % is the smallest
tolerance that evidence supports. It holds where the rising species makes up at least half of
the feed (``DERIVATIVE_STATUS_MIN_RISING``; c0 ≤ 1/2 for Λ > 0: at c0 = 0.2 within 0.99 % in
∂I_d/∂Pe, at c0 = 0.1 within 0.81 % under the limit 0.1), not where it is a minority: at
c0 = 0.8, 0.9 and 0.95 resolved points were off by up to 2.8 %, 4.0 % and 4.8 % in ∂I_d/∂Pe
(low Λ, Pe ≈ 120–170, I_d ≈ 0.01–0.06). There every point gets an estimate.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._climb import climb
from ._grid import Grid
from ._refine import accepted, error_estimate, padded_calls
from ._solve import SolveStatus, rising_share
from ._solve import intensity as solve_intensity

DERIVATIVE_STATUS_TOLERANCE = 0.02
"""The relative derivative error that ``SolveStatus.resolved`` is trusted to bound (see the
module docstring); below it every point needs an estimate."""

DERIVATIVE_STATUS_MIN_RISING = 0.5
"""The smallest feed fraction of the rising species (1 − c0 for Λ ≥ 0, c0 for Λ < 0) at which
the status stands in for derivative estimates (module docstring)."""


def status_vouches_for_derivatives(lam, c0) -> np.ndarray:
    """Where ``SolveStatus.resolved`` may stand in for derivative estimates (at tolerances
    ≥ ``DERIVATIVE_STATUS_TOLERANCE``): the rising species is at least half of the feed."""
    return np.asarray(rising_share(np.asarray(lam, float), c0)) >= DERIVATIVE_STATUS_MIN_RISING


LOG_DERIVATIVE_FLOOR = 1e-4
"""Absolute floor on the estimated error of p ∂I_d/∂p (p = Λ, Pe): below it a derivative is
accepted whatever its relative error (near-zero derivatives, saturated I_d)."""


@functools.lru_cache(maxsize=16)
def _tangent_solver(grid: Grid):
    """(I_d, status, ∂I_d/∂Λ, ∂I_d/∂Pe) of a batch on ``grid`` by two forward-mode tangents
    (the columns are independent, so a tangent of ones gives every point its own
    derivative)."""

    def tangents(lam, pe, c0):
        def value(a, b):
            out, status = solve_intensity(a, b, c0=c0, grid=grid, warn=False,
                                          return_status=True)
            return out, status

        ones, zeros = jnp.ones_like(lam), jnp.zeros_like(lam)
        value_out, d_lam, status = jax.jvp(value, (lam, pe), (ones, zeros), has_aux=True)
        _, d_pe, _ = jax.jvp(value, (lam, pe), (zeros, ones), has_aux=True)
        return value_out, status, d_lam, d_pe

    return jax.jit(tangents)


def derivatives_on(grid: Grid, lam, pe, c0, progress=False):
    """(I_d, status, ∂I_d/∂Λ, ∂I_d/∂Pe) (NumPy) at flat (Λ, Pe) on ``grid``, in padded
    batches (at most four compiled sizes per grid)."""
    value, status, d_lam, d_pe = padded_calls(
        _tangent_solver(grid), lam, pe, c0, progress=progress,
        description=f"I_d and derivatives on {grid.num_x} × {grid.num_z}")
    return value, SolveStatus(*status), d_lam, d_pe


def derivative_accepted(estimate, derivative, parameter, tolerance) -> np.ndarray:
    """Where an estimated derivative error is accepted (module docstring)."""
    with np.errstate(invalid="ignore"):
        return ((estimate <= tolerance * np.abs(derivative))
                | (estimate * np.abs(parameter) <= LOG_DERIVATIVE_FLOOR))


def refined_with_derivatives(lam, pe, c0, *, grid, ladder, tolerance, derivative_tolerance,
                             progress=False):
    """I_d and both derivatives refined together (flat NumPy arrays of the points).

    Every point is solved with tangents on ``grid``; where that grid's status does not settle
    both the value and the derivatives it climbs ``ladder`` (``segjax._climb.climb``, tangent
    solves on every rung) until, on one rung, its I_d estimate is within ``tolerance`` (or, at
    a tolerance ≥ 1e-3, the rung's status says resolved: ``segjax._refine.accepted``) and both
    derivatives are accepted (:func:`derivative_accepted`, or at ``derivative_tolerance``
    ≥ 2 % that status, where the rising species is at least half of the feed:
    :func:`status_vouches_for_derivatives`). Value, derivatives and estimates all come from
    that rung.

    Returns:
        (level, intensity, error, status, d_lam, d_pe, d_lam_error, d_pe_error, resolved):
        the estimates NaN where the first grid's status settled the point.
    """
    value, status, d_lam, d_pe = derivatives_on(grid, lam, pe, c0, progress=progress)
    n = lam.size
    fields = [np.array(a) for a in status]
    error, e_lam, e_pe = (np.full(n, np.nan) for _ in range(3))
    level = np.zeros(n, int)

    vouches = status_vouches_for_derivatives(lam, c0)

    def settled(points, resolved, i_err, lam_err, pe_err, dl, dp):
        trusted = accepted(np.asarray(resolved) & vouches[points], np.nan,
                           derivative_tolerance, DERIVATIVE_STATUS_TOLERANCE)
        both = (derivative_accepted(lam_err, dl, lam[points], derivative_tolerance)
                & derivative_accepted(pe_err, dp, pe[points], derivative_tolerance))
        return accepted(resolved, i_err, tolerance) & (trusted | both)

    def solve_on(k, rung, points):
        return derivatives_on(rung, lam[points], pe[points], c0, progress=progress)

    def judge(k, points, finer, lower, lowest):
        finer_value, finer_status, finer_lam, finer_pe = finer
        low = (None,) * 4 if lowest is None else lowest
        estimates = [error_estimate(f, lw, lo) for f, lw, lo in zip(
            (finer_value, finer_lam, finer_pe), (lower[0], lower[2], lower[3]),
            (low[0], low[2], low[3]), strict=True)]
        value[points], d_lam[points], d_pe[points] = finer_value, finer_lam, finer_pe
        error[points], e_lam[points], e_pe[points] = estimates
        level[points] = k
        for field, new in zip(fields, finer_status, strict=True):
            field[points] = np.asarray(new)
        return settled(points, finer_status.resolved, *estimates, finer_lam,
                       finer_pe) & np.isfinite(finer_value)

    first = settled(np.arange(n), status.resolved, error, e_lam, e_pe, d_lam, d_pe)
    resolved = climb(ladder, solve_on, first, judge, first_grid=grid)
    return (level, value, error, SolveStatus(*fields), d_lam, d_pe, e_lam, e_pe, resolved)
