"""Cost of the posterior: NUTS on the shipped ``fits/data``, chains batched.

Prints one row per configuration: likelihood grid, NUTS tree-depth limit, chains × draws
(after the warm-up), the wall time of the fit that seeds the sampler, of the warm-up
(compilation included), of the draws (the first block compiles), the mean leapfrog steps per
draw, the divergences, the worst R̂ and the smallest bulk ESS, and bulk ESS per second of
sampling. A row also gives the cost of one batched log-density gradient (4 chains, reverse
mode), measured after compilation. Wall times are of this machine at this moment (the 2-core
reference machine is shared: rerun, and compare rows of one run only); the process CPU time
(all threads) of the whole call is given beside them, as a measure of the work that does not
depend on what else the machine runs.

Usage: ``python benchmarks/bench_posterior.py [--draws N] [--warmup N] [--chains N]
[--depths 6,4] [--grids 48x24] [--out FILE [--overwrite]]``.
"""

from __future__ import annotations

import argparse
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from _output import add_out_options, emit, refuse_existing_out

import segjax
from segjax.fitting import load_observations, shipped_data_dir
from segjax.fitting._loss import build_problem, loss
from segjax.fitting._posterior import PosteriorWarning, sample_posterior


def gradient_cost(sets, grid, chains, repeats=5):
    """Seconds per batched (vmapped over chains) value-and-gradient of −ℓ, compiled."""
    problem, _ = build_problem(sets, grid)
    theta = jnp.tile(jnp.log(jnp.asarray(segjax.PAPER_CONSTANTS)), (chains, 1))
    function = jax.jit(jax.vmap(jax.value_and_grad(lambda t: -loss(t, problem, grid))))
    jax.block_until_ready(function(theta))
    started = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(function(theta))
    return (time.perf_counter() - started) / repeats


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=1000)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--chains", type=int, default=4)
    parser.add_argument("--depths", default="6", help="comma-separated max_doublings")
    parser.add_argument("--grids", default="48x24", help="comma-separated NXxNZ (no safeguard)")
    add_out_options(parser)
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    sets = load_observations(shipped_data_dir())
    header = ("| grid | max depth | chains × draws | warm-up | fit s | warm-up s | draws s | "
              "total s | CPU s | gradient ms | steps/draw | divergences | max R̂ | min ESS | "
              "ESS/s |")
    rows = [header, "|" + "---|" * 15]
    for grid_text in args.grids.split(","):
        nx, nz = (int(v) for v in grid_text.split("x"))
        grid = segjax.Grid(num_x=nx, num_z=nz, safeguard=False, grading="quadratic")
        cost = gradient_cost(sets, grid, args.chains)
        for depth in (int(v) for v in args.depths.split(",")):
            cpu = time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PosteriorWarning)
                post = sample_posterior(sets, num_chains=args.chains, num_samples=args.draws,
                                        num_warmup=args.warmup, grid=grid, max_doublings=depth,
                                        progress=False)
            cpu = time.process_time() - cpu
            d, s = post.diagnostics, post.seconds
            ess = float(np.nanmin(d.ess_bulk))
            rows.append(f"| {nx}×{nz} | {depth} | {args.chains} × {args.draws} | {args.warmup} "
                        f"| {s['fit']:.0f} | {s['warmup']:.0f} | {s['sampling']:.0f} | "
                        f"{sum(s.values()):.0f} | {cpu:.0f} | {1e3 * cost:.0f} | "
                        f"{d.mean_steps:.2f} | "
                        f"{d.divergences} | {np.nanmax(d.rhat):.4f} | {ess:.0f} | "
                        f"{ess / s['sampling']:.1f} |")
            print(rows[-1], flush=True)
    emit("\n".join(rows) + "\n", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
