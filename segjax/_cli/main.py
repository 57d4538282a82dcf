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
(:func:`segjax.configure_cpu`); ``SEGJAX_CPU_DEFAULTS=0`` leaves JAX's defaults. Compiled
programs are kept in a per-user cache folder and reused by the next run
(:func:`segjax.enable_compilation_cache`); ``--no-cache`` or ``SEGJAX_COMPILATION_CACHE=0``
turns that off.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
import warnings

from .._cache import CACHE_DIR_ENV, CACHE_SWITCH_ENV, default_cache_dir, enable_compilation_cache
from .._cpu import _backends_initialized, configure_cpu
from .common import (
    EXIT_INVALID,
    EXIT_OK,
    EXIT_USAGE,
    CommandError,
    UsageError,
    note,
    out_folder,
)

_BAD_VALUE = re.compile(r"^argument (?!COMMAND)[^:]+: (invalid choice|invalid \w+ value)")


class _Parser(argparse.ArgumentParser):
    """argparse with errors raised (one line, our format) instead of usage + exit.

    A value that does not parse (``--d-s abc``, ``--num-x 3.7``, ``--dtype float16``) is a bad
    value, exit code 1 like every other invalid value; an unknown option or a missing
    argument is a malformed command line, exit code 2.
    """

    # Negative numbers, also in scientific notation (--lam -1e-2: the large-particle equation),
    # are values, not options; argparse's own pattern knows only -1 and -0.5. (Its private
    # attribute, read where it tells an option from a value.)
    _NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NEGATIVE_NUMBER

    def error(self, message):
        from .._units import BAD_VALUES

        text = f"{message} (see '{self.prog} --help')"
        if _BAD_VALUE.match(message) or any(message.endswith(f": {m}") for m in BAD_VALUES):
            raise CommandError(text)
        raise UsageError(text)


# -- segjax paper -----------------------------------------------------------------------------
def run_paper(args):
    from .paper import interrupted_run, next_free_directory, reproduce_paper

    requested = out_folder(args.out)
    target = requested if args.overwrite else next_free_directory(requested)
    earlier = "an interrupted earlier run" if interrupted_run(requested) else "an earlier run"
    if target != requested:
        note(f"{requested}/ holds {earlier}; writing to {target}/ instead "
             "(pass --overwrite to replace the earlier run)")
    elif args.overwrite and interrupted_run(requested):
        note(f"{requested}/ holds an interrupted earlier run; replacing it")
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
                            "file, 2 malformed command line. Warm start: compiled programs "
                            f"are kept in {default_cache_dir()} ({CACHE_DIR_ENV} picks "
                            "another folder) and reused by the next run; --no-cache or "
                            f"{CACHE_SWITCH_ENV}=0 turns this off (results are the same).")
    parser.add_argument("--version", action="version", version=f"segjax {__version__}")
    parser.add_argument("--traceback", action="store_true",
                        help="show the Python traceback of an unexpected error")
    parser.add_argument("--no-cache", action="store_true",
                        help="do not read or write the compilation cache (a cold start)")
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


_INTERRUPTED = "segjax: interrupted (files already complete are kept; none is left partial)"


def _exit_promptly_on_ctrl_c(grace=1.0):
    """From the shell, Ctrl-C ends the process within ``grace`` seconds, also while the main
    thread is inside a compilation or a compiled computation (where Python cannot raise
    KeyboardInterrupt until it returns): the signal's wake-up byte reaches a watcher thread at
    once; the main thread gets ``grace`` to unwind (its writes remove their temporary files),
    then the watcher removes what is left and exits with 130."""
    import signal
    import threading

    from .._atomic import remove_temporaries

    if threading.current_thread() is not threading.main_thread():
        return
    read, write = os.pipe()
    os.set_blocking(write, False)
    try:
        signal.set_wakeup_fd(write)
    except ValueError:
        return

    def watch():
        while True:
            received = os.read(read, 1)
            if received and received[0] == signal.SIGINT:
                time.sleep(grace)
                remove_temporaries()
                print(_INTERRUPTED, file=sys.stderr, flush=True)
                os._exit(130)

    threading.Thread(target=watch, name="segjax-ctrl-c", daemon=True).start()


def _name_the_option(message: str, args) -> str:
    """A library error about a parameter the user gave as an option ("tolerance must be in
    (0, 1); got 0.0") names the option: "--tolerance: tolerance must be …"."""
    name = message.split(" ", 1)[0]
    dest, option = LIBRARY_NAMES.get(name, (name, f"--{name.replace('_', '-')}"))
    given = vars(args).get(dest)
    if given is None or given is False or not message.startswith(f"{name} must "):
        return message
    return f"{option}: {message}"


LIBRARY_NAMES = {"alpha_deg": ("alpha", "--alpha"), "f": ("solid_fraction", "--solid-fraction"),
                 "T": ("gap", "--gap"), "W": ("width", "--width"), "rho": ("rho", "--rho"),
                 "m_dot": ("m_dot", "--m-dot")}
"""Library parameter names whose option has another name: (the argparse dest, the option)."""


def main(argv=None) -> int:
    """Entry point of the ``segjax`` command; returns the exit code."""
    import tomllib

    if argv is None:  # the command itself, not a call from Python
        _exit_promptly_on_ctrl_c()

    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            raise UsageError("no command given; choose one of paper, solve, phase, fit, bench "
                             "(see 'segjax --help')")
    except UsageError as error:
        print(f"segjax: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_USAGE
    except CommandError as error:
        print(f"segjax: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_INVALID
    except SystemExit as exit_:  # --help and --version
        return exit_.code if isinstance(exit_.code, int) else EXIT_OK
    if os.environ.get("SEGJAX_CPU_DEFAULTS", "1") != "0" and not _backends_initialized():
        configure_cpu()  # all cores and the faster CPU code generation (segjax._cpu)
    if not args.no_cache:
        enable_compilation_cache()  # a warm start from the second run on (segjax._cache)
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
            message = _name_the_option(_one_line(error), args)
        print(f"segjax: error: {message}", file=sys.stderr)
        return EXIT_INVALID
    except MemoryError as error:
        print(f"segjax: error: out of memory ({_one_line(error)}); ask for fewer points or a "
              "smaller grid", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        # Every write is atomic (segjax._atomic): the temporary files are gone by now, and no
        # final file was touched. A compiled computation may still run in the background:
        # from the shell (argv None), leave at once instead of waiting for it at exit.
        print(_INTERRUPTED, file=sys.stderr, flush=True)
        if argv is None:
            sys.stdout.flush()
            os._exit(130)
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
