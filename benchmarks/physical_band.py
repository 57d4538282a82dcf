"""Accuracy of the grids over the band that the paper's laws occupy, against a refined reference.

The band: Λ·Pe ∈ [2, 40] and Pe ∈ [3, 200], log-uniform, ``--points`` random heaps (seed 0),
c0 = 0.5. This is where glass beads in the validated range of the scaling laws fall
(Λ·Pe ≈ 10–40), widened to the smooth cases around it. The reference is ``Grid.accurate()``
(1024 × 384) with the quadratic stations, extrapolated against its half grid
(``richardson=True``; ~1e-8 on smooth cases). For each variant: the worst and median
|ΔI_d|, the points above 1e-3, the worst relative error of ∂I_d/∂Λ and ∂I_d/∂Pe against
central differences of the reference (relative step 1e-3), and the time per solve of the batch
(minimum of 5; the machine is shared, compare rows of one run only), the fraction
``resolved`` and the 'silent' points (resolved, yet more than 1e-3 off).

    python benchmarks/physical_band.py [--points 96] [--out FILE [--overwrite]]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out, share
from _timing import interleaved_minimum
from _variants import BEFORE, COMPARED, EXTRAPOLATED, STIFF, variants

import segjax
from segjax import Grid

jax.config.update("jax_enable_x64", True)

VARIANTS = variants(COMPARED, BEFORE, EXTRAPOLATED, STIFF)
FD_STEP = 1e-3


def band(points, seed=0):
    rng = np.random.default_rng(seed)
    pe = np.exp(rng.uniform(np.log(3.0), np.log(200.0), points))
    product = np.exp(rng.uniform(np.log(2.0), np.log(40.0), points))
    return product / pe, pe


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=96)
    add_out_options(parser)
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    lam, pe = band(args.points)
    reference_grid = Grid.accurate()  # quadratic stations

    def reference(lam, pe):
        return np.asarray(segjax.intensity(lam, pe, grid=reference_grid, richardson=True,
                                           warn=False))

    start = time.perf_counter()
    value = reference(lam, pe)
    d_lam = (reference(lam * (1 + FD_STEP), pe)
             - reference(lam * (1 - FD_STEP), pe)) / (2 * FD_STEP * lam)
    d_pe = (reference(lam, pe * (1 + FD_STEP))
            - reference(lam, pe * (1 - FD_STEP))) / (2 * FD_STEP * pe)
    reference_seconds = time.perf_counter() - start
    cells, calls = {}, {}
    for label, (grid, richardson) in VARIANTS.items():
        options = dict(grid=grid, warn=False, richardson=richardson)

        def call(options=options):
            return segjax.intensity(lam, pe, **options)

        jax.block_until_ready(call())
        calls[label] = call
        result, status = segjax.intensity(lam, pe, return_status=True, **options)
        error = np.abs(np.asarray(result) - value)
        resolved = np.asarray(status.resolved)
        grad = jax.vmap(jax.grad(lambda a, b, options=options: segjax.intensity(
            a, b, **options), argnums=(0, 1)))(lam, pe)
        rel_lam = np.max(np.abs(np.asarray(grad[0]) / d_lam - 1.0))
        rel_pe = np.max(np.abs(np.asarray(grad[1]) / d_pe - 1.0))
        cells[label] = (f"| {label} | {error.max():.2e} | {np.median(error):.2e} | "
                        f"{int(np.sum(error > 1e-3))} | {share(np.mean(resolved))} | "
                        f"{int(np.sum(resolved & (error > 1e-3)))} | {rel_lam:.2%} | "
                        f"{rel_pe:.2%} | ")
    seconds = interleaved_minimum(calls)
    rows = [row + f"{1e3 * seconds[label] / lam.size:.3f} |" for label, row in cells.items()]
    lines = [
        f"# The physical band: {args.points} heaps, Λ·Pe ∈ [2, 40], Pe ∈ [3, 200]", "",
        f"Solver fingerprint {solver_fingerprint()}; reference `Grid.accurate()` (quadratic "
        f"stations) with Richardson extrapolation, {reference_seconds:.0f} s. Command: "
        f"`python benchmarks/physical_band.py --points {args.points}`. Shared 2-core CPU: "
        "times compare within this table only (least of 5 rounds, each round timing every "
        "variant once).", "",
        "'resolved': `status.resolved`; 'silent': resolved, yet more than 1e-3 off.", "",
        "| variant | worst ΔI_d | median ΔI_d | points > 1e-3 | resolved | silent | "
        "worst rel. err ∂/∂Λ | worst rel. err ∂/∂Pe | ms / solve (batch) |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
