"""Do grids other than the default stay bounded and converged at the stiff and extreme points?

The stability atlas (``stability_atlas.py``) checks the default grid and one fine grid. A user
who refines z alone (``Grid(num_z=384)``), coarsens x (``Grid(num_x=24, …)``) or sizes a grid
with ``Grid.for_tolerance`` gets other ratios Λ h Δx / Δz, and the implicit step's Newton
iteration is hardest where that ratio is large. This solves the atlas's log-spaced
(Λ, Pe) ∈ [1e-4, 1e3] × [1e-2, 1e5] points (``--size`` per axis, at each feed of ``--c0``,
0.5 and 0.9 unless given) on each grid of ``GRIDS`` and counts, per grid and feed: points
whose Newton iteration did not converge (``status.converged`` false), points whose field
leaves [0, 1] by more than 1e-9 (``status.bound_violation``), points with I_d outside [0, 1],
and the largest bound violation.
Every such point is also ``resolved = False`` (and warned about for concrete inputs); the
question here is whether the number returned is still a concentration's.

    python benchmarks/grid_robustness.py --size 12 --c0 0.5 0.9 0.99 \
        --out benchmarks/results/grid_robustness_12.md
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out
from _plane import ATLAS_LAM_RANGE, ATLAS_PE_RANGE, plane

import segjax
from segjax import Grid

jax.config.update("jax_enable_x64", True)

GRIDS = {
    "Grid()": Grid(),
    "Grid(num_x=48, num_z=24)": Grid(num_x=48, num_z=24),
    "Grid(num_z=192)": Grid(num_z=192),
    "Grid(num_z=384)": Grid(num_z=384),
    "Grid(num_z=768)": Grid(num_z=768),
    "Grid(num_x=48, num_z=384)": Grid(num_x=48, num_z=384),
    "Grid(num_x=24, num_z=384)": Grid(num_x=24, num_z=384),
    "Grid(num_z=384, flux='fitted', scheme='tr_bdf2')": Grid(num_z=384, flux="fitted",
                                                             scheme="tr_bdf2"),
    "Grid.for_tolerance(1e-4)": Grid.for_tolerance(1e-4),
    "Grid(grading='front', z_grading='interface')": Grid(grading="front",
                                                         z_grading="interface"),
    "Grid.stiff()": Grid.stiff(),
}
BOUND = 1e-9


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=12, help="points per axis (default 12)")
    parser.add_argument("--c0", type=float, nargs="+", default=[0.5, 0.9],
                        help="feed fractions of small particles, each in (0, 1)")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    lam, pe = (jnp.asarray(a) for a in plane(args.size, ATLAS_LAM_RANGE, ATLAS_PE_RANGE))
    rows = []
    start = time.perf_counter()
    for c0 in args.c0:
        for name, grid in GRIDS.items():
            t = time.perf_counter()
            value, status = segjax.intensity(lam, pe, c0=c0, grid=grid, warn=False,
                                             return_status=True)
            value = np.asarray(value)
            violation = np.asarray(status.bound_violation)
            unconverged = ~np.asarray(status.converged)
            at = np.argmax(violation)
            worst = (f"({float(lam[at]):.3g}, {float(pe[at]):.3g})"
                     if violation.max() > BOUND else "")
            rows.append(f"| {c0:g} | {name} ({grid.num_x} × {grid.num_z}) | "
                        f"{int(unconverged.sum())} | {int(np.sum(violation > BOUND))} | "
                        f"{int(np.sum((value < 0) | (value > 1)))} | "
                        f"{violation.max():.1e} {worst} | "
                        f"{int(np.sum(np.asarray(status.resolved)))} | "
                        f"{time.perf_counter() - t:.1f} |")
            print(rows[-1], flush=True)
    feeds = " ".join(f"{c0:g}" for c0 in args.c0)
    lines = [f"# Grids at the stability atlas's points ({args.size} × {args.size})", "",
             f"`python benchmarks/grid_robustness.py --size {args.size} --c0 {feeds}`. "
             f"Solver fingerprint {solver_fingerprint()}; {time.perf_counter() - start:.0f} s "
             "on the 2-core CPU (the s column: one batched solve of all points; the first "
             "feed's rows include compilation). (Λ, Pe) ∈ [1e-4, 1e3] × "
             f"[1e-2, 1e5], log-spaced; {lam.size} points per grid and feed.", "",
             "| c0 | grid | Newton not converged | field outside [0, 1] by > 1e-9 "
             "| I_d outside [0, 1] | largest bound violation (at (Λ, Pe)) | resolved | s |",
             "|---|---|---|---|---|---|---|---|", *rows]
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
