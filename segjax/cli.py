"""The ``segjax`` command: a thin layer over the library API.

    segjax paper   reproduce the paper (cases, Figs. 7–11, refit, report) into a new folder
    segjax solve   one condition, in physical units or as (Λ, Pe): Λ, Pe, S, δ, D, I_d
    segjax phase   an I_d map or an I_d = level contour over two parameters (options or TOML)
    segjax fit     refit the five constants to data files; a report out
    segjax bench   a built-in timing table, or a script of benchmarks/

Units are explicit: each option states its unit, and a value may carry its own (``1.5mm``,
``2e-3m``, ``3 mm/s``). Exit codes: 0 success; 1 an invalid value, a bad file or an output that
exists; 2 a malformed command line. Errors are one line on stderr, ``segjax: error: ...``.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import warnings
from pathlib import Path

from ._units import parse_quantity, quantity

EXIT_OK, EXIT_INVALID, EXIT_USAGE = 0, 1, 2
INVERSE_E = math.exp(-1.0)


class UsageError(Exception):
    """A malformed command line (exit code 2)."""


class CommandError(Exception):
    """A well-formed command that cannot be carried out (exit code 1)."""


class _Parser(argparse.ArgumentParser):
    """argparse with errors raised (one line, our format) instead of usage + exit."""

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


# -- shared options -------------------------------------------------------------------------
def _add_grid_options(parser):
    group = parser.add_argument_group("discretisation")
    group.add_argument("--num-x", type=int, metavar="N", help="x steps (default: Grid())")
    group.add_argument("--num-z", type=int, metavar="N", help="z intervals (default: Grid())")
    group.add_argument("--accurate", action="store_true", help="use Grid.accurate()")
    group.add_argument("--dtype", choices=("float64", "float32"), default="float64")


def _grid(args):
    import segjax

    base = segjax.Grid.accurate() if args.accurate else segjax.Grid()
    return segjax.Grid(
        num_x=base.num_x if args.num_x is None else args.num_x,
        num_z=base.num_z if args.num_z is None else args.num_z,
        dtype=args.dtype,
    )


def _add_constants_option(parser):
    parser.add_argument(
        "--constants", metavar="SPEC",
        help="scaling constants: 'C_S=0.3,beta_D=1.4' (others keep the paper's values) or a "
             "JSON file with those keys (top level or under 'constants')",
    )


def _constants(spec):
    import segjax

    if spec is None:
        return segjax.PAPER_CONSTANTS
    path = Path(spec)
    if path.suffix == ".json" or path.is_file():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as error:
            raise CommandError(f"--constants: {spec}: not valid JSON ({error})") from None
        data = data.get("constants", data) if isinstance(data, dict) else data
        if not isinstance(data, dict):
            raise CommandError(f"--constants: {spec}: expected an object of constants")
        items = {k: v for k, v in data.items() if k in segjax.CONSTANT_NAMES}
        if not items:
            raise CommandError(
                f"--constants: {spec}: none of {', '.join(segjax.CONSTANT_NAMES)} found")
    else:
        items = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            name, equals, value = part.partition("=")
            if not equals:
                raise CommandError(f"--constants: {part!r} is not NAME=VALUE")
            items[name.strip()] = value
    values = {}
    for name, value in items.items():
        if name not in segjax.CONSTANT_NAMES:
            raise CommandError(f"--constants: unknown constant {name!r} "
                               f"(known: {', '.join(segjax.CONSTANT_NAMES)})")
        try:
            values[name] = float(value)
        except (TypeError, ValueError):
            raise CommandError(f"--constants: {name} = {value!r} is not a number") from None
        if not (math.isfinite(values[name]) and values[name] > 0):
            raise CommandError(f"--constants: {name} must be a finite number > 0; "
                               f"got {values[name]!r}")
    return segjax.PAPER_CONSTANTS._replace(**values)


def _add_condition_options(parser, *, required_flow=True):
    group = parser.add_argument_group("condition (physical units; a value may carry its own)")
    group.add_argument("--d-s", type=quantity("length", "mm"), metavar="MM",
                       help="small-particle diameter, mm")
    group.add_argument("--d-l", type=quantity("length", "mm"), metavar="MM",
                       help="large-particle diameter, mm")
    flow = group.add_mutually_exclusive_group()
    flow.add_argument("--q", type=quantity("flow rate", "m^2/s"), metavar="M2/S",
                      help="2D flow rate q, m²/s")
    flow.add_argument("--v-r", type=quantity("velocity", "mm/s"), metavar="MM/S",
                      help="rise velocity of the heap v_r, mm/s (q = v_r L cos α)")
    flow.add_argument("--m-dot", type=quantity("mass rate", "g/s"), metavar="G/S",
                      help="mass feed rate, g/s (needs --solid-fraction, --gap, --width)")
    group.add_argument("--L", type=quantity("length", "m"), metavar="M",
                       help="flowing-layer length (bin width), m")
    group.add_argument("--alpha", type=quantity("angle", "deg", positive=False), default=24.0, metavar="DEG",
                       help="heap angle α, degrees (default 24)")
    group.add_argument("--rho", type=quantity("density", "kg/m^3"), default=2500.0,
                       metavar="KG/M3", help="particle density for --m-dot, kg/m³ (2500)")
    group.add_argument("--solid-fraction", type=float, metavar="F",
                       help="solid volume fraction of the bed for --m-dot (e.g. 0.6)")
    group.add_argument("--gap", type=quantity("length", "mm"), metavar="MM",
                       help="gap thickness T of the bin for --m-dot, mm")
    group.add_argument("--width", type=quantity("length", "m"), metavar="M",
                       help="bin width W for --m-dot, m")


def _flow_rate(args):
    """q in m²/s from whichever of --q, --v-r, --m-dot was given."""
    import segjax

    if args.q is not None:
        return args.q
    if args.v_r is not None:
        return float(segjax.flow_rate_from_rise_velocity(args.v_r, args.L, args.alpha))
    missing = [name for name, value in (("--solid-fraction", args.solid_fraction),
                                        ("--gap", args.gap), ("--width", args.width))
               if value is None]
    if missing:
        raise UsageError(f"--m-dot needs {', '.join(missing)}")
    return float(segjax.flow_rate_from_mass_feed(
        args.m_dot, args.L, rho=args.rho, f=args.solid_fraction, T=args.gap, W=args.width,
        alpha_deg=args.alpha))


def _check_output(path, overwrite):
    path = Path(path)
    if path.exists() and not overwrite:
        raise CommandError(f"{path} exists; pass --overwrite to replace it")
    if not path.parent.is_dir():
        raise CommandError(f"folder {path.parent} does not exist (for {path})")
    return path


# -- segjax paper -----------------------------------------------------------------------------
def _cmd_paper(args):
    from ._paper import next_free_directory, reproduce_paper

    requested = Path(args.out)
    target = requested if args.overwrite else next_free_directory(requested)
    if target != requested:
        _note(f"{requested}/ holds an earlier run; writing to {target}/ instead "
              "(pass --overwrite to replace the earlier run)")
    _note(f"reproducing the paper into {target}/" + (" (quick: reduced sizes)" if args.quick
                                                     else ""))
    start = time.perf_counter()
    run = reproduce_paper(target, quick=args.quick, overwrite=args.overwrite,
                          progress=not args.no_progress, log=_note)
    _note(f"done in {time.perf_counter() - start:.0f} s: {len(run.figures)} figures, "
          "fit and report")
    print(run.report)
    return EXIT_OK


# -- segjax solve -----------------------------------------------------------------------------
def _cmd_solve(args):
    import numpy as np

    import segjax

    grid = _grid(args)
    direct = args.lam is not None or args.pe is not None
    physical = any(getattr(args, name) is not None
                   for name in ("d_s", "d_l", "q", "v_r", "m_dot", "L"))
    if direct and physical:
        raise UsageError("give either --lam/--pe or a physical condition, not both")
    if direct:
        if args.lam is None or args.pe is None:
            raise UsageError("--lam and --pe go together")
        if args.constants is not None:
            raise UsageError("--constants has no effect with --lam/--pe")
        result = {"lam": args.lam, "pe": args.pe}
        lam, pe = args.lam, args.pe
    else:
        missing = [flag for flag, value in (("--d-s", args.d_s), ("--d-l", args.d_l),
                                            ("--L", args.L)) if value is None]
        if args.q is None and args.v_r is None and args.m_dot is None:
            missing.append("one of --q, --v-r, --m-dot")
        if missing:
            raise UsageError(f"missing {', '.join(missing)} (or give --lam and --pe)")
        constants = _constants(args.constants)
        q = _flow_rate(args)
        S, delta, D = (float(v) for v in segjax.kinematics(args.d_s, args.d_l, q, constants))
        lam, pe = (float(v) for v in segjax.dimensionless(args.d_s, args.d_l, q, args.L,
                                                          constants))
        v_r = float(segjax.rise_velocity_from_flow_rate(q, args.L, args.alpha))
        result = {"d_s": args.d_s, "d_l": args.d_l, "q": q, "L": args.L, "alpha_deg":
                  args.alpha, "v_r": v_r, "S": S, "delta": delta, "D": D, "lam": lam, "pe": pe}
    solution = segjax.solve(lam, pe, c0=args.c0, grid=grid, return_field=args.png is not None)
    result.update(
        c0=args.c0, intensity=float(solution.intensity),
        resolved=bool(np.asarray(solution.status.resolved)),
        grid={"num_x": grid.num_x, "num_z": grid.num_z, "dtype": grid.dtype},
    )
    if args.png is not None:
        path = _check_output(args.png, args.overwrite)
        _write_field_png(path, solution, result)
        result["png"] = str(path)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(_format_solve(result))
    return EXIT_OK


def _format_solve(r) -> str:
    def row(name, value, meaning=""):
        return f"{name:<5} = {value:<18} {meaning}".rstrip()

    lines = []
    if "d_s" in r:
        lines += [
            row("d_s", f"{r['d_s'] * 1e3:.4g} mm", "small-particle diameter"),
            row("d_l", f"{r['d_l'] * 1e3:.4g} mm", f"large-particle diameter "
                f"(R = {r['d_l'] / r['d_s']:.4g})"),
            row("q", f"{r['q']:.4g} m²/s", "2D flow rate"),
            row("v_r", f"{r['v_r'] * 1e3:.4g} mm/s", f"rise velocity (α = {r['alpha_deg']:g}°)"),
            row("L", f"{r['L']:.4g} m", "flowing-layer length"),
            row("|S|", f"{r['S'] * 1e3:.4g} mm", "percolation length (eq. 8)"),
            row("δ", f"{r['delta'] * 1e3:.4g} mm", "flowing-layer depth (eq. 9)"),
            row("D", f"{r['D'] * 1e6:.4g} mm²/s", "diffusion coefficient (eq. 10)"),
        ]
    else:
        lines.append("|S|, δ, D: not defined (Λ and Pe given directly)")
    state = "segregated" if r["intensity"] > INVERSE_E else "mixed"
    lines += [
        row("Λ", f"{r['lam']:.6g}", "segregation number |S| L / δ²"),
        row("Pe", f"{r['pe']:.6g}", "Péclet number 2 q δ / (D L)"),
        row("I_d", f"{r['intensity']:.6f}", f"intensity of segregation, c0 = {r['c0']:g}: "
            f"{state} (threshold 1/e)"),
        row("grid", f"{r['grid']['num_x']} × {r['grid']['num_z']}", r["grid"]["dtype"]
            + ("" if r["resolved"] else ", not resolved: see the warning above")),
    ]
    if "png" in r:
        lines.append(f"field and deposit written to {r['png']}")
    return "\n".join(lines)


def _write_field_png(path, solution, result):
    """Field c(x, z) and deposit c(x, −1), the layout of the paper's Fig. 7 (c–f)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x, z = np.asarray(solution.x), np.asarray(solution.z)
    field = np.asarray(solution.field)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True,
                                         constrained_layout=True)
    mesh = top.pcolormesh(x, z, field.T, shading="gouraud", cmap="coolwarm_r", vmin=0, vmax=1)
    figure.colorbar(mesh, ax=(top, bottom), label="$c_s$", shrink=0.5, anchor=(0.0, 1.0))
    top.set_ylabel(r"$z/\delta$")
    top.set_title(f"Λ = {result['lam']:.4g}, Pe = {result['pe']:.4g}, "
                  f"I_d = {result['intensity']:.4f}")
    bottom.plot(x, np.asarray(solution.deposit))
    bottom.set_ylim(-0.02, 1.02)
    bottom.set_xlabel("$x/L$")
    bottom.set_ylabel("$c_s(x, z=-\\delta)$")
    figure.savefig(path, dpi=120)
    plt.close(figure)


# -- segjax bench -----------------------------------------------------------------------------
def _benchmark_dir(args) -> Path:
    folder = Path(args.dir) if args.dir else Path(__file__).resolve().parents[1] / "benchmarks"
    if not folder.is_dir():
        raise CommandError(f"no benchmark folder at {folder} (pass --dir)")
    return folder


def _benchmark_scripts(folder: Path) -> dict:
    return {p.stem: p for p in sorted(folder.glob("*.py"))
            if not p.name.startswith("_") and "def main(" in p.read_text(encoding="utf-8")}


def _cmd_bench(args):
    if args.list or args.script:
        scripts = _benchmark_scripts(_benchmark_dir(args))
        if args.list:
            print("\n".join(scripts) if scripts else "no benchmark scripts with a main()")
            return EXIT_OK
        if args.script not in scripts:
            raise CommandError(f"no benchmark {args.script!r}; available: "
                               f"{', '.join(scripts) or 'none'}")
        return _run_script(scripts[args.script], args.script_args)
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
    header = ["grid", "compile (s)", "single (ms)", f"batch of {batch} (ms/solve)",
              f"I_d({lam}, {pe})"]
    from ._report import markdown_table

    return markdown_table(header, rows) + (
        f"\n\n{segjax.__version__}, {jax.default_backend()} backend, "
        f"{jax.device_count()} device(s); best of 3 runs after compilation")


def _best_time(function, repeats=3) -> float:
    import jax

    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function())
        best = min(best, time.perf_counter() - start)
    return best


# -- the parser -------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``segjax`` (subcommands paper, solve, phase, fit, bench)."""
    from . import __version__

    parser = _Parser(prog="segjax", description="Segregation of bidisperse granular mixtures "
                     "in a quasi-2D bounded heap (Schlick et al., AIChE J. 2015).",
                     epilog="Units: each option states its unit; a value may carry its own "
                            "(1.5mm, 2e-3m, 3mm/s). Exit codes: 0 ok, 1 invalid value or "
                            "file, 2 malformed command line.")
    parser.add_argument("--version", action="version", version=f"segjax {__version__}")
    parser.add_argument("--traceback", action="store_true",
                        help="show the Python traceback of an unexpected error")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    paper = commands.add_parser(
        "paper", help="reproduce the paper: cases, Figs. 7–11, refit, report",
        description="Reproduce the paper end to end, from embedded defaults and without "
                    "network: the Λ, Pe, S, δ, D, I_d of the paper's cases, Figs. 7–11 as "
                    "PNG, a refit of the five constants to the data shipped in fits/, and a "
                    "Markdown report. An existing output folder is never overwritten without "
                    "--overwrite: the next free OUT-2, OUT-3, ... is used instead.")
    paper.add_argument("--out", default="segjax-output", metavar="DIR",
                       help="output folder (default: segjax-output)")
    paper.add_argument("--quick", action="store_true",
                       help="reduced grids and sweeps (seconds; for tests and trials)")
    paper.add_argument("--overwrite", action="store_true",
                       help="write into DIR even if it holds an earlier run")
    paper.add_argument("--no-progress", action="store_true", help="no progress bars")
    paper.set_defaults(handler=_cmd_paper)

    solve = commands.add_parser(
        "solve", help="one condition: Λ, Pe, S, δ, D and I_d (optionally the field as PNG)",
        description="Solve one condition, given in physical units (--d-s, --d-l, one of --q, "
                    "--v-r, --m-dot, and --L) or directly as --lam and --pe.",
        epilog="Example: segjax solve --d-s 1 --d-l 2 --v-r 1.8 --L 0.5")
    _add_condition_options(solve)
    direct = solve.add_argument_group("dimensionless condition")
    direct.add_argument("--lam", type=float, metavar="X", help="segregation number Λ")
    direct.add_argument("--pe", type=float, metavar="X", help="Péclet number Pe")
    solve.add_argument("--c0", type=float, default=0.5,
                       help="feed fraction of small particles (default 0.5)")
    _add_constants_option(solve)
    _add_grid_options(solve)
    solve.add_argument("--png", metavar="FILE", help="write the field and the deposit as PNG")
    solve.add_argument("--overwrite", action="store_true", help="replace an existing --png")
    solve.add_argument("--json", action="store_true", help="print JSON (SI units) instead")
    solve.set_defaults(handler=_cmd_solve)

    from ._cli_phase import add_phase_parser
    from ._cli_fit import add_fit_parser

    add_phase_parser(commands, _add_grid_options, _add_constants_option)
    add_fit_parser(commands)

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
    bench.add_argument("--batch", type=int, default=256, help="batch size (default 256)")
    bench.set_defaults(handler=_cmd_bench)
    return parser


# -- errors and warnings as one line -----------------------------------------------------------
def _one_line(error) -> str:
    text = str(error) or type(error).__name__
    text = re.sub(r"np\.(?:float|int)\d+\((.*?)\)", r"\1", text)  # NumPy 2 scalar reprs
    return " ".join(text.split())


def _note(line):
    print(f"segjax: {line}", file=sys.stderr, flush=True)


_SHOWN_WARNINGS: set[str] = set()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    text = _one_line(message)
    if text not in _SHOWN_WARNINGS:  # the same check can fire from two layers of one call
        _SHOWN_WARNINGS.add(text)
        print(f"segjax: warning: {text}", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    """Entry point of the ``segjax`` command; returns the exit code."""
    import tomllib

    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            raise UsageError("no command given; choose one of paper, solve, phase, fit, bench "
                             "(see 'segjax --help')")
    except UsageError as error:
        print(f"segjax: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exit_:  # --help and --version
        return exit_.code if isinstance(exit_.code, int) else EXIT_OK
    saved = warnings.showwarning
    warnings.showwarning = _show_warning
    _SHOWN_WARNINGS.clear()
    try:
        return args.handler(args)
    except UsageError as error:
        print(f"segjax: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_USAGE
    except (CommandError, ValueError, OSError, tomllib.TOMLDecodeError) as error:
        if isinstance(error, OSError) and error.filename is not None:
            message = f"{error.filename}: {error.strerror or _one_line(error)}"
        else:
            message = _one_line(error)
        print(f"segjax: error: {message}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("segjax: interrupted", file=sys.stderr)
        return 130
    except Exception as error:
        if args.traceback:
            raise
        print(f"segjax: error: unexpected {type(error).__name__}: {_one_line(error)} "
              "(rerun with 'segjax --traceback ...' to see where)", file=sys.stderr)
        return EXIT_INVALID
    finally:
        warnings.showwarning = saved


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
