"""The ``segjax`` command: a thin layer over the library API.

    segjax paper   reproduce the paper (cases, Figs. 7–11, refit, report) into a new folder
    segjax solve   one condition, in physical units or as (Λ, Pe): Λ, Pe, S, δ, D, I_d
    segjax phase   an I_d map or an I_d = level contour over two parameters (options or TOML)
    segjax fit     refit the five constants to data files; a report out
    segjax bench   a built-in timing table, or a script of benchmarks/

Units are explicit: each option states its unit, and a value may carry its own (``1.5mm``,
``2e-3m``, ``3 mm/s``). Exit codes: 0 success; 1 an invalid value, a bad file or an output that
exists; 2 a malformed command line. Errors are one line on stderr, ``segjax: error: ...``.
On a CPU the command runs on all cores with the XLA code generation that suits the march
(:func:`segjax.configure_cpu`); ``SEGJAX_CPU_DEFAULTS=0`` leaves JAX's defaults.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
import warnings
from pathlib import Path

from .._cpu import _backends_initialized, configure_cpu
from .common import (
    EXIT_INVALID,
    EXIT_OK,
    EXIT_USAGE,
    CommandError,
    UsageError,
    note,
)


class _Parser(argparse.ArgumentParser):
    """argparse with errors raised (one line, our format) instead of usage + exit."""

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


# -- segjax paper -----------------------------------------------------------------------------
def run_paper(args):
    from .paper import next_free_directory, reproduce_paper

    requested = Path(args.out)
    target = requested if args.overwrite else next_free_directory(requested)
    if target != requested:
        note(f"{requested}/ holds an earlier run; writing to {target}/ instead "
             "(pass --overwrite to replace the earlier run)")
    note(f"reproducing the paper into {target}/" + (" (quick: reduced sizes)" if args.quick
                                                    else ""))
    start = time.perf_counter()
    run = reproduce_paper(target, quick=args.quick, overwrite=args.overwrite,
                          progress=not args.no_progress, log=note)
    note(f"done in {time.perf_counter() - start:.0f} s: {len(run.figures)} figures, "
         "fit and report")
    print(run.report)
    return EXIT_OK


# -- the parser -------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``segjax`` (subcommands paper, solve, phase, fit, bench)."""
    from .. import __version__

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
    paper.set_defaults(handler=run_paper)

    from .bench import add_bench_parser
    from .fit import add_fit_parser
    from .phase import add_phase_parser
    from .solve import add_solve_parser

    add_solve_parser(commands)
    add_phase_parser(commands)
    add_fit_parser(commands)
    add_bench_parser(commands)
    return parser


# -- errors and warnings as one line -----------------------------------------------------------
def _one_line(error) -> str:
    text = str(error) or type(error).__name__
    text = re.sub(r"np\.(?:float|int)\d+\((.*?)\)", r"\1", text)  # NumPy 2 scalar reprs
    return " ".join(text.split())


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
    if os.environ.get("SEGJAX_CPU_DEFAULTS", "1") != "0" and not _backends_initialized():
        configure_cpu()  # all cores and the faster CPU code generation (segjax._cpu)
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
