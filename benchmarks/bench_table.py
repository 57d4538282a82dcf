"""Error against run time: ``segjax.tabulated_intensity`` beside the solves it stands for.

Over the 40 × 40 (Λ, Pe) plane at c0 = 0.5 (the stored converged references of ``plane.py``),
three ways to I_d: the default grid's batched solve, ``Grid.stiff()`` extrapolated against its
half grid (``richardson=True``, what the table's nodes are), and the table. For each: the time
per point of the compiled batch over the 1600 points (least of 5, the same run), the share
within 1e-3 of the reference, the worst and the median error. For the table also ∂I_d/∂Λ and
∂I_d/∂Pe by ``jax.grad`` (vmapped) against the 12 × 12 plane's converged derivatives, and the
time of value and both derivatives per point. Then, at ``--samples`` random points of the
whole domain (Λ, Pe log-uniform over the plane, c0 uniform in [0.1, 0.9]; seed 0), the table
against direct solves of its own nodes' grid: what the interpolation adds to the nodes' errors.

    python benchmarks/bench_table.py [--out results/table.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out, share
from _timing import least_time

import segjax
from segjax import Grid
from segjax._table import intensity_table

RESULTS = Path(__file__).resolve().parent / "results"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=192,
                        help="random points of the domain for the check against direct solves")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    big = dict(np.load(RESULTS / "plane_reference_40.npz"))
    small = dict(np.load(RESULTS / "plane_reference_12.npz"))
    lam, pe = jnp.asarray(big["lam"]), jnp.asarray(big["pe"])
    default = jax.jit(lambda a, b: segjax.intensity(a, b, warn=False))
    stiff = jax.jit(lambda a, b: segjax.intensity(a, b, grid=Grid.stiff(), richardson=True,
                                                  warn=False))
    table = jax.jit(segjax.tabulated_intensity)
    both = jax.jit(jax.vmap(jax.value_and_grad(segjax.tabulated_intensity, argnums=(0, 1))))
    rows = []
    for label, call, repeats in (("default grid `Grid()`", default, 5),
                                 ("`Grid.stiff()`, `richardson=True`", stiff, 1),
                                 ("`tabulated_intensity`", table, 5)):
        seconds = least_time(lambda call=call: call(lam, pe), repeats)
        error = np.abs(np.asarray(call(lam, pe)) - big["intensity"])
        rows.append(f"| {label} | {1e6 * seconds / lam.size:.3g} | {share(np.mean(error <= 1e-3))} "
                    f"| {error.max():.1e} | {np.median(error):.1e} |")
    grad_seconds = least_time(lambda: both(lam, pe))
    known = np.isfinite(small["d_pe"])
    _, (d_lam, d_pe) = both(jnp.asarray(small["lam"][known]), jnp.asarray(small["pe"][known]))
    derivative = []
    for mine, name in ((d_lam, "d_lam"), (d_pe, "d_pe")):
        true = small[name][known]
        relative = np.abs(np.asarray(mine) - true) / np.abs(true)
        lost = int(np.sum(np.abs(np.asarray(mine)) < 1e-3 * np.abs(true)))
        derivative.append(f"{share(np.mean(relative <= 0.02))} within 2 %, worst "
                          f"{100 * relative.max():.1f} %, {lost} lost")
    rng = np.random.default_rng(0)
    points = (10.0 ** rng.uniform(-2.0, 2.0, args.samples),
              10.0 ** rng.uniform(0.0, 3.0, args.samples), rng.uniform(0.1, 0.9, args.samples))
    direct = np.concatenate([np.asarray(segjax.intensity(
        points[0][k:k + 64], points[1][k:k + 64], c0=points[2][k:k + 64], grid=Grid.stiff(),
        richardson=True, warn=False)) for k in range(0, args.samples, 64)])
    off = np.abs(np.asarray(segjax.tabulated_intensity(points[0], points[1], c0=points[2]))
                 - direct)
    at = int(np.argmax(off))
    made = intensity_table()
    lines = [
        "# Error against run time: the tabulated intensity", "",
        f"Solver fingerprint {solver_fingerprint()}; table "
        f"{' × '.join(str(n) for n in made.intensity.shape)} nodes (log10 Λ, log10 Pe, c0) at "
        f"fingerprint {made.fingerprint}. The 40 × 40 plane at c0 = 0.5 against its converged "
        "references; times per point of the compiled batch of 1600 points (least of 5; the "
        f"extrapolated `Grid.stiff()` solve: one timed run), on {jax.devices()[0].device_kind}.",
        "", "| I_d from | µs per point | within 1e-3 | worst | median |", "|---|---|---|---|---|",
        *rows, "",
        f"The table's value and both derivatives (`jax.vmap(jax.value_and_grad(...))`): "
        f"{1e6 * grad_seconds / lam.size:.3g} µs per point. Against the converged derivatives "
        f"of the 12 × 12 plane ({int(known.sum())} points): ∂I_d/∂Λ {derivative[0]}; "
        f"∂I_d/∂Pe {derivative[1]}.", "",
        f"Off the nodes in all three axes, {args.samples} random points (seed 0), against "
        f"direct solves on the nodes' grid: within 1e-3 at {share(np.mean(off <= 1e-3))}, "
        f"within 1e-4 at {share(np.mean(off <= 1e-4))}, worst {off[at]:.1e} at (Λ, Pe, c0) = "
        f"({points[0][at]:.3g}, {points[1][at]:.3g}, {points[2][at]:.3f}), median "
        f"{np.median(off):.1e}."]
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
