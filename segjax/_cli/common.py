"""What the subcommands of ``segjax`` share: errors, exit codes, grid and constants options.

The subcommand modules (``solve``, ``phase``, ``fit``, ``bench``, ``paper``) and the
entry point (``segjax._cli.main``) import from here; nothing here computes.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from .._units import UnitError, finite_float, integer, number, parse_integer, parse_number

EXIT_OK, EXIT_INVALID, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """A malformed command line (exit code 2)."""


class CommandError(Exception):
    """A well-formed command that cannot be carried out (exit code 1)."""


def note(line):
    """A progress or status line on stderr (stdout carries the results)."""
    print(f"segjax: {line}", file=sys.stderr, flush=True)


def add_grid_options(parser):
    group = parser.add_argument_group("discretisation")
    group.add_argument("--num-x", type=integer, metavar="N",
                       help="x steps (default: the preset's; without one Grid()'s, 96)")
    group.add_argument("--num-z", type=integer, metavar="N",
                       help="z intervals (default: the preset's; without one Grid()'s, 48)")
    presets = group.add_mutually_exclusive_group()
    presets.add_argument("--accurate", action="store_true", help="use Grid.accurate()")
    presets.add_argument("--stiff", action="store_true",
                         help="use Grid.stiff(): strong segregation (Λ·Pe up to 1e6), front "
                              "stations and moving z nodes, ≈ 35–140× the default's cost")
    group.add_argument("--dtype", choices=("float64", "float32"), default=None,
                       help="floating-point precision of the solve (default float64, or a "
                            "scene's [grid] dtype)")
    group.add_argument("--no-safeguard", action="store_true",
                       help="no backward-Euler retry of ringing Crank–Nicolson steps (compiles "
                            "faster; only for smooth cases, e.g. the paper's physical range)")
    group.add_argument("--grid", action="append", metavar="FIELD=VALUE", dest="grid_fields",
                       help="any other field of segjax.Grid, after the preset: e.g. --grid "
                            "scheme=backward_euler --grid grading=front (repeat the option for "
                            "several; the fields and their values are Grid's)")


def grid_options_given(args) -> bool:
    """Whether any option of :func:`add_grid_options` was given."""
    return (args.num_x is not None or args.num_z is not None or args.accurate or args.stiff
            or args.dtype is not None or args.no_safeguard or bool(args.grid_fields))


def add_refine_options(parser):
    """``--refine`` and its ``--tolerance`` (see :func:`refine_tolerance`)."""
    parser.add_argument("--refine", action="store_true",
                        help="where the grid does not resolve I_d, re-solve on finer grids "
                             "(512 x 64, Grid.stiff(), 2048 x 256, 4096 x 512; float64 with the "
                             "safeguard, whatever --dtype, --no-safeguard or --grid give the "
                             "first grid) until the "
                             "estimated I_d error is within --tolerance (solve --png: and "
                             "the deposit's L1 error within 2e-3); measured about 75 ms "
                             "per refined point on one core of a 2-core CPU, and a first run "
                             "up to about 70 s longer (compilation)")
    parser.add_argument("--tolerance", type=number,
                        help="the I_d error that --refine aims for, in (0, 1) (default 1e-3; "
                             "the estimate was measured as a bound at 1e-3 and 3e-4)")


def ladder_note(args, grid):
    """With ``--refine``: a line naming what was asked of the first grid that the refinement's
    ladder (``segjax._refine.default_ladder``: Grid.stiff()'s fields, float64, the safeguard)
    does not take — dtype, safeguard, and ``--grid`` or scene fields — or None where nothing
    was. The refined points are solved on the ladder, so those settings do not reach them."""
    if not args.refine:
        return None
    from .._refine import default_ladder

    rung = default_ladder()[0]
    asked = {"dtype", "safeguard"} | set(getattr(args, "scene_grid", None) or {})
    asked |= {grid_field(text)[0] for text in getattr(args, "grid_fields", None) or ()}
    differ = [f"{field}={getattr(grid, field)}" for field in sorted(asked)
              if getattr(grid, field) != getattr(rung, field)]
    if not differ:
        return None
    verb = "applies" if len(differ) == 1 else "apply"
    return (f"{', '.join(differ)} {verb} to the first grid only: --refine re-solves the "
            "points it does not resolve on its own ladder of grids (Grid.stiff()'s fields, "
            f"{rung.dtype}, safeguard={rung.safeguard})")


def refine_tolerance(args) -> float:
    """The tolerance of ``--refine`` (1e-3 unless given); ``--tolerance`` alone is a usage
    error."""
    if args.tolerance is not None and not args.refine:
        raise UsageError("--tolerance is the target of --refine; give --refine too")
    return 1e-3 if args.tolerance is None else args.tolerance


def out_folder(value) -> Path:
    """The folder of an ``--out`` option; an empty name (the current folder, silently) is
    refused."""
    if not str(value).strip():
        raise CommandError("--out must name a folder; got an empty name")
    return Path(value)


GRID_FIELDS_WITH_OPTIONS = {"num_x": "--num-x", "num_z": "--num-z", "dtype": "--dtype",
                            "safeguard": "--no-safeguard"}
"""Fields of ``segjax.Grid`` that have an option of their own (``--grid`` refuses them)."""


def grid_field_types() -> dict[str, str]:
    """The fields of ``segjax.Grid`` that ``--grid`` and a scene's [grid] table take, with the
    type of each as written in Grid's annotations (``"int"``, ``"float | None"``, …)."""
    import segjax

    return {f.name: str(f.type) for f in dataclasses.fields(segjax.Grid)
            if f.name not in GRID_FIELDS_WITH_OPTIONS}


def grid_value(field, value, label):
    """The value of the Grid field ``field`` read by its type from ``value``: text (a whole
    number, a number or ``none``, ``true``/``false``, or a name, which Grid itself checks) or,
    from a TOML file, a number or a boolean. ``label`` begins the message of a refusal
    (``"--grid"``, ``"scene.toml [grid]:"``)."""
    kind = grid_field_types()[field]
    try:
        if isinstance(value, str):
            text = value.strip()
            if kind.endswith("| None") and text.lower() == "none":
                return None
            if kind.startswith("int"):
                return parse_integer(text)
            if kind.startswith("float"):
                return parse_number(text)
            if kind == "bool":
                if text.lower() not in ("true", "false"):
                    raise UnitError(f"expected true or false; got {value!r}")
                return text.lower() == "true"
            return text
        # A TOML value: its own type, where it is the field's.
        if kind == "bool" and isinstance(value, bool):
            return value
        if kind.startswith("int") and isinstance(value, int) and not isinstance(value, bool):
            return value
        if (kind.startswith("float") and isinstance(value, (int, float))
                and not isinstance(value, bool)):
            return finite_float(value)
        wanted = ("true or false" if kind == "bool" else "a whole number" if kind.startswith(
            "int") else "a number" if kind.startswith("float") else "a name (a string)")
        if kind.endswith("| None"):
            wanted += " or 'none'"
        raise UnitError(f"expected {wanted}; got {value!r}")
    except UnitError as error:
        raise CommandError(f"{label} {field}: {error}") from None


def grid_field(text) -> tuple[str, object]:
    """One ``--grid FIELD=VALUE``: the field of ``segjax.Grid`` and its value, parsed by the
    field's type (:func:`grid_value`). A malformed option (no '=', an unknown field) is a
    UsageError (exit 2); a value the field does not take is a CommandError (exit 1), as for
    every other option's value."""
    field, sep, value = str(text).partition("=")
    field = field.strip()
    types = grid_field_types()
    if not sep or not field:
        raise UsageError(f"--grid takes FIELD=VALUE (e.g. scheme=backward_euler); got {text!r}")
    if field in GRID_FIELDS_WITH_OPTIONS:
        raise UsageError(f"--grid {field}=...: use {GRID_FIELDS_WITH_OPTIONS[field]}")
    if field not in types:
        known = ", ".join(sorted(types))
        raise UsageError(f"--grid: unknown field {field!r} of segjax.Grid (known: {known})")
    return field, grid_value(field, value, "--grid")


def grid_from(args):
    """The ``segjax.Grid`` of the discretisation options: the preset (``--stiff``,
    ``--accurate``, or ``Grid()``), then the sizes, dtype and safeguard, then the Grid fields
    of a scene's [grid] table (``args.scene_grid``, where the command has scenes), then
    ``--grid`` fields (the command line wins over the scene). Grid's own ValueError where it
    refuses the combination (a CommandError naming ``--grid FIELD``, or the scene's table and
    the field, where its message is about a field given so)."""
    import segjax

    if getattr(args, "stiff", False):
        base = segjax.Grid.stiff()
    else:
        base = segjax.Grid.accurate() if args.accurate else segjax.Grid()
    fields, labels = {}, {}
    for field, (value, label) in (getattr(args, "scene_grid", None) or {}).items():
        fields[field], labels[field] = value, label
    given = set()
    for text in getattr(args, "grid_fields", None) or ():
        field, value = grid_field(text)
        if field in given:
            raise UsageError(f"--grid {field} is given twice ({fields[field]!r} and {value!r})")
        given.add(field)
        fields[field], labels[field] = value, "--grid"
    try:
        return dataclasses.replace(
            base,
            num_x=base.num_x if args.num_x is None else args.num_x,
            num_z=base.num_z if args.num_z is None else args.num_z,
            dtype=args.dtype or "float64",
            safeguard=not args.no_safeguard,
            **fields,
        )
    except ValueError as error:
        # Grid's message begins with the field it is about: one given with --grid (or in a
        # scene) is named so here; the others (num_x, …) are named by their options in
        # segjax._cli.main.
        field = str(error).split(" ", 1)[0]
        if field in fields:
            raise CommandError(f"{labels[field]} {field}: {error}") from None
        raise


def add_constants_option(parser, help=None):
    parser.add_argument(
        "--constants", metavar="SPEC",
        help=help or "scaling constants: 'C_S=0.3,beta_D=1.4' (others keep the paper's values) "
                     "or a JSON file with those keys (top level, or under 'constants' with "
                     "values or {'value': ...} entries as in a fit report)",
    )


FIT_REPORT_MARKS = {"fit", "observation_sets", "identifiability"}
"""Keys that make a JSON file a fit report (``segjax.fitting``): its other keys are the
report's, and only its 'constants' are read."""
FIT_ENTRY_KEYS = {"value", "standard_error", "fixed", "paper"}


def load_json(path, what):
    """JSON from ``path``; duplicate keys and invalid JSON are errors naming the file."""

    def no_duplicates(pairs):
        keys = [key for key, _ in pairs]
        for key in keys:
            if keys.count(key) > 1:
                raise CommandError(f"{what}: {path}: the key {key!r} appears twice")
        return dict(pairs)

    try:
        return json.loads(Path(path).read_text(encoding="utf-8"), object_pairs_hook=no_duplicates)
    except UnicodeDecodeError:
        raise CommandError(f"{what}: {path}: not a UTF-8 text file") from None
    except OSError as error:  # a missing file was "nofile.json: No such file", unnamed
        raise CommandError(f"{what}: {path}: {error.strerror or error}") from None
    except json.JSONDecodeError as error:
        raise CommandError(f"{what}: {path}: not valid JSON ({error})") from None


def constants_from(spec):
    """``ScalingConstants`` from a --constants SPEC (NAME=VALUE list or JSON file).

    Every key is checked: a name that is not a constant (``"C_s"`` for ``"C_S"``) is an error
    naming it and the known ones, never dropped for the paper's value.
    """
    import segjax

    from .._units import UnitError, parse_number

    if spec is None:
        return segjax.PAPER_CONSTANTS
    known = ", ".join(segjax.CONSTANT_NAMES)
    if not str(spec).strip(" ,"):  # "" read as the current folder, "," as no change at all
        raise CommandError(f"--constants {spec!r} gives no constant: NAME=VALUE pairs "
                           f"({known}) or a JSON file")
    path = Path(spec)
    if path.is_dir():
        raise CommandError(f"--constants: {spec} is a folder (give NAME=VALUE pairs or a JSON "
                           "file)")
    if path.suffix.lower() == ".json" or path.is_file():
        data = load_json(path, "--constants")
        if not isinstance(data, dict):
            raise CommandError(f"--constants: {spec}: expected an object of constants")
        report = "constants" in data and bool(FIT_REPORT_MARKS & set(data))
        if "constants" in data:  # a fit report, or {"constants": {...}}
            unknown = [] if report else sorted(set(data) - {"constants"})
            data = data["constants"]
            if not isinstance(data, dict):
                raise CommandError(f"--constants: {spec}: 'constants' must be an object")
            if unknown:
                raise CommandError(f"--constants: {spec}: unknown key {unknown[0]!r} beside "
                                   "'constants' (a fit report's keys, or 'constants' alone)")
        items = {}
        for name, value in data.items():
            if isinstance(value, dict):  # a fit report's entry {"value": ..., ...}
                extra = [] if report else sorted(set(value) - FIT_ENTRY_KEYS)
                if "value" not in value or extra:
                    raise CommandError(f"--constants: {spec}: {name}: an entry needs 'value' "
                                       f"(and may hold {', '.join(sorted(FIT_ENTRY_KEYS))}); "
                                       f"got keys {sorted(value)}")
                value = value["value"]
            items[name] = value
        if not items:
            raise CommandError(f"--constants: {spec}: no constants ({known}) found")
    else:
        items = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            name, equals, value = part.partition("=")
            if not equals:
                raise CommandError(f"--constants: {part!r} is not NAME=VALUE")
            if name.strip() in items:
                raise CommandError(f"--constants: {name.strip()} is given twice")
            items[name.strip()] = value
    values = {}
    for name, value in items.items():
        if name not in segjax.CONSTANT_NAMES:
            raise CommandError(f"--constants: unknown constant {name!r} (known: {known})")
        try:
            values[name] = parse_number(value)
        except UnitError:
            raise CommandError(f"--constants: {name} = {value!r} is not a number") from None
        if not values[name] > 0:
            raise CommandError(f"--constants: {name} must be a finite number > 0; "
                               f"got {values[name]!r}")
    return segjax.PAPER_CONSTANTS._replace(**values)


def check_output(path, overwrite, *, formats=None, default_suffix=None, option="output"):
    """The path that will really be written for ``path`` (suffix included), checked before
    any work: refused if it exists (without ``overwrite``), is a folder or a device, has no
    folder, or is not one of ``formats`` (``segjax._atomic.output_path``)."""
    from .._atomic import check_free, output_path

    path = output_path(path, formats=formats, default_suffix=default_suffix, option=option)
    check_free([path], overwrite)
    return path
