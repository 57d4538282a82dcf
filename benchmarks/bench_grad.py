"""Cost of derivatives of the march: implicit (Grid.adjoint="implicit") against unrolled.

Prints one Markdown table, for each adjoint, of

- reverse-mode memory: the bytes ``jax.grad`` stores for the backward pass
  (``saved_residuals``), and the same as "column arrays per x step" (bytes ÷ (num_x ·
  (N_z + 1) · B · 8)), for a batch of B conditions;
- compile time (trace + lower + XLA compile of a jitted program) and run time (median and
  best of repeats) of: the forward I_d of the batch, ``jax.grad`` of Σ I_d², ``jax.jacfwd``
  of I_d in the five scaling constants, and a user's ``jax.vmap`` of ``segjax.intensity`` and
  of ``segjax.solve`` over N points against the batched call on the same N points (with the
  largest difference between the two);

and the ratios the implicit derivative was built for: grad compile ÷ forward compile, grad
run ÷ forward run, vmap run ÷ batched run. The conditions are drawn from the paper's range
through ``segjax.dimensionless``. Timings are wall clock on whatever else the machine runs at
the time (its load is printed); they are evidence, not assertions.

Under the unrolled adjoint a user's ``jax.vmap`` turns each ``lax.cond`` of the safeguard
into a ``select`` (nothing folds the mapped axis into the batch), so every mapped case runs
the retry and both continuation levels at every step: its vmap rows take ``--unrolled-points``
(64) points, not ``--points``.

Usage: ``python benchmarks/bench_grad.py [--batch 64] [--points 1024] [--unrolled-points 64]
[--repeats 5]
[--grid default|small] [--flux capped|fitted] [--adjoints unrolled,implicit]
[--out benchmarks/results/grad.md [--overwrite]]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax._src.ad_checkpoint import saved_residuals

import segjax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fingerprint import solver_fingerprint  # noqa: E402
from _output import add_out_options, emit, refuse_existing_out  # noqa: E402
from bench_fit import conditions  # noqa: E402  (the same heaps as the fit benchmark)

CONSTANTS = jnp.asarray(np.array(segjax.PAPER_CONSTANTS))


def measure(program, args, repeats):
    """(compile seconds, median run seconds, best run seconds, output)."""
    start = time.perf_counter()
    compiled = jax.jit(program).lower(*args).compile()
    compile_s = time.perf_counter() - start
    out = jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - start)
    return compile_s, statistics.median(runs), min(runs), out


def stored_bytes(function, *args):
    return sum(int(np.prod(aval.shape)) * aval.dtype.itemsize
               for aval, _ in saved_residuals(function, *args))


def rows_for(grid, batch, points, repeats):
    c = conditions(batch)

    def intensity_of(a, *heap):
        lam, pe = segjax.dimensionless(*heap, segjax.ScalingConstants.from_array(a))
        return segjax.intensity(lam, pe, grid=grid, warn=False)

    def misfit(a, *heap):
        return jnp.sum(intensity_of(a, *heap) ** 2)

    lam, pe = segjax.dimensionless(*conditions(points, seed=1), segjax.PAPER_CONSTANTS)
    lam, pe = jnp.asarray(lam), jnp.asarray(pe)

    def batched(lam, pe):
        return segjax.intensity(lam, pe, grid=grid, warn=False)

    def mapped(lam, pe):
        return jax.vmap(lambda l, p: segjax.intensity(l, p, grid=grid, warn=False))(lam, pe)

    def batched_solve(lam, pe):
        return segjax.solve(lam, pe, grid=grid, warn=False).deposit

    def mapped_solve(lam, pe):
        return jax.vmap(lambda l, p: segjax.solve(l, p, grid=grid, warn=False).deposit)(lam, pe)

    row = {"stored": stored_bytes(misfit, CONSTANTS, *c), "points": points}
    row["forward"] = measure(intensity_of, (CONSTANTS,) + c, repeats)
    row["grad"] = measure(jax.grad(misfit), (CONSTANTS,) + c, repeats)
    row["jacfwd"] = measure(jax.jacfwd(intensity_of), (CONSTANTS,) + c, repeats)
    row["batched"] = measure(batched, (lam, pe), repeats)
    row["vmap"] = measure(mapped, (lam, pe), repeats)
    row["batched_solve"] = measure(batched_solve, (lam, pe), repeats)
    row["vmap_solve"] = measure(mapped_solve, (lam, pe), repeats)
    row["vmap_difference"] = float(jnp.max(jnp.abs(row["vmap"][3] - row["batched"][3])))
    row["vmap_solve_difference"] = float(jnp.max(jnp.abs(row["vmap_solve"][3]
                                                         - row["batched_solve"][3])))
    return row


def table(grid, batch, points, repeats, rows, wall):
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    per_step = batch * grid.num_x * (grid.num_z + 1) * 8
    lines = [
        f"Derivatives of the march ({grid.flux} flux, {grid.scheme}), grid {grid.num_x} × "
        f"{grid.num_z}, batch of {batch} heaps "
        f"for the derivative rows, {points} points for the vmap rows (unrolled: as its rows "
        f"say); median of {repeats} runs (best in brackets).",
        "",
        f"Solver sources fingerprint `{solver_fingerprint()}`; segjax {segjax.__version__}, jax "
        f"{jax.__version__}, {platform.machine()}, {os.cpu_count()} cores, load average "
        f"{load:.2f} at the end (the machine is shared: timings are noisy). Script wall time "
        f"{wall / 60:.1f} min.",
        "",
        "| adjoint | program | compile (s) | run (ms) | notes |",
        "|---|---|---:|---:|---|",
    ]
    for adjoint, row in rows.items():
        fwd_c, fwd_run = row["forward"][0], row["forward"][1]
        lines.append(f"| {adjoint} | reverse-mode storage | – | – | {row['stored'] / 2**20:.1f} "
                     f"MB = {row['stored'] / per_step:.1f} column arrays per x step |")
        for key, name in (("forward", f"forward I_d, batch {batch}"),
                          ("grad", "`grad` Σ I_d² in the 5 constants"),
                          ("jacfwd", "`jacfwd` I_d in the 5 constants"),
                          ("batched", f"batched `intensity`, {row['points']} points"),
                          ("vmap", f"`vmap(intensity)`, {row['points']} points"),
                          ("batched_solve", f"batched `solve` deposit, {row['points']} points"),
                          ("vmap_solve", f"`vmap(solve)` deposit, {row['points']} points")):
            compile_s, median, best, _ = row[key]
            if key in ("grad", "jacfwd"):
                note = f"compile {compile_s / fwd_c:.2f}× and run {median / fwd_run:.2f}× forward"
            elif key == "vmap":
                note = (f"{median / row['batched'][1]:.2f}× the batched call; max abs "
                        f"difference {row['vmap_difference']:.1e}")
            elif key == "vmap_solve":
                note = (f"{median / row['batched_solve'][1]:.2f}× the batched call; max abs "
                        f"difference {row['vmap_solve_difference']:.1e}")
            else:
                note = ""
            lines.append(f"| {adjoint} | {name} | {compile_s:.2f} | {median * 1e3:.1f} "
                         f"({best * 1e3:.1f}) | {note} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--points", type=int, default=1024)
    parser.add_argument("--unrolled-points", type=int, default=64,
                        help="points of the unrolled adjoint's vmap rows (a select per cond)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--grid", choices=("default", "small"), default="default")
    parser.add_argument("--flux", choices=("capped", "fitted"), default="capped",
                        help="the default scheme, or the fitted flux with TR-BDF2")
    parser.add_argument("--adjoints", default="unrolled,implicit",
                        help="comma-separated Grid.adjoint values, measured in this order")
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    start = time.perf_counter()
    base = segjax.Grid() if args.grid == "default" else segjax.Grid(num_x=48, num_z=24)
    if args.flux == "fitted":
        base = dataclasses.replace(base, flux="fitted", scheme="tr_bdf2")
    rows = {}
    for adjoint in args.adjoints.split(","):
        grid = dataclasses.replace(base, adjoint=adjoint)
        points = args.points if adjoint == "implicit" else args.unrolled_points
        rows[adjoint] = rows_for(grid, args.batch, points, args.repeats)
    emit(table(base, args.batch, args.points, args.repeats, rows,
               time.perf_counter() - start), args.out)


if __name__ == "__main__":
    main()
