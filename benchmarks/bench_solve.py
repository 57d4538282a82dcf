"""Cost of one forward solve at the default grid: NumPy/SciPy loop vs segjax, single vs batch.

Prints a Markdown table: milliseconds per solve of (Λ, Pe) → I_d for

- the plain NumPy/SciPy implementation of the same scheme (``numpy_reference.py``: a Python
  loop over the x stations, vectorised over z, ``scipy.linalg.solve_banded`` per Newton step);
- ``segjax.solve`` and ``segjax.intensity`` on one point (compiled; median of repeats);
- ``segjax.intensity`` on a batch of 1024 points (one compiled, batched march), per solve;
- the same batch in float32, with its largest |ΔI_d| against float64;
- the same batch in child processes whose ``XLA_FLAGS`` come from ``segjax.configure_cpu``:
  one device with the tuned code generation, and all cores (one CPU device each, the sharded
  chunk solver that ``segjax.phase_map`` uses) with JAX's default and with the tuned code
  generation;

plus the compile time of each path (first call minus a compiled call) and the ratio of the
batched rate to the NumPy rate. The points are drawn from the paper's physical range (glass
spheres d_s ≥ 0.5 mm, d_l ≤ 4 mm, 1.1 ≤ R ≤ 2.9, v_r = 0.1–100 mm/s, L = 0.1–30 m, α = 24°)
through ``segjax.dimensionless``. Timings are wall-clock on whatever the machine runs at the
same time (its load is printed); they are evidence, not assertions.

Usage:
    python benchmarks/bench_solve.py [--out benchmarks/results/solve.md [--overwrite]]
        [--devices N]   (N CPU devices for the all-cores row; default: the number of cores)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

import segjax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _output import add_out_options, emit, refuse_existing_out  # noqa: E402
from numpy_reference import solve_reference_on  # noqa: E402

BATCH = 1024
NUMPY_POINTS = 48
SINGLE_REPEATS = 30
BATCH_REPEATS = 5


def physical_points(count, seed=0):
    """(Λ, Pe) of ``count`` random heaps in the paper's range of the scaling laws."""
    rng = np.random.default_rng(seed)
    ratio = rng.uniform(1.1, 2.9, count)
    d_s = np.exp(rng.uniform(np.log(0.5e-3), np.log(4e-3 / ratio)))  # m, keeps d_l ≤ 4 mm
    v_r = np.exp(rng.uniform(np.log(1e-4), np.log(0.1), count))  # m/s
    length = np.exp(rng.uniform(np.log(0.1), np.log(30.0), count))  # m
    q = segjax.flow_rate_from_rise_velocity(v_r, length)
    lam, pe = segjax.dimensionless(d_s, ratio * d_s, q, length)
    return np.asarray(lam), np.asarray(pe)


def _time(call, repeats):
    """(first-call seconds, (median, best) seconds of ``repeats`` further calls)."""
    start = time.perf_counter()
    jax.block_until_ready(call(0))
    first = time.perf_counter() - start
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(call(i + 1))
        times.append(time.perf_counter() - start)
    return first, (statistics.median(times), min(times))


def _sharded_worker(num_devices):
    """Child process: time the batch on ``num_devices`` CPU devices (flags set by the parent);
    print JSON."""
    from segjax._phase import _chunk_solver, _to_devices

    devices = tuple(jax.devices())
    if len(devices) != num_devices:
        raise SystemExit(f"expected {num_devices} devices, got {len(devices)}")
    lam, pe = physical_points(BATCH)
    solver, sharding = _chunk_solver(segjax.Grid(), devices)
    inputs = [_to_devices(np.asarray(a, float), sharding) for a in (lam, pe, np.full(BATCH, 0.5))]
    first, times = _time(lambda i: solver(*inputs)[0], BATCH_REPEATS)
    values = np.asarray(solver(*inputs)[0], dtype=float)
    print(json.dumps({"first": first, "times": times, "intensity": values.tolist()}))


def run_sharded(num_devices, codegen):
    """Run :func:`_sharded_worker` in a child with ``num_devices`` CPU devices and, if
    ``codegen``, the tuned XLA code generation (``segjax.configure_cpu``)."""
    from segjax._cpu import cpu_flags

    env = dict(os.environ)
    env["XLA_FLAGS"] = cpu_flags(num_devices, codegen=codegen,
                                 current=env.get("XLA_FLAGS", ""))
    done = subprocess.run([sys.executable, __file__, "--worker", str(num_devices)], env=env,
                          capture_output=True, text=True, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return result["first"], tuple(result["times"]), np.asarray(result["intensity"])


def run(grid, num_devices):
    lam, pe = physical_points(BATCH)
    rows = {}

    reference, numpy_times = [], []
    for i in tqdm(range(NUMPY_POINTS), desc="NumPy reference", leave=False):
        start = time.perf_counter()
        reference.append(solve_reference_on(float(lam[i]), float(pe[i]), grid).intensity)
        numpy_times.append(time.perf_counter() - start)
    rows["numpy"] = (statistics.median(numpy_times), min(numpy_times))

    def pick(i):
        return float(lam[i % BATCH]), float(pe[i % BATCH])

    steps = tqdm(total=8, desc="segjax", leave=False)
    rows["solve_first"], rows["solve"] = _time(
        lambda i: segjax.solve(*pick(i), warn=False).intensity, SINGLE_REPEATS)
    steps.update()
    rows["intensity_first"], rows["intensity"] = _time(
        lambda i: segjax.intensity(*pick(i), warn=False), SINGLE_REPEATS)
    steps.update()

    rows["batch_first"], rows["batch"] = _time(
        lambda i: segjax.intensity(lam, pe, warn=False), BATCH_REPEATS)
    steps.update()
    grid32 = dataclasses.replace(grid, dtype="float32")
    rows["batch32_first"], rows["batch32"] = _time(
        lambda i: segjax.intensity(lam, pe, grid=grid32, warn=False), BATCH_REPEATS)
    batch32 = segjax.intensity(lam, pe, grid=grid32, warn=False)
    steps.update()
    batch64, status = segjax.intensity(lam, pe, warn=False, return_status=True)
    steps.update()
    children = {"tuned1": (1, True), "sharded": (num_devices, False),
                "tuned": (num_devices, True)}
    child_values = {}
    for key, (devices, codegen) in children.items():
        rows[f"{key}_first"], rows[key], child_values[key] = run_sharded(devices, codegen)
        steps.update()
    steps.close()

    batch64 = np.asarray(batch64, dtype=float)
    rows["numpy_vs_segjax"] = float(np.max(np.abs(np.asarray(reference)
                                                  - batch64[:NUMPY_POINTS])))
    rows["f32_error"] = float(np.max(np.abs(np.asarray(batch32, dtype=float) - batch64)))
    rows["f32_error_median"] = float(np.median(np.abs(np.asarray(batch32, dtype=float)
                                                      - batch64)))
    rows["child_error"] = max(float(np.max(np.abs(values - batch64)))
                              for values in child_values.values())
    rows["devices"] = num_devices
    rows["unresolved"] = int(np.sum(~np.asarray(status.resolved)))
    rows["fallback"] = int(np.sum(np.asarray(status.fallback_steps) > 0))
    return lam, pe, batch64, rows


def table(grid, lam, pe, intensity, rows):
    ms = 1e3
    per_solve = {key: tuple(t / (BATCH if key.startswith("batch") else 1) for t in rows[key])
                 for key in ("numpy", "solve", "intensity", "batch", "batch32")}
    children = ("tuned1", "sharded", "tuned")
    per_solve.update({key: tuple(t / BATCH for t in rows[key]) for key in children})
    compile_of = {key: rows[f"{key}_first"] - rows[key][0] for key in
                  ("solve", "intensity", "batch", "batch32") + children}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")

    def cells(key):
        median, best = per_solve[key]
        digits = 3 if key.startswith(("batch", "sharded", "tuned")) else 2
        return f"{median * ms:.{digits}f} | {best * ms:.{digits}f}"

    def ratio(key, which):
        return per_solve["numpy"][which] / per_solve[key][which]

    lines = [
        f"Forward solve at the default grid: num_x = {grid.num_x}, num_z = {grid.num_z}, "
        f"{grid.newton_iterations} Newton iterations, {grid.scheme}, safeguard = "
        f"{grid.safeguard}.",
        "",
        f"Machine: {os.cpu_count()} CPUs ({platform.processor() or platform.machine()}), "
        f"load average {load:.1f} at the end; jax {jax.__version__}, backend "
        f"{jax.default_backend()}.",
        f"Points: {BATCH} heaps from the paper's physical range, Λ ∈ [{lam.min():.3g}, "
        f"{lam.max():.3g}], Pe ∈ [{pe.min():.3g}, {pe.max():.3g}], Λ·Pe ∈ "
        f"[{(lam * pe).min():.3g}, {(lam * pe).max():.3g}], I_d ∈ [{intensity.min():.3g}, "
        f"{intensity.max():.3g}]; {rows['unresolved']} flagged unresolved, "
        f"{rows['fallback']} with backward-Euler fallback steps.",
        "",
        "| path | ms per solve, median | best | compile (s) | notes |",
        "|---|---:|---:|---:|---|",
        f"| NumPy/SciPy reference (Python loop over x) | {cells('numpy')} | – | "
        f"{NUMPY_POINTS} points; max abs ΔI_d vs segjax {rows['numpy_vs_segjax']:.1e} |",
        f"| `segjax.solve`, single | {cells('solve')} | {compile_of['solve']:.1f} | "
        f"{SINGLE_REPEATS} repeats, `warn=False` |",
        f"| `segjax.intensity`, single | {cells('intensity')} | "
        f"{compile_of['intensity']:.1f} | {SINGLE_REPEATS} repeats, `warn=False` |",
        f"| `segjax.intensity`, batch of {BATCH}, float64 | {cells('batch')} | "
        f"{compile_of['batch']:.1f} | {rows['batch'][0]:.2f} s per batch, "
        f"{BATCH_REPEATS} repeats |",
        f"| `segjax.intensity`, batch of {BATCH}, float32 | {cells('batch32')} | "
        f"{compile_of['batch32']:.1f} | {rows['batch32'][0]:.2f} s per batch; abs ΔI_d vs "
        f"float64: max {rows['f32_error']:.1e}, median {rows['f32_error_median']:.1e} |",
        f"| batch of {BATCH}, float64, 1 device, `configure_cpu(1)` code generation | "
        f"{cells('tuned1')} | {compile_of['tuned1']:.1f} | {rows['tuned1'][0]:.2f} s per batch |",
        f"| batch of {BATCH}, float64, {rows['devices']} CPU devices (all cores, the "
        f"`phase_map` chunk solver), JAX's default code generation | {cells('sharded')} | "
        f"{compile_of['sharded']:.1f} | {rows['sharded'][0]:.2f} s per batch |",
        f"| batch of {BATCH}, float64, {rows['devices']} CPU devices, `configure_cpu()` "
        f"(what the `segjax` command uses) | {cells('tuned')} | {compile_of['tuned']:.1f} | "
        f"{rows['tuned'][0]:.2f} s per batch; the child rows' max abs ΔI_d vs the float64 "
        f"batch above: {rows['child_error']:.1e} |",
        "",
        f"Batched float64 rate / NumPy rate, from the medians (best times in brackets; target "
        f"≥ 100×): **{ratio('batch', 0):.1f}×** ({ratio('batch', 1):.1f}×) on one device with "
        f"JAX's defaults, {ratio('tuned1', 0):.1f}× ({ratio('tuned1', 1):.1f}×) with the "
        f"tuned code generation, {ratio('sharded', 0):.1f}× ({ratio('sharded', 1):.1f}×) on "
        f"all {rows['devices']} cores, **{ratio('tuned', 0):.1f}×** "
        f"({ratio('tuned', 1):.1f}×) on all cores with `segjax.configure_cpu()`. float32 "
        f"(one device, defaults): {ratio('batch32', 0):.1f}×; single `segjax.intensity`: "
        f"{ratio('intensity', 0):.1f}×. The NumPy reference runs on one core (NumPy's small "
        "array operations are single-threaded).",
        "Compile time is the first call minus a compiled call.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    parser.add_argument("--devices", type=int, default=os.cpu_count() or 1,
                        help="CPU devices for the all-cores row (default: number of cores)")
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        _sharded_worker(args.worker)
        return
    refuse_existing_out(parser, args)
    grid = segjax.Grid()
    lam, pe, intensity, rows = run(grid, args.devices)
    text = table(grid, lam, pe, intensity, rows)
    emit(text, args.out)


if __name__ == "__main__":
    main()
