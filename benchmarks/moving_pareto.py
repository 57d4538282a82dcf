"""Smaller grids with front stations (and moving z nodes) against the default, at matched cost.

The question: does any grid with stations that follow the front (``Grid(grading="front")``),
alone or with z nodes that follow the layer (``z_grading="interface"``), beat the default grid
(96 × 48, quadratic stations, uniform nodes) over the (Λ, Pe) plane at the default's cost per
solve, and stay as accurate in the paper's band? For each variant in one run:

- the 40 × 40 plane Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3] at c0 = 0.5 against the converged
  reference that ``plane.py --size 40 --no-derivatives --reference-only`` stores
  (``results/plane_reference_40.npz``): share of points within 1e-3, worst and median |ΔI_d|;
- the physical band of ``physical_band.py`` (``--band-points`` random heaps, Λ·Pe ∈ [2, 40],
  Pe ∈ [3, 200], seed 0) against ``Grid.accurate()`` extrapolated (``richardson=True``):
  worst |ΔI_d| and the heaps above 1e-3;
- ms per solve of the whole plane in one batch (least of ``--rounds`` rounds, each round
  timing every variant once; compare rows of one run only).

    python benchmarks/moving_pareto.py [--band-points 48] [--out FILE [--overwrite]]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out, share
from _timing import interleaved_minimum
from physical_band import band

import segjax
from segjax import Grid

jax.config.update("jax_enable_x64", True)

REFERENCE = Path(__file__).resolve().parent / "results" / "plane_reference_40.npz"


def moving(num_x, num_z):
    return Grid(num_x=num_x, num_z=num_z, grading="front", z_grading="interface")


VARIANTS = {
    "default, 96 × 48": Grid(),
    "front stations, 64 × 48": Grid(num_x=64, grading="front"),
    "front stations, 72 × 48": Grid(num_x=72, grading="front"),
    "front stations, 80 × 40": Grid(num_x=80, num_z=40, grading="front"),
    "front + moving z, 48 × 24": moving(48, 24),
    "front + moving z, 64 × 24": moving(64, 24),
    "front + moving z, 64 × 32": moving(64, 32),
    "front + moving z, 96 × 32": moving(96, 32),
    "front + moving z, 128 × 32": moving(128, 32),
    "front + moving z, 96 × 48": moving(96, 48),
}


def plane_reference(parser):
    if not REFERENCE.exists():
        parser.error(f"{REFERENCE} is missing: make it with python benchmarks/plane.py "
                     "--size 40 --no-derivatives --reference-only (about 20 min)")
    stored = np.load(REFERENCE, allow_pickle=True)
    return stored["lam"], stored["pe"], stored["intensity"], str(stored["fingerprint"])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--band-points", type=int, default=48)
    parser.add_argument("--rounds", type=int, default=3)
    add_out_options(parser)
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    lam, pe, reference, reference_fingerprint = plane_reference(parser)
    band_lam, band_pe = band(args.band_points)
    start = time.perf_counter()
    band_reference = np.asarray(segjax.intensity(band_lam, band_pe, grid=Grid.accurate(),
                                                 richardson=True, warn=False))
    band_seconds = time.perf_counter() - start
    cells, calls = {}, {}
    for label, grid in VARIANTS.items():
        def call(grid=grid):
            return segjax.intensity(lam, pe, c0=0.5, grid=grid, warn=False)

        error = np.abs(np.asarray(call()) - reference)
        calls[label] = call
        band_error = np.abs(np.asarray(segjax.intensity(band_lam, band_pe, grid=grid,
                                                        warn=False)) - band_reference)
        cells[label] = (f"| {label} | {share(np.mean(error <= 1e-3))} | {error.max():.1e} | "
                        f"{np.median(error):.1e} | {band_error.max():.1e} | "
                        f"{int(np.sum(band_error > 1e-3))} | ")
        print(cells[label], flush=True)
    seconds = interleaved_minimum(calls, rounds=args.rounds)
    rows = [row + f"{1e3 * seconds[label] / lam.size:.3f} |" for label, row in cells.items()]
    lines = [
        "# Front stations (and moving z nodes) at matched cost", "",
        f"Solver fingerprint {solver_fingerprint()}; plane reference of fingerprint "
        f"{reference_fingerprint} (`{REFERENCE.name}`); band reference `Grid.accurate()` "
        f"extrapolated, {band_seconds:.0f} s. Command: `python benchmarks/moving_pareto.py "
        f"--band-points {args.band_points}`. Shared 2-core CPU: times compare within this "
        f"table only (least of {args.rounds} rounds, the 1600 points in one batch).", "",
        f"| grid | 40 × 40 plane within 1e-3 | worst ΔI_d | median ΔI_d | band ({args.band_points} "
        "heaps): worst ΔI_d | band: heaps > 1e-3 | ms / solve |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
