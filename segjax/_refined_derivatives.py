"""∂I_d/∂Λ and ∂I_d/∂Pe of refined values, and their refinement to a relative tolerance.

``segjax.refined_intensity(..., derivatives=True)`` returns the derivatives of each value by
forward mode on the grid that gave it. Where the default grid's numerical diffusion replaces
1/Pe its ∂I_d/∂Pe is lost (7e−32 at (Λ, Pe) = (1, 300) against the converged 3.58e−5), and a
grid that gives I_d within 1e−3 need not give its derivatives within a few per cent (512 × 64:
+4.6 % at (1, 300)). With ``derivative_tolerance=r`` the derivatives get an estimate of their
own and a point climbs the ladder until both are within it:

    E_k = 1.25 |D_k − D_{k−1}|   (three rungs converging monotonically, at least first order)
    E_k = 3 |D_k − D_{k−1}|      (otherwise)

(the I_d rule of ``segjax._refine.error_estimate``, applied to D = ∂I_d/∂Λ and ∂I_d/∂Pe on
rungs k, k − 1, k − 2: for the first rung its half and quarter grids), and a derivative is
accepted where

    E_k ≤ r |D_k|   or   E_k |p| ≤ LOG_DERIVATIVE_FLOOR   (p = Λ or Pe)

— the second for derivatives near zero (I_d saturated at 0 or 1), where a relative error has
no meaning and an error of 1e−4 in ∂I_d/∂ln p moves I_d by 1e−6 per per cent of p. A point
that climbs past the grid that gave its I_d takes that rung's I_d, status and I_d estimate
too (the value and its derivatives come from one grid). Where the grid's status says
``resolved`` (at r ≥ 2 %) no estimate is made: at the 674 points of the 40 × 40 (Λ, Pe) plane
that the default grid resolves, its derivatives were within 0.7 % (Λ) and 1.9 % (Pe) of
``Grid.accurate()`` extrapolated against its half grid (``benchmarks/status_derivatives.py``;
the worst of both at (0.215, 143)); 2 % is the smallest tolerance that evidence supports.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._climb import climb
from ._grid import Grid
from ._refine import error_estimate, padded_calls
from ._solve import SolveStatus
from ._solve import intensity as solve_intensity

DERIVATIVE_STATUS_TOLERANCE = 0.02
"""The relative derivative error that ``SolveStatus.resolved`` is trusted to bound (see the
module docstring); below it every point needs an estimate."""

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


def derivatives_on(grid: Grid, lam, pe, c0):
    """(I_d, status, ∂I_d/∂Λ, ∂I_d/∂Pe) (NumPy) at flat (Λ, Pe) on ``grid``, in padded
    batches (at most four compiled sizes per grid)."""
    value, status, d_lam, d_pe = padded_calls(_tangent_solver(grid), lam, pe, c0)
    return value, SolveStatus(*status), d_lam, d_pe


def derivative_accepted(estimate, derivative, parameter, tolerance) -> np.ndarray:
    """Where an estimated derivative error is accepted (module docstring)."""
    with np.errstate(invalid="ignore"):
        return ((estimate <= tolerance * np.abs(derivative))
                | (estimate * np.abs(parameter) <= LOG_DERIVATIVE_FLOOR))


def derivatives_trusted(status, derivative_tolerance) -> np.ndarray:
    """Where the status of a point's grid vouches for its derivatives (no estimate made):
    resolved, at a tolerance of at least :data:`DERIVATIVE_STATUS_TOLERANCE`."""
    return np.asarray(status.resolved, bool) & (
        derivative_tolerance >= DERIVATIVE_STATUS_TOLERANCE)


def refine_derivatives(lam, pe, c0, *, ladder, level, intensity, error, status,
                       derivative_tolerance, d_lam, d_pe):
    """Climb each point whose derivatives are not trusted (:func:`derivatives_trusted`)
    from the rung of its I_d (the first rung for a point of the first grid) until they are
    accepted (``segjax._climb.climb``; flat NumPy arrays in, updated copies out; ``d_lam``,
    ``d_pe`` need to hold only the trusted points'): returns (level, intensity, error,
    status, d_lam, d_pe, d_lam_error, d_pe_error, derivatives_accepted)."""
    n = lam.size
    level, intensity, error = level.copy(), intensity.copy(), error.copy()
    fields = [np.array(a) for a in status]
    d_lam, d_pe = d_lam.copy(), d_pe.copy()
    e_lam, e_pe = np.full(n, np.nan), np.full(n, np.nan)
    trusted = derivatives_trusted(status, derivative_tolerance)

    def solve_on(k, grid, points):
        return derivatives_on(grid, lam[points], pe[points], c0)

    def judge(k, points, finer, lower, lowest):
        value, finer_status, finer_lam, finer_pe = finer
        low = (None,) * 4 if lowest is None else lowest
        est_lam = error_estimate(finer_lam, lower[2], low[2])
        est_pe = error_estimate(finer_pe, lower[3], low[3])
        d_lam[points], d_pe[points], e_lam[points], e_pe[points] = (finer_lam, finer_pe,
                                                                    est_lam, est_pe)
        moved = k > level[points]  # past the grid of its I_d: take that rung's I_d
        if moved.any():
            at = points[moved]
            level[at], intensity[at] = k, value[moved]
            error[at] = error_estimate(value[moved], lower[0][moved],
                                       None if lowest is None else low[0][moved])
            for field, new in zip(fields, finer_status, strict=True):
                field[at] = np.asarray(new)[moved]
        return (derivative_accepted(est_lam, finer_lam, lam[points], derivative_tolerance)
                & derivative_accepted(est_pe, finer_pe, pe[points], derivative_tolerance))

    done = climb(ladder, solve_on, np.where(trusted, 0, np.maximum(level, 1)), judge)
    return (level, intensity, error, SolveStatus(*fields), d_lam, d_pe, e_lam, e_pe, done)
