"""Deposits refined to a tolerance (``segjax.refined_deposit``), against converged deposits.

What a fit compares with data is the deposit c(x, −1); its error is measured in L1,
∫₀¹ |c − c_conv| dx, the piecewise-linear deposits between their own stations
(``segjax._refined_deposit.deposit_distance``, exact). Points: the (Λ, Pe) plane of
``benchmarks/plane.py`` (Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], ``--size`` per axis, log-spaced,
c0 = 0.5) and the stiff cases named in the solver's open accuracy goals. Reference: the
refinement ladder's top grid doubled once more (front stations, moving z nodes,
8192 × 1024), its uncertainty the L1 distance to 4096 × 512. Rows, in one run:

- the default grid (``status.resolved`` as its acceptance);
- ``Grid.stiff()`` at every point (acceptance: its status, or 3 × the L1 distance to its half
  grid within the tolerance);
- ``segjax.refined_deposit`` (tolerances 1e-3 on I_d and ``--tolerance``, 2e-3, on the
  deposit).

Columns: the share accepted, the share within the tolerance of the reference, worst and median
L1 error, 'silent' points (accepted, yet the error exceeds the tolerance + the reference's
uncertainty), the worst ratio error / estimate where the error exceeds the tolerance, the points
per rung and the wall time (first call: compilation included).

    python benchmarks/refined_deposit.py --size 12 --out benchmarks/results/refined_deposit_12.md
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np
from _deposits import deposits
from _fingerprint import solver_fingerprint
from _output import emit
from _plane import plane_arguments

import segjax
from segjax import Grid
from segjax._refine import default_ladder
from segjax._refined_deposit import DEPOSIT_TOLERANCE, deposit_distances

jax.config.update("jax_enable_x64", True)

STIFF_CASES = ((0.3, 200.0), (1.0, 300.0), (0.1, 1000.0), (3.0, 50.0), (30.0, 10.0),
               (10.0, 1000.0), (10.0, 100.0), (30.0, 1000.0))


def row(label, error, accepted, uncertainty, tolerance, seconds, ratio=np.nan, counts="–"):
    silent = accepted & (error > tolerance + uncertainty)
    return (f"| {label} | {accepted.mean():.1%} | {np.mean(error <= tolerance):.1%} | "
            f"{error.max():.1e} | {np.median(error):.1e} | {int(silent.sum())} | "
            f"{'–' if not np.isfinite(ratio) else f'{ratio:.2f}'} | {counts} | {seconds:.0f} |")


def main():
    args, lam, pe = plane_arguments(__doc__, 12, lambda parser: parser.add_argument(
        "--tolerance", type=float, default=DEPOSIT_TOLERANCE))
    tolerance = args.tolerance
    lam = np.concatenate([lam, [c[0] for c in STIFF_CASES]])
    pe = np.concatenate([pe, [c[1] for c in STIFF_CASES]])
    top = default_ladder()[-1]
    finest = dataclasses.replace(top, num_x=2 * top.num_x, num_z=2 * top.num_z)
    start = time.perf_counter()
    rx, rc = deposits(lam, pe, finest)
    hx, hc = deposits(lam, pe, top)
    reference_seconds = time.perf_counter() - start
    uncertainty = deposit_distances(rx, rc, hx, hc)

    lines = [f"# Deposits refined to {tolerance:g} in L1: the {args.size} × {args.size} "
             f"(Λ, Pe) plane and {len(STIFF_CASES)} stiff cases, c0 = 0.5", "",
             f"`python benchmarks/refined_deposit.py --size {args.size}"
             f"{'' if tolerance == DEPOSIT_TOLERANCE else f' --tolerance {tolerance:g}'}`. "
             f"Solver fingerprint {solver_fingerprint()}. Reference: "
             f"{finest.num_x} × {finest.num_z}, front stations, moving z nodes "
             f"({reference_seconds:.0f} s with its {top.num_x} × {top.num_z} check); its "
             f"uncertainty (L1 distance to {top.num_x} × {top.num_z}): worst "
             f"{uncertainty.max():.1e}, median {np.median(uncertainty):.1e}. Error: "
             "∫₀¹ |c − c_ref| dx. Shared 2-core CPU: times are comparable within this table "
             "only (first calls, compilation included).", "",
             "| variant | accepted | error ≤ tol | worst | median | silent | error / estimate "
             "| points per rung | s |",
             "|---|---|---|---|---|---|---|---|---|"]

    start = time.perf_counter()
    solved = segjax.solve(lam, pe, warn=False)
    seconds = time.perf_counter() - start
    dx = np.broadcast_to(np.asarray(solved.x), np.shape(solved.deposit))
    default_error = deposit_distances(list(dx), list(np.asarray(solved.deposit)), rx, rc)
    default_resolved = np.asarray(solved.status.resolved)
    lines.append(row("default grid, 96 × 48 (status)", default_error, default_resolved,
                     uncertainty, tolerance, seconds))

    stiff = Grid.stiff()
    start = time.perf_counter()
    sx, sc = deposits(lam, pe, stiff)
    kx, kc = deposits(lam, pe, stiff.coarsened())
    seconds = time.perf_counter() - start
    status = segjax.solve(lam, pe, grid=stiff, warn=False).status
    estimate = 3.0 * deposit_distances(sx, sc, kx, kc)
    stiff_error = deposit_distances(sx, sc, rx, rc)
    accepted = np.asarray(status.resolved) | (estimate <= tolerance)
    big = stiff_error > tolerance
    ratio = float(np.max(stiff_error[big] / estimate[big])) if big.any() else np.nan
    lines.append(row("Grid.stiff() and its half grid at every point", stiff_error, accepted,
                     uncertainty, tolerance, seconds, ratio))

    start = time.perf_counter()
    refined = segjax.refined_deposit(lam, pe, deposit_tolerance=tolerance)
    seconds = time.perf_counter() - start
    error = deposit_distances(refined.x, refined.deposit, rx, rc)
    carries = refined.level > 0
    big = (error > tolerance) & carries
    ratio = float(np.max(error[big] / refined.deposit_error[big])) if big.any() else np.nan
    counts = " / ".join(str(int(np.sum(refined.level >= k)))
                        for k in range(1, len(refined.grids)))
    ladder = " → ".join(f"{g.num_x} × {g.num_z}" for g in default_ladder())
    lines.append(row(f"refined_deposit: default, then {ladder}", error, refined.resolved,
                     uncertainty, tolerance, seconds, ratio, counts))
    with np.errstate(invalid="ignore", divide="ignore"):
        under = carries & (error > refined.deposit_error)
    lines += ["", f"Estimates below their error (points with an estimate): {int(under.sum())} "
              f"of {int(carries.sum())}; the largest such error "
              f"{(error[under].max() if under.any() else 0.0):.1e}. Resolved on the default grid "
              f"(status): {int(default_resolved.sum())} points, worst deposit error "
              f"{default_error[default_resolved].max():.1e}.", "",
              "The stiff cases (deposit L1 error; refined: its estimate and grid):", "",
              "| (Λ, Pe) | default | Grid.stiff() | refined | its estimate | grid | reference "
              "uncertainty |", "|---|---|---|---|---|---|---|"]
    n = args.size**2
    for j, (a, b) in enumerate(STIFF_CASES):
        i = n + j
        g = refined.grids[int(refined.level[i])]
        lines.append(f"| ({a:g}, {b:g}) | {default_error[i]:.1e} | {stiff_error[i]:.1e} | "
                     f"{error[i]:.1e} | {refined.deposit_error[i]:.1e} | "
                     f"{g.num_x} × {g.num_z} | {uncertainty[i]:.1e} |")
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
