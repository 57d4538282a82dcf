"""What the subcommands of ``segjax`` share: errors, exit codes, grid and constants options.

The subcommand modules (``solve``, ``phase``, ``fit``, ``bench``, ``paper``) and the
entry point (``segjax._cli.main``) import from here; nothing here computes.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

EXIT_OK, EXIT_INVALID, EXIT_USAGE = 0, 1, 2
INVERSE_E = math.exp(-1.0)
"""I_d = 1/e, the paper's boundary between mixed and segregated heaps."""


class UsageError(Exception):
    """A malformed command line (exit code 2)."""


class CommandError(Exception):
    """A well-formed command that cannot be carried out (exit code 1)."""


def note(line):
    """A progress or status line on stderr (stdout carries the results)."""
    print(f"segjax: {line}", file=sys.stderr, flush=True)


def add_grid_options(parser):
    group = parser.add_argument_group("discretisation")
    group.add_argument("--num-x", type=int, metavar="N", help="x steps (default: Grid())")
    group.add_argument("--num-z", type=int, metavar="N", help="z intervals (default: Grid())")
    group.add_argument("--accurate", action="store_true", help="use Grid.accurate()")
    group.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    group.add_argument("--no-safeguard", action="store_true",
                       help="no backward-Euler retry of ringing Crank–Nicolson steps (compiles "
                            "faster; only for smooth cases, e.g. the paper's physical range)")


def grid_from(args):
    """The ``segjax.Grid`` of the discretisation options."""
    import segjax

    base = segjax.Grid.accurate() if args.accurate else segjax.Grid()
    return segjax.Grid(
        num_x=base.num_x if args.num_x is None else args.num_x,
        num_z=base.num_z if args.num_z is None else args.num_z,
        dtype=args.dtype,
        safeguard=not args.no_safeguard,
    )


def add_constants_option(parser, help=None):
    parser.add_argument(
        "--constants", metavar="SPEC",
        help=help or "scaling constants: 'C_S=0.3,beta_D=1.4' (others keep the paper's values) "
                     "or a JSON file with those keys (top level, or under 'constants' with "
                     "values or {'value': ...} entries as in a fit report)",
    )


def constants_from(spec):
    """``ScalingConstants`` from a --constants SPEC (NAME=VALUE list or JSON file)."""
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
        items = {k: (v.get("value") if isinstance(v, dict) else v)  # a fit report's entry
                 for k, v in data.items() if k in segjax.CONSTANT_NAMES}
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


def check_output(path, overwrite):
    """``path`` as a Path, refused if it exists (without ``overwrite``) or has no folder."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise CommandError(f"{path} exists; pass --overwrite to replace it")
    if not path.parent.is_dir():
        raise CommandError(f"folder {path.parent} does not exist (for {path})")
    return path
