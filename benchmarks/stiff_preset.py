"""``Grid.stiff()`` at the extreme corner (Λ, Pe) = (100, 1e4), and against the stiff references.

At (100, 1e4) the interface in z is ~1/(Λ Pe h) ≈ 1e-6 thick and the deposit drops from ≈ 1
to ≈ 0 across a front of about that width in x. No grid resolves it; what can be measured is
how I_d approaches its limit. Table 1 refines the family of the preset (front stations and
moving z nodes, ``grading="front"``, ``z_grading="interface"``) and prints the presets beside
it. Every grid there is below the finest, and each refinement raises I_d: the computed values
approach the converged one from below. Since I_d ≤ 1 (a deposit in [0, 1] whose mean is c0 has
variance ≤ c0 (1 − c0)), the converged value lies in [finest, 1], and a grid's error is at most
1 − I_d (column "bound"). With the scaling 1 − I_d ∝ Λ^-2.2 Pe^-1 of the converged values at
Λ = 3 and 10 (``benchmarks/results/sharp_front_reference.md``), the converged value here is
within ~1e-6 of 1, so the bound is close to the error itself.

Table 2 puts the preset beside the default at the stiff corners whose converged I_d
``benchmarks/sharp_front_reference.py`` measured (32 768 × 4096 solves; its Table 2), batched
as a sweep would run them.

Usage:
    python benchmarks/stiff_preset.py [--quick] [--out FILE [--overwrite]]
(--quick stops the refinement at 4096 × 256; ≈ 1 min instead of ≈ 3.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import segjax
from segjax import Grid

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fingerprint import solver_fingerprint  # noqa: E402
from _output import add_out_options, emit, refuse_existing_out  # noqa: E402

EXTREME = (100.0, 1e4)
FAMILY = [(1024, 128), (2048, 192), (4096, 256), (8192, 384), (16384, 512)]
QUICK_FAMILY = FAMILY[:3]
PRESETS = {"default (96 × 48)": Grid(), "accurate (1024 × 384)": Grid.accurate(),
           "sharp_fronts (8192 × 1024)": Grid.sharp_fronts(), "stiff (1024 × 128)": Grid.stiff()}
CORNER_REFERENCE = {  # converged I_d, sharp_front_reference.py Table 2 (32 768 × 4096)
    (10.0, 1000.0): 0.999590, (10.0, 100.0): 0.995889, (3.0, 1000.0): 0.993950,
    (1.0, 1000.0): 0.732607, (10.0, 10.0): 0.960427,
}
REPEATS = 3


def timed(lam, pe, grid):
    """(I_d, status, seconds per call): compiled once, then the best of ``REPEATS`` calls."""
    lam, pe = jnp.asarray(lam), jnp.asarray(pe)
    value, status = segjax.intensity(lam, pe, grid=grid, warn=False, return_status=True)
    best = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        segjax.intensity(lam, pe, grid=grid, warn=False).block_until_ready()
        best = min(best, time.perf_counter() - start)
    return np.asarray(value), status, best


def extreme_table(family):
    lam, pe = EXTREME
    rows = [(f"{nx} × {nz}, front stations, moving z nodes",
             Grid(num_x=nx, num_z=nz, grading="front", z_grading="interface"))
            for nx, nz in family]
    rows += list(PRESETS.items())
    lines = [f"Table 1. I_d at (Λ, Pe) = {EXTREME} under refinement, and the presets.", "",
             "| grid | I_d | bound 1 − I_d | fallback steps | cell Péclet | ms / solve |",
             "|---|---:|---:|---:|---:|---:|"]
    values = []
    for label, grid in rows:
        value, status, seconds = timed(lam, pe, grid)
        values.append(float(value))
        lines.append(f"| {label} | {float(value):.7f} | {1 - float(value):.1e} | "
                     f"{int(status.fallback_steps)} | {float(status.cell_peclet):.0f} | "
                     f"{1e3 * seconds:.0f} |")
        print(lines[-1], flush=True)
    finest = values[len(family) - 1]
    rising = bool(np.all(np.diff(values[:len(family)]) > 0))
    below = all(v <= finest for v in values[len(family):])
    lines += ["", f"Refinement rises monotonically: {rising}; every preset below the finest "
                  f"solve: {below}. Converged I_d in [{finest:.7f}, 1]."]
    return lines


def corner_table():
    lam, pe = (np.array(a) for a in zip(*CORNER_REFERENCE, strict=True))
    reference = np.array(list(CORNER_REFERENCE.values()))
    lines = ["Table 2. I_d − converged at the stiff corners, batched (5 heaps).", "",
             "| grid | " + " | ".join(f"({a:g}, {b:g})" for a, b in CORNER_REFERENCE)
             + " | worst | ms / solve |",
             "|---|" + "---:|" * (len(CORNER_REFERENCE) + 2)]
    for label in ("default (96 × 48)", "stiff (1024 × 128)"):
        value, _, seconds = timed(lam, pe, PRESETS[label])
        error = value - reference
        lines.append(f"| {label} | " + " | ".join(f"{e:+.1e}" for e in error)
                     + f" | {np.max(np.abs(error)):.1e} | {1e3 * seconds / lam.size:.0f} |")
        print(lines[-1], flush=True)
    return lines


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a shorter refinement")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    lines = [f"Solver fingerprint: {solver_fingerprint()}. Command: "
             f"`python benchmarks/stiff_preset.py{' --quick' if args.quick else ''}`. Shared "
             "2-core CPU, float64: times are comparable within a table only.", ""]
    lines += extreme_table(QUICK_FAMILY if args.quick else FAMILY)
    lines += [""] + corner_table()
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
