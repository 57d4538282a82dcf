"""Cold and warm starts of the ``segjax`` command: the persistent compilation cache.

    python benchmarks/bench_warm_start.py --quick      # segjax paper --quick and segjax fit
    python benchmarks/bench_warm_start.py              # also the full segjax paper
    python benchmarks/bench_warm_start.py --out benchmarks/results/warm_start.md --overwrite

Each command runs as a fresh process (``python -m segjax ...``), three ways, with a new empty
cache folder (``SEGJAX_CACHE_DIR``) per command:

- "no cache": ``SEGJAX_COMPILATION_CACHE=0``, every program is compiled;
- "cold": the first run with the cache on (compiles, and writes the cache);
- "warm": a second run with the same cache folder (reads it).

Wall time of the whole process (import, compilation, computation, file output), the size of
the cache folder after the cold run, and the CPU time of the process. A second table splits the
time JAX reports through ``jax.monitoring`` for each run: XLA compilation, reading the cache,
and lowering jaxprs to MLIR (done in every process: the cache key is a hash of the lowered
program); the rest of the wall time is tracing, running, importing and writing files. Outputs
go to a temporary folder that is removed afterwards.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _output import add_out_options, emit, refuse_existing_out

ROOT = Path(__file__).resolve().parent.parent
EVENTS = {"compile": "/jax/core/compile/backend_compile_duration",
          "cache read": "/jax/compilation_cache/cache_retrieval_time_sec",
          "lowering": "/jax/core/compile/jaxpr_to_mlir_module_duration"}


def _child(record: str, argv):
    """Run ``segjax ARGV`` in this process, summing JAX's compile-time events into RECORD."""
    import jax.monitoring

    sums = collections.Counter()
    names = {event: name for name, event in EVENTS.items()}

    def listener(event, duration, **_):
        if event in names:
            sums[names[event]] += duration

    jax.monitoring.register_event_duration_secs_listener(listener)
    sys.path.insert(0, str(ROOT))
    from segjax._cli.main import main

    code = main(argv)
    Path(record).write_text(json.dumps(sums))
    raise SystemExit(code)


def _commands(quick: bool):
    commands = [("segjax paper --quick", ["paper", "--quick", "--no-progress"]),
                ("segjax fit fits/data", ["fit", str(ROOT / "fits" / "data"), "--no-progress"])]
    if not quick:
        commands.insert(1, ("segjax paper", ["paper", "--no-progress"]))
    return commands


def _run(argv, cache: Path, work: Path, enabled: bool):
    """(wall s, CPU s, JAX event sums) of one ``segjax`` process."""
    env = dict(os.environ, SEGJAX_CACHE_DIR=str(cache),
               SEGJAX_COMPILATION_CACHE="1" if enabled else "0",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = work / f"out-{time.monotonic_ns()}"
    record = work / f"events-{time.monotonic_ns()}.json"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    result = subprocess.run([sys.executable, __file__, "--child", str(record), *argv, "--out",
                             str(out)], env=env, cwd=work, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({result.returncode}):\n{result.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(record.read_text())


def _size_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) / 1e6


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        _child(sys.argv[2], sys.argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="leave out the full segjax paper")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    rows = []
    with tempfile.TemporaryDirectory(prefix="segjax-warm-") as tmp:
        tmp = Path(tmp)
        for label, argv in _commands(args.quick):
            cache = tmp / f"cache-{len(rows)}"
            load = os.getloadavg()[0]
            none = _run(argv, cache, tmp, enabled=False)
            cold = _run(argv, cache, tmp, enabled=True)
            size = _size_mb(cache)
            warm = _run(argv, cache, tmp, enabled=True)
            rows.append((label, none, cold, warm, size, load))
            print(f"{label}: no cache {none[0]:.1f} s, cold {cold[0]:.1f} s, "
                  f"warm {warm[0]:.1f} s", file=sys.stderr, flush=True)
    lines = [
        "Cold and warm starts of the `segjax` command.",
        "",
        f"`python benchmarks/bench_warm_start.py{' --quick' if args.quick else ''}`; "
        f"{os.cpu_count()} CPUs; one fresh process per run; wall (CPU) seconds of the whole "
        "process. The machine may be shared: the load average before each command is given.",
        "",
        "| command | no cache | cold (writes cache) | warm (reads cache) | cache size | "
        "load before |",
        "|---|---|---|---|---|---|",
    ]
    for label, none, cold, warm, size, load in rows:
        lines.append(f"| `{label}` | {none[0]:.1f} ({none[1]:.0f}) | {cold[0]:.1f} "
                     f"({cold[1]:.0f}) | {warm[0]:.1f} ({warm[1]:.0f}) | {size:.0f} MB | "
                     f"{load:.1f} |")
    lines += ["", "Where the time goes (s, summed over the process; the rest of the wall time is "
              "tracing, running, imports and file output):", "",
              "| command | run | wall | XLA compile | cache read | lowering | rest |",
              "|---|---|---|---|---|---|---|"]
    for label, *runs, _, _ in rows:
        for name, (wall, _, events) in zip(("no cache", "cold", "warm"), runs, strict=True):
            # JAX's compile event spans the cache lookup: XLA's own share is the difference.
            read = events.get("cache read", 0.0)
            spent = [events.get("compile", 0.0) - read, read, events.get("lowering", 0.0)]
            lines.append(f"| `{label}` | {name} | {wall:.1f} | "
                         + " | ".join(f"{v:.1f}" for v in spent) + f" | {wall - sum(spent):.1f} |")
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
