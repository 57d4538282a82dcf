"""Cost of recalibration: time to fit, and the price of a gradient relative to a solve.

Prints two tables (wall times on this machine; compile times separate):

1. A fit of the five constants to a 12-condition synthetic set (8 deposit profiles of 20
   points + an I_d sweep of 4 rise velocities, all needing a solve; plus 6 δ and 6 D values)
   at the default grid, with L-BFGS and with Adam: compile time (first fit − second fit of the
   same shapes), wall time of a compiled fit, steps, and time per step.
2. For a batch of B conditions (B = 12 and 64) at the default grid: a forward solve (deposit
   and I_d), the residual Jacobian in forward mode (jax.jacfwd, 5 tangents), and the gradient
   of a scalar misfit in reverse mode (jax.grad), each as wall time per call and as a ratio to
   the forward solve, with XLA's temporary-memory estimate of the compiled program
   (``compiled.memory_analysis()``). Reverse mode stores the march's per-step state; at
   B = 64 on the default grid it must fit in memory without ``jax.checkpoint``.

Usage: ``python benchmarks/bench_fit.py [--grid default|small] [--repeats N]
[--adjoint implicit|unrolled] [--tables cost,fit]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

import segjax
from segjax.fitting import fit, synthetic_set

TRUE = segjax.PAPER_CONSTANTS
START = segjax.ScalingConstants(*(np.array(TRUE) * np.array([1.35, 0.7, 1.3, 1.4, 0.7])))


def twelve_condition_sets(seed, grid):
    """8 deposits + a 4-point I_d sweep (12 solved conditions), + 6 δ and 6 D values."""
    rng = np.random.default_rng(seed)
    sizes = [(1.0, 1.5), (1.0, 2.0), (1.0, 3.0), (1.5, 2.0), (1.5, 3.0), (2.0, 3.0), (2.0, 4.0),
             (1.25, 2.25)]
    flows = np.geomspace(6e-4, 5e-3, len(sizes))
    sets = [synthetic_set(f"deposit{k}", "deposit",
                          {"d_s": a * 1e-3, "d_l": b * 1e-3, "q": q, "L": 0.5},
                          x=np.linspace(0.03, 0.97, 20), uncertainty=0.02, constants=TRUE,
                          rng=rng, grid=grid)
            for k, ((a, b), q) in enumerate(zip(sizes, flows, strict=True))]
    sets.append(synthetic_set("intensity", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": 0.5},
                              sweep="v_r", x=np.geomspace(1e-3, 1e-2, 4), uncertainty=0.02,
                              constants=TRUE, rng=rng, grid=grid))
    for kind, sigma in (("delta", "5%"), ("D", "10%")):
        sets.append(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                  x=np.geomspace(4e-4, 6e-3, 6), uncertainty=sigma,
                                  constants=TRUE, rng=rng, grid=grid))
    return sets


def timed(function):
    """(wall seconds, CPU seconds of this process, output). On a shared machine the CPU time
    is the steadier measure of the work; the wall time is what a user waits."""
    start, cpu = time.perf_counter(), time.process_time()
    out = function()
    jax.block_until_ready(out)
    return time.perf_counter() - start, time.process_time() - cpu, out


def fit_table(grid):
    """L-BFGS first: its first fit compiles the Jacobian and its update (compile ≈ first fit −
    best of two more fits of new data, same shapes). Adam then shares the Jacobian."""
    rows = []
    for optimizer, steps in (("lbfgs", 200), ("adam", 300)):
        runs = []
        for seed in (1, 2, 3):
            sets = twelve_condition_sets(seed, grid)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # Adam may not converge
                wall, cpu, result = timed(lambda s=sets, o=optimizer, n=steps: fit(
                    s, initial=START, grid=grid, optimizer=o, max_steps=n, progress=False))
            runs.append((wall, cpu, result))
        wall, cpu, result = min(runs[1:], key=lambda run: run[0])
        rows.append((optimizer, runs[0][0] - wall, wall, cpu, result.steps, result.converged,
                     result.reduced_chi2))
    print(f"\nFit of 5 constants, 12 solved conditions (+12 kinematic points), grid "
          f"{grid.num_x}x{grid.num_z}, start 30-40 % off")
    print(f"{'optimizer':10s} {'compile [s]':>12s} {'fit wall [s]':>13s} {'fit CPU [s]':>12s} "
          f"{'steps':>6s} {'ms/step':>8s} {'converged':>10s} {'chi2/dof':>9s}")
    for name, compile_s, wall, cpu, steps, converged, chi2 in rows:
        shown = f"{compile_s:12.2f}" if name == "lbfgs" else f"{'(shared)':>12s}"
        print(f"{name:10s} {shown} {wall:13.2f} {cpu:12.2f} {steps:6d} "
              f"{wall / max(steps, 1) * 1e3:8.1f} {str(converged):>10s} {chi2:9.3f}")


def conditions(batch, seed=0):
    """(d_s, d_l, q, L) of ``batch`` heaps: R = 1.3–3, q = 3e-4–8e-3 m²/s, L = 0.3–1 m."""
    rng = np.random.default_rng(seed)
    d_s = np.full(batch, 1e-3)
    d_l = d_s * rng.uniform(1.3, 3.0, batch)
    q = np.exp(rng.uniform(np.log(3e-4), np.log(8e-3), batch))
    L = rng.uniform(0.3, 1.0, batch)
    return tuple(jnp.asarray(a) for a in (d_s, d_l, q, L))


def cost_table(grid, repeats):
    a0 = jnp.asarray(np.array(TRUE))

    def forward(a, d_s, d_l, q, L):
        lam, pe = segjax.dimensionless(d_s, d_l, q, L, segjax.ScalingConstants.from_array(a))
        solution = segjax.solve(lam, pe, grid=grid, warn=False)
        return solution.deposit, solution.intensity

    def misfit(a, *c):
        deposit, intensity = forward(a, *c)
        return jnp.sum((deposit - 0.5) ** 2) + jnp.sum(intensity**2)

    def stacked(a, *c):
        deposit, intensity = forward(a, *c)
        return jnp.concatenate([deposit.ravel(), intensity])

    programs = {"forward solve": jax.jit(forward),
                "jacfwd (5 tangents)": jax.jit(jax.jacfwd(stacked)),
                "grad (reverse)": jax.jit(jax.grad(misfit))}
    print(f"\nDerivative cost, grid {grid.num_x}x{grid.num_z} (safeguard={grid.safeguard}), "
          f"median of {repeats}; ratios of CPU time")
    print(f"{'batch':>5s} {'program':20s} {'compile [s]':>12s} {'wall [ms]':>10s} "
          f"{'CPU [ms]':>9s} {'÷ forward':>10s} {'temp memory [MB]':>17s}")
    for batch in (12, 64):
        args = (a0,) + conditions(batch)
        base = None
        for name, program in programs.items():
            start = time.perf_counter()
            compiled = program.lower(*args).compile()
            compile_s = time.perf_counter() - start
            memory = compiled.memory_analysis()
            temp = getattr(memory, "temp_size_in_bytes", float("nan")) / 2**20
            jax.block_until_ready(compiled(*args))
            samples = [timed(lambda c=compiled, a=args: c(*a))[:2] for _ in range(repeats)]
            wall = statistics.median(w for w, _ in samples)
            cpu = statistics.median(c for _, c in samples)
            base = cpu if base is None else base
            print(f"{batch:5d} {name:20s} {compile_s:12.2f} {wall * 1e3:10.2f} {cpu * 1e3:9.2f} "
                  f"{cpu / base:10.2f} {temp:17.1f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description="time to fit and gradient cost")
    parser.add_argument("--grid", choices=("default", "small"), default="default")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--adjoint", choices=("implicit", "unrolled"), default="implicit",
                        help="Grid.adjoint: how the march is differentiated")
    parser.add_argument("--tables", default="cost,fit", help="which tables, in this order")
    args = parser.parse_args(argv)
    grid = segjax.Grid() if args.grid == "default" else segjax.Grid(num_x=48, num_z=24)
    grid = dataclasses.replace(grid, adjoint=args.adjoint)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"segjax {segjax.__version__}, jax {jax.__version__}, {jax.devices()[0].platform}, "
          f"{jax.device_count()} device(s), {os.cpu_count()} cores, load average {load:.1f} "
          f"at the start; adjoint = {grid.adjoint}")
    for name in args.tables.split(","):
        (cost_table if name == "cost" else lambda g, _: fit_table(g))(grid, args.repeats)


if __name__ == "__main__":
    main()
