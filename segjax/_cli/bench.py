"""``segjax bench``: a small built-in timing table, or a script of ``benchmarks/``.

    segjax bench                      # compile time, ms per solve single and batched
    segjax bench --list               # the scripts of benchmarks/ that have a main()
    segjax bench work_precision --quick

Timings are printed, never asserted; the scripts own their tables and outputs.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from .._units import integer
from .common import EXIT_OK, CommandError


def add_bench_parser(commands):
    bench = commands.add_parser(
        "bench", help="timing table, or run a script of benchmarks/",
        description="Without a script: a small timing table (compile time, ms per solve single "
                    "and batched) on a few grids. With a script name: run that benchmark "
                    "script's main() with the remaining arguments.")
    bench.add_argument("script", nargs="?", help="name of a benchmarks/*.py script")
    bench.add_argument("script_args", nargs=argparse.REMAINDER, help="its arguments")
    bench.add_argument("--list", action="store_true", help="list the benchmark scripts")
    bench.add_argument("--dir", help="benchmark folder (default: the repository's benchmarks/)")
    bench.add_argument("--quick", action="store_true", help="one small grid only")
    bench.add_argument("--batch", type=integer, default=256, help="batch size (default 256)")
    bench.set_defaults(handler=run_bench)


def _benchmark_dir(args) -> Path:
    folder = Path(args.dir) if args.dir else Path(__file__).resolve().parents[2] / "benchmarks"
    if not folder.is_dir():
        raise CommandError(f"no benchmark folder at {folder} (pass --dir)")
    return folder


def _benchmark_scripts(folder: Path) -> dict:
    return {p.stem: p for p in sorted(folder.glob("*.py"))
            if not p.name.startswith("_") and "def main(" in p.read_text(encoding="utf-8")}


def run_bench(args):
    if args.list or args.script:
        scripts = _benchmark_scripts(_benchmark_dir(args))
        if args.list:
            print("\n".join(scripts) if scripts else "no benchmark scripts with a main()")
            return EXIT_OK
        if args.script not in scripts:
            raise CommandError(f"no benchmark {args.script!r}; available: "
                               f"{', '.join(scripts) or 'none'}")
        return _run_script(scripts[args.script], args.script_args)
    if args.batch < 1:
        raise CommandError(f"--batch must be an integer >= 1; got {args.batch}")
    from .._limits import check_solve

    check_solve(192, 96, args.batch, "intensity")  # the largest grid of the table
    print(_timing_table(quick=args.quick, batch=args.batch))
    return EXIT_OK


def _run_script(path: Path, script_args) -> int:
    import importlib.util
    import inspect

    spec = importlib.util.spec_from_file_location(f"segjax_benchmark_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    saved_argv, saved_path = sys.argv, list(sys.path)
    sys.argv = [str(path), *script_args]
    sys.path.insert(0, str(path.parent))  # a script may import its neighbours
    try:
        spec.loader.exec_module(module)
        takes_argv = bool(inspect.signature(module.main).parameters)
        status = module.main(list(script_args)) if takes_argv else module.main()
    except SystemExit as exit_:
        status = exit_.code
    finally:
        sys.argv, sys.path[:] = saved_argv, saved_path
    return status if isinstance(status, int) else EXIT_OK


def _timing_table(*, quick, batch) -> str:
    """Compile time, ms per solve single and batched, on a few grids at (Λ, Pe) = (0.83, 19.4)."""
    import jax
    import numpy as np

    import segjax

    grids = [segjax.Grid(num_x=48, num_z=24)] if quick else [
        segjax.Grid(num_x=48, num_z=24), segjax.Grid(), segjax.Grid(num_x=192, num_z=96)]
    lam, pe = 0.83, 19.4
    lams = np.linspace(0.5, 1.2, batch)
    rows = []
    for grid in grids:
        start = time.perf_counter()
        value = jax.block_until_ready(segjax.intensity(lam, pe, grid=grid, warn=False))
        first = time.perf_counter() - start
        single = _best_time(lambda g=grid: segjax.intensity(lam, pe, grid=g, warn=False))
        jax.block_until_ready(segjax.intensity(lams, pe, grid=grid, warn=False))
        batched = _best_time(lambda g=grid: segjax.intensity(lams, pe, grid=g, warn=False))
        rows.append([f"{grid.num_x} × {grid.num_z}", f"{first - single:.2f}",
                     f"{single * 1e3:.2f}", f"{batched / batch * 1e3:.3f}",
                     f"{float(value):.6f}"])
    cached = bool(jax.config.jax_compilation_cache_dir)  # segjax --no-cache leaves it unset
    header = ["grid", "compile or cache load (s)" if cached else "compile (s)", "single (ms)",
              f"batch of {batch} (ms/solve)", f"I_d({lam}, {pe})"]
    from .paper_report import markdown_table

    return markdown_table(header, rows) + (
        f"\n\n{segjax.__version__}, {jax.default_backend()} backend, "
        f"{jax.device_count()} device(s); best of 3 runs after compilation"
        + ("; the first call may load the program from the compilation cache (--no-cache "
           "for a cold compile)" if cached else ""))


def _best_time(function, repeats=3) -> float:
    import jax

    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function())
        best = min(best, time.perf_counter() - start)
    return best
