"""Per-point refinement to a tolerance: a ladder of grids, each with an error estimate.

A map over a wide range of (Λ, Pe) mixes heaps that the default grid resolves with heaps whose
interface or deposit front it does not (``SolveStatus.resolved`` False). Solving the whole map
on a fine grid would pay the fine grid's cost at every point; this module pays it only where
it is needed:

1. every point is solved on the map's grid; where its status says ``resolved`` (measured:
   no point of the 40 × 40 (Λ, Pe) plane, the physical band or the stability atlas resolved
   yet off by more than 1e-3) the value is kept — for a tolerance of 1e-3 or more; below it
   the status bounds nothing, and every point goes on;
2. the other points go up a ladder of grids G_1, G_2, …, each the previous one with num_x and
   num_z doubled (by default front stations with moving z nodes: ``Grid.stiff()`` halved,
   512 × 64, then ``Grid.stiff()`` itself, 2048 × 256 and 4096 × 512). On rung k the error
   of I_k is estimated from the rungs below it (for G_1, its half and quarter grids), in the
   manner of Roache's grid convergence index::

       Δ_k = I_k − I_{k−1}
       e_k = 2 |Δ_k|                     where Δ_k and Δ_{k−1} have one sign
                                          and 2 ≤ |Δ_{k−1}| / |Δ_k| ≤ 8
       e_k = 3 max(|Δ_k|, |Δ_{k−1}| / 8)  otherwise (3 |Δ_k| where there is no I_{k−2})

   |Δ_k| is the error of I_k for a first-order scheme (the steps at sharp fronts fall back to
   backward Euler), and less for a higher order; three grids that converge monotonically at an
   observed order between 1 and 3 earn the small safety factor, two grids alone (or three that
   do not) the large one. Differences that shrink more than 8-fold (faster than third order,
   which no step of the march has) mean that the lowest grid was not yet converging, and the
   small Δ_k may be a crossing, not convergence: at (Λ, Pe) = (1.43, 289) the errors on
   128 × 16, 256 × 32 and 512 × 64 are −8.7e-3, +4.9e-4 and +8.8e-4 (the values overshoot,
   then drift away; |Δ_{k−1}| / |Δ_k| = 24), and 1.25 |Δ_k| = 4.9e-4 was below the error. There
   the estimate takes Δ_k at least as large as third-order convergence from Δ_{k−1} would
   leave it, |Δ_{k−1}| / 8. Measured over the 40 × 40 plane (first and second rung): estimates
   below their errors 39 and 33 with the factor 1.25 for any ratio ≥ 2, 17 and 14 with the
   ceiling at 8 alone, 3 and 1 with the floor |Δ_{k−1}| / 8 as well (the largest such error
   8.8e-4, 6.7e-4, 2.1e-4), for 336, 366, 398 points on the second rung and 45, 62, 92 on the
   third (``benchmarks/results/refinement_40.md``).

   The small factor is 2, not the 1.25 of Roache's index: on front stations whose cluster
   moves smoothly with (Λ, Pe) the rungs are not yet asymptotic at the stiff corners. At
   (Λ, Pe) = (10, 1000) the differences from 128 × 16 up to 8192 × 1024 shrink 3.2-, 2.7-,
   1.3-, 1.7- and 2.5-fold, and 1024 × 128, 5.0e-4 off, had 1.25 |Δ_k| = 4.3e-4. Over the
   40 × 40 plane (rungs 512 × 64, 1024 × 128, 2048 × 256 solved at every point), of the
   points off by more than 1e-4 those with an error above 0.7 of the estimate were 32, 16
   and 4 with 1.25, 2, 0 and 4 with 2 (the worst error / estimate 1.33, 0.96, 2.2 with 1.25;
   0.83, 0.60, 1.4 with 2, the last at errors of 1.2e-4 on 2048 × 256).

   A point leaves the ladder where e_k ≤ tolerance, or (tolerance ≥ 1e-3) where its status on
   G_k says ``resolved``;
3. points that leave no rung keep the finest value, with their estimate, and count as not
   resolved.

Measured on the 40 × 40 plane Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3] against its 8192 × 1024
reference (``benchmarks/refinement.py``, ``benchmarks/results/refinement_40.md``): at
tolerance 1e-3 no accepted point is off by more than 1e-3 (plus the reference's own
uncertainty), and asked for 3e-4 (``benchmarks/results/refinement_40_3e-4.md``) none of the
93 % of the points it accepted was off by more than 3e-4 (under the first form of the rule,
without the ceiling and floor above, 2 were, by up to 3.5× their estimate). Below 3e-4 the
estimate is untested.

Everything here runs on the host between compiled chunk solves (``segjax._phase.solve_points``),
so it refines concrete values; it is not differentiable (for gradients, solve on one fixed
grid). Each rung compiles once per batch size (at most four: ``segjax._phase._batch_size``),
whatever the number of points it refines.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
from tqdm.auto import tqdm

from ._climb import climb, first_rung_above
from ._grid import Grid
from ._solve import SolveStatus

TWO_GRID_FACTOR = 3.0
"""Safety factor on |I_k − I_{k−1}| where two grids are all the evidence (see the module
docstring)."""

THREE_GRID_FACTOR = 2.0
"""Safety factor on |I_k − I_{k−1}| where three grids show monotone convergence at an observed
order between 1 and 3 (see the module docstring)."""

CONVERGENCE_RATIOS = (2.0, 8.0)
"""The ratios |Δ_{k−1}| / |Δ_k| of successive differences (observed orders 1 to 3) for which
three grids earn :data:`THREE_GRID_FACTOR`; above the upper one the lowest grid is taken to be
outside the range where the differences shrink at the march's order, and |Δ_{k−1}| divided
by it is the least Δ_k the estimate assumes (see the module docstring)."""


def converging(step, before) -> np.ndarray:
    """Where successive differences ``before`` (coarser pair) and ``step`` (finer pair) shrink
    at an observed order between 1 and 3: ratio |before| / |step| within
    :data:`CONVERGENCE_RATIOS` (signs are the caller's concern)."""
    low, high = CONVERGENCE_RATIOS
    step, before = np.abs(step), np.abs(before)
    return (before >= low * step) & (before <= high * step)


STATUS_TOLERANCE = 1e-3
"""The I_d error that ``SolveStatus.resolved`` was measured to bound (no resolved point of
the (Λ, Pe) plane, the physical band or the stability atlas off by more than it). For a
smaller tolerance the status accepts nothing: every point needs an estimate."""


def accepted(resolved, error, tolerance, status_tolerance=STATUS_TOLERANCE) -> np.ndarray:
    """Where a value counts as within ``tolerance``: its estimate ``error`` is (NaN: none
    made), or — at a tolerance of at least ``status_tolerance``, the error the status was
    measured to bound (:data:`STATUS_TOLERANCE` for I_d) — its status says ``resolved``."""
    trusted = np.asarray(resolved, bool) & (tolerance >= status_tolerance)
    with np.errstate(invalid="ignore"):
        return trusted | (np.asarray(error) <= tolerance)


def error_estimate(finer, lower, lowest=None):
    """The estimate e_k of the error of ``finer`` = I_k from the rungs below (NumPy arrays).

    With Δ_k = I_k − I_{k−1} and Δ_{k−1} = I_{k−1} − I_{k−2}: e_k = 2 |Δ_k| where Δ_k and
    Δ_{k−1} have the same sign and 2 ≤ |Δ_{k−1}| / |Δ_k| ≤ 8 (monotone, observed order 1 to 3:
    :func:`converging`); otherwise e_k = 3 max(|Δ_k|, |Δ_{k−1}| / 8), and without
    ``lowest`` = I_{k−2}, 3 |Δ_k|.
    """
    step = finer - lower
    if lowest is None:
        return TWO_GRID_FACTOR * np.abs(step)
    before = lower - lowest
    return three_grid_estimate(step, before, one_direction=step * before > 0)


def three_grid_estimate(step, before, one_direction=True) -> np.ndarray:
    """2 |step| where the grids moved ``one_direction`` and :func:`converging`, else
    3 max(|step|, |before| / 8): the rule of the module docstring from the finer pair's
    difference ``step`` and the coarser pair's ``before`` (signed values, or norms)."""
    step, before = np.abs(step), np.abs(before)
    small = np.asarray(one_direction) & converging(step, before)
    return np.where(small, THREE_GRID_FACTOR * step,
                    TWO_GRID_FACTOR * np.maximum(step, before / CONVERGENCE_RATIOS[1]))


def default_ladder() -> tuple[Grid, ...]:
    """``Grid.stiff()`` halved (512 × 64), the preset itself (1024 × 128), and it with num_x
    and num_z doubled (2048 × 256) and quadrupled (4096 × 512)."""
    stiff = Grid.stiff()
    return tuple(dataclasses.replace(stiff, num_x=stiff.num_x * 2**k // 2,
                                     num_z=stiff.num_z * 2**k // 2) for k in range(4))


def check_ladder(ladder, above: Grid | None = None) -> tuple[Grid, ...]:
    """The ladder as a tuple of grids, each the previous one doubled, and — given the first
    grid ``above`` — reaching beyond it (:func:`first_rung_above`); ValueError otherwise."""
    if isinstance(ladder, Grid):
        raise ValueError("ladder must be a sequence of segjax.Grid, each the previous one "
                         f"doubled; got one Grid ({ladder.num_x} × {ladder.num_z}): for a "
                         "ladder of one rung pass (grid,)")
    try:
        ladder = tuple(ladder)
    except TypeError:
        raise ValueError(f"ladder must be a non-empty sequence of segjax.Grid; got {ladder!r}"
                         ) from None
    if not ladder or not all(isinstance(grid, Grid) for grid in ladder):
        raise ValueError(f"ladder must be a non-empty sequence of segjax.Grid; got {ladder!r}")
    ladder[0].coarsened()  # raises where the first rung has no half grid for its estimate
    for lower, upper in zip(ladder[:-1], ladder[1:], strict=True):
        if upper.coarsened() != lower:
            raise ValueError(
                "each grid of the ladder must be the previous one with num_x and num_z doubled "
                f"(the estimate compares neighbouring rungs); got {lower.num_x} × {lower.num_z} "
                f"then {upper.num_x} × {upper.num_z}")
    if above is not None:
        first_rung_above(above, ladder)
    return ladder


PADDED_BATCHES = (8, 32, 128, 512)
"""Batch sizes that the host-side refinements' solves with deposits or tangents are compiled
for (a batch is padded up to one of them, or split into the largest), so that a grid
compiles at most four times."""


def padded_calls(solver, lam, pe, c0, *, progress=False, description=""):
    """``solver(lam, pe, c0)`` over flat (Λ, Pe) in batches of a :data:`PADDED_BATCHES` size
    (the last padded by repeating its last point): the batches' outputs on the host, each
    leaf (batch axis first) concatenated and cut to the points."""
    size = next((b for b in PADDED_BATCHES if b >= lam.size), PADDED_BATCHES[-1])
    padded = -(-lam.size // size) * size
    inputs = [np.pad(np.asarray(a, float), (0, padded - a.size), mode="edge") for a in (lam, pe)]
    parts = []
    with tqdm(total=lam.size, unit="pt", leave=False, disable=not progress,
              desc=description) as bar:
        for k in range(0, padded, size):
            parts.append(jax.device_get(solver(inputs[0][k:k + size], inputs[1][k:k + size],
                                               np.full(size, c0))))
            bar.update(min(size, lam.size - k))

    return jax.tree_util.tree_map(lambda *rows: np.concatenate(rows)[:lam.size], *parts)


MIN_RUNG_BATCH = 8
"""Smallest batch a rung pads a small request to: a point on a rung costs 10–900 ms (2-core
CPU), more than padding is worth (see ``segjax._phase._batch_size``; at most four batch
sizes per rung)."""


def rung_setup(setup, grid: Grid, k: int):
    """``setup`` for rung ``k`` (1, 2, …) on ``grid``: rung k costs ~4^(k−1) times the first
    per point, so its chunks are smaller, and the padding of a last chunk (repeated points)
    stays cheap."""
    chunk = max(16 * len(setup.devices), setup.chunk_size // (2 * 4 ** (k - 1)))
    return dataclasses.replace(setup, grid=grid, chunk_size=chunk)


@dataclasses.dataclass(frozen=True)
class Refinement:
    """The result of :func:`refine_points` (flat NumPy arrays, one entry per point).

    Attributes:
        intensity: I_d from the finest grid that solved the point.
        status: the :class:`segjax.SolveStatus` of that solve.
        error: the estimate e_k of that solve's I_d error (:func:`error_estimate`); NaN
            where the map's own grid resolved the point (its status accepted it: no
            estimate made).
        level: 0 where the map's grid gave the value, k for the k-th grid of ``grids``.
        tolerance: the tolerance the points were refined to.
        grids: the ladder.
    """

    intensity: np.ndarray
    status: SolveStatus
    error: np.ndarray
    level: np.ndarray
    tolerance: float
    grids: tuple


def refine_points(setup, lam, pe, intensity, status, *, tolerance, ladder, solve,
                  progress=False) -> Refinement:
    """Refine the unresolved points of a solve up ``ladder`` until each is within
    ``tolerance`` (see the module docstring; the climb is ``segjax._climb.climb``).

    Args:
        setup: the map's :class:`segjax._controls.Setup` (its c0, chunk size and devices
            are used; its grid gave ``intensity``).
        lam, pe: flat arrays of the points.
        intensity, status: their I_d and status on ``setup.grid``.
        tolerance: the I_d error to reach, in (0, 1).
        ladder: grids, each the previous one doubled (:func:`check_ladder`).
        solve: ``solve(setup, lam, pe, progress=..., description=..., min_batch=...)
            -> (I_d, status)``, the chunked solve of ``segjax._phase``.
        progress: show a progress bar per grid.
    """
    ladder = check_ladder(ladder)
    lam, pe = np.ravel(lam), np.ravel(pe)
    value = np.array(intensity, dtype=float).ravel()
    fields = [np.array(a).ravel() for a in status]
    error = np.full(value.shape, np.nan)
    level = np.zeros(value.shape, int)

    def solve_on(k, grid, points):
        return solve(rung_setup(setup, grid, max(k, 1)), lam[points], pe[points],
                     progress=progress, min_batch=MIN_RUNG_BATCH,
                     description=f"refining {points.size} point(s) on {grid.num_x} × "
                                 f"{grid.num_z}")

    def judge(k, points, finer, lower, lowest):
        finer, finer_status = finer
        estimate = error_estimate(finer, lower[0], None if lowest is None else lowest[0])
        value[points], error[points], level[points] = finer, estimate, k
        for field, new in zip(fields, finer_status, strict=True):
            field[points] = new
        return accepted(finer_status.resolved, estimate, tolerance) & np.isfinite(finer)

    climb(ladder, solve_on, accepted(np.ravel(status.resolved), error, tolerance), judge,
          first_grid=setup.grid)
    return Refinement(intensity=value, status=SolveStatus(*fields), error=error, level=level,
                      tolerance=float(tolerance), grids=ladder)
