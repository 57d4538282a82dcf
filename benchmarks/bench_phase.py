"""Phase-map throughput and memory: points per second, compile time, buffers vs num_x.

    python benchmarks/bench_phase.py                     # 100 × 100 map, default grid
    python benchmarks/bench_phase.py --host-devices 2    # shard over 2 CPU devices
    python benchmarks/bench_phase.py --host-devices 2 --tuned   # and segjax.configure_cpu's
                                                         # code generation
    python benchmarks/bench_phase.py --quick             # 30 × 30 map, fewer memory rows

Table 1: a (v_r, L) map of d_s = 1 mm, d_l = 2 mm at the default grid, v_r = 0.01–100 mm/s,
L = 0.1–30 m. "compile" is the first call's time less its chunks' run time; "run" is the
whole map after compilation (wall clock, and CPU time of the process).
Table 2: XLA's buffer assignment of one compiled chunk (temporaries + arguments + outputs)
against the number of x steps, for the I_d-only path and, for contrast, the field path.
Table 3: a refined contour on the map, and the critical rise velocity with its band.
"""

from __future__ import annotations

import argparse
import math
import os
import time


def _parse():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=100, help="samples per map axis")
    parser.add_argument("--chunk", type=int, nargs="+", default=[256, 1024],
                        help="chunk sizes to time")
    parser.add_argument("--host-devices", type=int, default=1,
                        help="number of CPU devices to shard over (sets XLA_FLAGS)")
    parser.add_argument("--tuned", action="store_true",
                        help="also set segjax.configure_cpu's XLA code-generation flags")
    parser.add_argument("--quick", action="store_true", help="30 × 30 map, three memory rows")
    parser.add_argument("--skip-memory", action="store_true", help="leave out table 2")
    return parser.parse_args()


def _throughput(size, chunks):
    import numpy as np

    import segjax
    from segjax._phase import phase_map

    v_r, lengths = np.geomspace(1e-5, 1e-1, size), np.geomspace(0.1, 30.0, size)
    fixed = dict(d_s=1e-3, d_l=2e-3, grid=segjax.Grid(), progress=False)
    print(f"\nTable 1: {size} x {size} = {size * size} points, default grid "
          f"{segjax.Grid().num_x} x {segjax.Grid().num_z}, {os.cpu_count()} CPUs")
    print(f"load average before: {os.getloadavg()[0]:.1f} (the machine is shared: wall times "
          "grow with it; CPU seconds less so)")
    print(f"{'devices':>7} {'chunk':>6} {'compile s':>10} {'run s':>8} {'run CPU s':>10} "
          f"{'points/s':>9} {'resolved':>9}")
    for chunk in chunks:
        # Warm up with at least one full chunk, so that the compiled shape is the map's.
        side = math.isqrt(chunk - 1) + 1
        start = time.perf_counter()
        phase_map("v_r", v_r[:side], "L", lengths[:side], chunk_size=chunk, **fixed)
        first = time.perf_counter() - start
        start, cpu = time.perf_counter(), time.process_time()
        m = phase_map("v_r", v_r, "L", lengths, chunk_size=chunk, **fixed)
        run, cpu = time.perf_counter() - start, time.process_time() - cpu
        per_chunk = run / -(-size * size // chunk)
        compile_time = first - per_chunk * -(-side * side // chunk)
        print(f"{len(m.setup.devices):>7} {chunk:>6} {compile_time:>10.2f} {run:>8.2f} "
              f"{cpu:>10.2f} {size * size / run:>9.0f} {m.resolved.mean():>9.1%}")
    return m


def _queries(m):
    import numpy as np

    from segjax._contour import intensity_contour
    from segjax._critical import critical_rise_velocity

    print("\nTable 3: design queries on the same setup (wall s)")
    start = time.perf_counter()
    contour = intensity_contour(m, 1.0 / math.e)
    took = time.perf_counter() - start
    print(f"intensity_contour, I_d = 1/e on the map: {contour.x.size} points, "
          f"max |I_d − 1/e| = {np.max(np.abs(contour.intensity - 1.0 / math.e)):.1e}: "
          f"{took:.2f} s (includes compiling the refinement batch size)")
    lengths = np.geomspace(0.1, 30.0, 8)
    for label in ("first (compiles)", "second"):
        start = time.perf_counter()
        rate = critical_rise_velocity(1e-3, 2e-3, lengths, covariance=np.eye(5) * 1e-4)
        print(f"critical_rise_velocity with delta-method band, 8 lengths, {label}: "
              f"{time.perf_counter() - start:.2f} s, converged {rate.converged.all()}")


def _memory(rows, chunk=1024):
    import jax
    import jax.numpy as jnp

    import segjax
    from segjax._phase import _chunk_solver
    from segjax._solve import _batched

    print(f"\nTable 2: XLA buffers of one chunk of {chunk} points (num_z = 48), MiB")
    print(f"{'num_x':>6} {'I_d-only':>9} {'field':>9}")
    for num_x, with_field in rows:
        grid = segjax.Grid(num_x=num_x, num_z=48)
        solver, sharding = _chunk_solver(grid, tuple(jax.devices()))
        spec = jax.ShapeDtypeStruct((chunk,), jnp.float64, sharding=sharding)
        lean = _total(solver.lower(spec, spec, spec).compile().memory_analysis())
        field = "-"
        if with_field:
            plain = jax.ShapeDtypeStruct((chunk,), jnp.float64)
            compiled = _batched.lower(plain, plain, plain, grid=grid, output="field").compile()
            field = f"{_total(compiled.memory_analysis()):.2f}"
        print(f"{num_x:>6} {lean:>9.3f} {field:>9}")


def _total(analysis):
    size = (analysis.temp_size_in_bytes + analysis.argument_size_in_bytes
            + analysis.output_size_in_bytes)
    return size / 2**20


def main():
    args = _parse()
    if args.host_devices > 1 or args.tuned:
        # Must precede the first computation: the device count is fixed when JAX starts.
        from segjax._cpu import cpu_flags

        os.environ["XLA_FLAGS"] = cpu_flags(args.host_devices, codegen=args.tuned,
                                            current=os.environ.get("XLA_FLAGS", ""))
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    size = 30 if args.quick else args.size
    _queries(_throughput(size, args.chunk))
    rows = [(48, True), (192, True), (768, True)] if args.quick else \
        [(48, True), (96, True), (192, True), (384, True), (768, True), (3072, False)]
    if not args.skip_memory:
        _memory(rows)


if __name__ == "__main__":
    main()
