"""Does ``resolved`` mean what it says at every feed? The default grid and the refined map
across c0, against converged references.

The status's criteria and the refinement were measured at c0 = 1/2 (``plane.py``,
``refinement.py``); a user's feed is anything in (0, 1), and the species solved for may be
the majority or the minority of it. For each feed ``--c0`` (the small-particle fraction), on
the (Λ, Pe) plane of ``plane.py`` (``--size`` points per axis):

- reference: I_d on 8192 × 1024, front stations with moving z nodes (one rung above the
  refinement ladder's top); its uncertainty is the distance to 4096 × 512, the ladder's top;
- the default grid: resolved share, share within ``--tolerance`` of the reference, and
  'silent' points (resolved, yet off by more than the tolerance plus the reference's
  uncertainty);
- the refined map (``segjax.refined_intensity`` at the tolerance): accepted share, silent
  points, worst error, and the worst ratio error / estimate over the points that carry an
  estimate and are off by more than the tolerance (below 1: the estimate bounds the error);
- ``Grid.stiff()`` extrapolated against its half grid (``richardson=True``; one fixed pair of
  grids, no estimate per point): share within the tolerance and worst error.

    python benchmarks/feeds.py --size 8 --c0 0.2 0.5 0.8 0.9 --out benchmarks/results/feeds_8.md
"""

from __future__ import annotations

import time

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import emit, share
from _plane import plane_arguments

import segjax
from segjax import Grid

jax.config.update("jax_enable_x64", True)

REFERENCE = Grid(num_x=8192, num_z=1024, grading="front", z_grading="interface")


def batched(lam, pe, c0, grid, batch=16):
    """I_d on ``grid`` in batches (a fine grid's batch stays small in memory)."""
    return np.concatenate([np.asarray(segjax.intensity(lam[k:k + batch], pe[k:k + batch],
                                                       c0=c0, grid=grid, warn=False))
                           for k in range(0, lam.size, batch)])


def main():
    def options(parser):
        parser.add_argument("--c0", type=float, nargs="+", default=[0.2, 0.5, 0.8, 0.9],
                            help="feed concentrations of the small particles")
        parser.add_argument("--tolerance", type=float, default=1e-3)

    args, lam, pe = plane_arguments(__doc__, 8, options)
    tolerance = args.tolerance
    rows, notes = [], []
    for c0 in args.c0:
        start = time.perf_counter()
        reference = batched(lam, pe, c0, REFERENCE)
        uncertainty = np.abs(reference - batched(lam, pe, c0, REFERENCE.coarsened()))
        reference_seconds = time.perf_counter() - start
        value, status = segjax.intensity(lam, pe, c0=c0, return_status=True, warn=False)
        error = np.abs(np.asarray(value) - reference)
        resolved = np.asarray(status.resolved)
        silent = resolved & (error > tolerance + uncertainty)
        start = time.perf_counter()
        refined = segjax.refined_intensity(lam, pe, c0=c0, tolerance=tolerance)
        refined_seconds = time.perf_counter() - start
        refined_error = np.abs(refined.intensity - reference)
        refined_silent = refined.resolved & (refined_error > tolerance + uncertainty)
        for name, where, off in (("default grid", silent, error),
                                 ("refined map", refined_silent, refined_error)):
            notes += [f"- c0 = {c0:g}, {name}: silent at (Λ, Pe) = ({lam[k]:.4g}, {pe[k]:.4g}),"
                      f" off by {off[k]:.2e} (reference uncertainty {uncertainty[k]:.1e}; "
                      f"level {int(refined.level[k])} of the refined map)"
                      for k in np.flatnonzero(where)]
        extrapolated = np.asarray(segjax.intensity(lam, pe, c0=c0, grid=Grid.stiff(),
                                                   richardson=True, warn=False))
        extrapolated_error = np.abs(extrapolated - reference)
        big = (refined_error > tolerance) & (refined.level > 0)
        ratio = (f"{np.max(refined_error[big] / refined.error[big]):.2f}" if big.any()
                 else "–")
        rows.append(
            f"| {c0:g} | {share(resolved.mean())} | {share(np.mean(error <= tolerance))} | "
            f"{error.max():.1e} | {int(silent.sum())} | {share(refined.resolved.mean())} | "
            f"{share(np.mean(refined_error <= tolerance))} | {refined_error.max():.1e} | "
            f"{int(refined_silent.sum())} | {ratio} | "
            f"{share(np.mean(extrapolated_error <= tolerance))} | {extrapolated_error.max():.1e} | "
            f"{uncertainty.max():.1e} | {refined_seconds:.0f} | {reference_seconds:.0f} |")
    lines = [f"# Across feeds: the status and the refined map, {args.size} × {args.size} "
             "(Λ, Pe) plane", "",
             f"`python benchmarks/feeds.py --size {args.size} --c0 "
             f"{' '.join(f'{c:g}' for c in args.c0)}`. Solver fingerprint "
             f"{solver_fingerprint()}; 2-core CPU, compilation included. Reference: "
             f"{REFERENCE.num_x} × {REFERENCE.num_z}, front stations, moving z nodes; its "
             f"uncertainty: the distance to {REFERENCE.num_x // 2} × {REFERENCE.num_z // 2}. "
             f"'silent': resolved (accepted), yet off by more than {tolerance:g} plus that "
             "uncertainty. 'error / estimate': the worst ratio where a refined value with an "
             f"estimate is off by more than {tolerance:g}.", "",
             "| c0 | default: resolved | within tol. | worst | silent | refined: accepted "
             "| within tol. | worst | silent | error / estimate "
             "| `Grid.stiff()` extrapolated: within tol. | worst | reference uncertainty "
             "| s, refined | s, reference |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", *rows,
             *([""] + notes if notes else [])]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
