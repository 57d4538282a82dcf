"""The forward model's grids chosen by refinement: ``fit(..., grid="refined")``.

Beyond the paper's band (Λ·Pe ≳ 30, Pe ≳ 200: constants refitted for another material, data at
fast fills) the default grid is off by up to ~6e-2 in I_d, and where its cell Péclet number
exceeds 2 its numerical diffusion replaces 1/Pe, so ∂I_d/∂Pe — and with it the derivatives in
C_D and β_D — is zero or wrong. A fit there is biased and cannot feel the diffusion constants.

``grid="refined"`` asks :func:`segjax.refined_intensity` which grid each solved condition
needs at the current constants — ``Grid()`` where its status says resolved, else the first
rung of the ladder (front stations with moving z nodes, 512 × 64 … 4096 × 512) whose estimated
I_d error is within the tolerance — and solves each condition on its own grid in the fit
(``_loss.GridGroups``: one batched solve per grid, all in one compiled model). The choice is
made at the initial constants and checked again at the optimum; where a condition needs a
finer grid there, the fit is run again, from the same initial guess, with each condition on
the finer of its two grids.

What it assures is the tolerance on I_d of each solved condition, and for a condition with
deposit observations also an estimated L1 error of its deposit within 2e-3
(:func:`segjax.refined_deposit`), and derivatives of the march on each grid: on
``Grid.stiff()`` ``jax.grad`` was measured within 2 % of the converged ∂I_d/∂Λ, ∂I_d/∂Pe at
99 % and 96 % of a 12 × 12 (Λ, Pe) plane, where the default grid loses (≈ 0) ∂I_d/∂Pe at 12 of
its 114 points (``benchmarks/results/plane_12.md``).
"""

from __future__ import annotations

import numpy as np

from .._constants import ScalingConstants
from .._grid import Grid
from .._kinematics import dimensionless
from .._refine import default_ladder
from .._refined import refined_intensity
from .._refined_deposit import DEPOSIT_TOLERANCE, refined_deposit
from ._loss import Problem

REFINED = "refined"
"""The value of ``fit(grid=...)`` that chooses the grid by refinement."""


def ladder_grids() -> tuple[Grid, ...]:
    """``Grid()`` and the refinement ladder above it (index = level)."""
    return (Grid(), *default_ladder())


def needed_levels(problem: Problem, constants: ScalingConstants, grids: tuple[Grid, ...],
                  tolerance: float = 1e-3, deposit_tolerance: float = DEPOSIT_TOLERANCE,
                  progress: bool = False):
    """(levels, unaccepted): for each solved condition of ``problem``, the level of ``grids``
    (:func:`ladder_grids`) that it needs at ``constants``, and how many conditions no level
    brought within the tolerances (they then sit on the top level): ``tolerance`` on I_d,
    and for a condition with deposit observations also ``deposit_tolerance`` on its deposit
    in L1 (:func:`segjax.refined_deposit`)."""
    size = problem.solve_d_s.shape[0]
    levels = np.zeros(size, int)
    if size == 0:
        return levels, 0
    lam, pe = (np.asarray(a, float) for a in dimensionless(
        problem.solve_d_s, problem.solve_d_l, problem.solve_q, problem.solve_L, constants))
    c0 = np.asarray(problem.solve_c0, float)
    profiled = np.zeros(size, bool)  # conditions with deposit observations
    profiled[np.unique(np.asarray(problem.deposit_condition, int))] = True
    unaccepted = 0
    for feed in np.unique(c0):
        for deposits in (False, True):
            at = (c0 == feed) & (profiled == deposits)
            if not at.any():
                continue
            options = dict(c0=float(feed), tolerance=tolerance, grid=grids[0],
                           ladder=grids[1:])
            refine = refined_deposit if deposits else refined_intensity
            if deposits:  # the profile's own estimate as well (c_l's is c_s's)
                options["deposit_tolerance"] = deposit_tolerance
            refined = refine(lam[at], pe[at], progress=progress, **options)
            levels[at] = refined.level
            unaccepted += int(np.sum(~refined.resolved))
    return levels, unaccepted
