"""Converged I_d for sharp fronts (Λ·Pe up to 10⁴) by grid refinement, and the presets' errors.

At (Λ, Pe) = (10, 1000) the small particles reach the bed close to the feed and the deposit
switches from small-rich to large-rich across a thin front. The preset grids do not resolve it
(cell Péclet number > 2, backward-Euler fallback steps), so the solver converges at first
order there, and a reference has to come from refinement far beyond the presets. Two facts
make that affordable: the I_d-only march carries one column (memory independent of num_x),
and once num_x is large enough that no step falls back (≈ 3·10⁴ here), Crank–Nicolson is
second order in x again and the remaining error is that of z.

Table 1 refines (10, 1000): num_x from 8192 to 65 536 at num_z = 1024, then num_z from 1024 to
8192 at num_x ≥ 32 768 (cell Péclet 29 → 3.6). The reference is the finest solve, with the
spread of the finest three as its uncertainty.
Table 2 checks the corners of the range Λ ≤ 10, Pe ≤ 1000 (the 'ask for more' claim): each
preset against a 32 768 × 4096 solve.

An independent method was tried and given up: the method of lines of
``tests/test_independent.py`` needs > 14 700 cells for monotone central fluxes here, and its
stiff integrator then has to follow the front cell by cell (steps of Δx ~ 10⁻⁷ near the
feed: days of CPU). The reference is therefore segjax's own discretisation, converged.

Usage:
    python benchmarks/sharp_front_reference.py [--quick]
        [--out benchmarks/results/sharp_front_reference.md [--overwrite]]
(--quick stops table 1 at 32 768 × 2048 and leaves out table 2; ≈ 1 min instead of ≈ 8.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

import segjax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fingerprint import solver_fingerprint  # noqa: E402
from _output import emit, refuse_existing_out  # noqa: E402

STIFF = (10.0, 1000.0)
REFINEMENT = [(8192, 1024), (16384, 1024), (32768, 1024), (65536, 1024), (32768, 2048),
              (32768, 4096), (65536, 4096), (65536, 8192)]
QUICK_REFINEMENT = REFINEMENT[:5]
CORNERS = [(10.0, 1000.0), (10.0, 100.0), (3.0, 1000.0), (1.0, 1000.0), (10.0, 10.0)]
CORNER_REFERENCE = segjax.Grid(num_x=32768, num_z=4096)
PRESETS = {"default (96 × 48)": segjax.Grid(), "accurate (1024 × 384)": segjax.Grid.accurate(),
           "sharp_fronts (8192 × 1024)": segjax.Grid.sharp_fronts()}


def solve(lam, pe, grid):
    start = time.perf_counter()
    value, status = segjax.intensity(lam, pe, grid=grid, warn=False, return_status=True)
    return (float(value), int(status.fallback_steps), float(status.cell_peclet),
            time.perf_counter() - start)


def refinement_table(grids):
    rows = []
    for num_x, num_z in tqdm(grids, desc="refinement", leave=False):
        rows.append((num_x, num_z) + solve(*STIFF, segjax.Grid(num_x=num_x, num_z=num_z)))
    finest = [row[2] for row in rows[-3:]]
    reference = rows[-1][2]
    spread = max(finest) - min(finest)
    lines = [f"Table 1. I_d at (Λ, Pe) = {STIFF} under refinement.", "",
             "| num_x | num_z | I_d | fallback steps | cell Péclet | s | I_d − reference |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for num_x, num_z, value, fallback, peclet, seconds in rows:
        lines.append(f"| {num_x} | {num_z} | {value:.7f} | {fallback} | {peclet:.1f} | "
                     f"{seconds:.1f} | {value - reference:+.1e} |")
    lines += ["", f"Reference: I_d = {reference:.6f} (the finest grid); the finest three "
              f"span {spread:.1e}."]
    return lines, reference, spread


def preset_table():
    lines = ["Table 2. The presets against a 32 768 × 4096 solve at the corners of Λ ≤ 10, "
             "Pe ≤ 1000.", "",
             "| Λ | Pe | reference I_d | " + " | ".join(PRESETS) + " |",
             "|---:|---:|---:|" + "---:|" * len(PRESETS)]
    worst = {name: 0.0 for name in PRESETS}
    for lam, pe in tqdm(CORNERS, desc="corners", leave=False):
        reference = solve(lam, pe, CORNER_REFERENCE)[0]
        cells = []
        for name, grid in PRESETS.items():
            error = abs(solve(lam, pe, grid)[0] - reference)
            worst[name] = max(worst[name], error)
            cells.append(f"{error:.1e}")
        lines.append(f"| {lam:g} | {pe:g} | {reference:.6f} | " + " | ".join(cells) + " |")
    lines += ["", "Worst |ΔI_d|: " + ", ".join(f"{name} {value:.1e}"
                                               for name, value in worst.items()) + "."]
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short refinement, no table 2")
    parser.add_argument("--out", type=Path, help="also write the tables to this Markdown file")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    lines = [f"Solver fingerprint: {solver_fingerprint()}", ""]
    table, _, _ = refinement_table(QUICK_REFINEMENT if args.quick else REFINEMENT)
    lines += table
    if not args.quick:
        lines += [""] + preset_table()
    text = "\n".join(lines) + "\n"
    emit(text, args.out)


if __name__ == "__main__":
    main()
