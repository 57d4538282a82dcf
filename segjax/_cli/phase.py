"""``segjax phase``: an I_d map over two parameters, or its I_d = level contours.

From options or from a TOML scene file (options override the file)::

    segjax phase --x v_r:0.1:100:24 --y L:0.1:30:16 --d-s 1 --d-l 2 --level 0.3679 --png m.png
    segjax phase scene.toml

An axis is ``NAME:MIN:MAX[:NUM[:log|lin]]`` with NAME one of v_r (mm/s), q (m²/s), m_dot (g/s),
L (m), d_s, d_l, d_mean (mm), R, or the pair lam, pe; MIN and MAX are in the unit shown, or
carry their own (``v_r:0.1mm/s:0.1m/s``). Positive axes are log-spaced unless ``lin``. The map
is ``segjax._phase.phase_map``; contours are refined by root finds on the solver
(``segjax._contour.intensity_contour``), not read off the map.

A scene file holds the same in tables (every key optional except the axes)::

    [x]                          [fixed]                 [contour]
    name = "v_r"                 d_s = 1        # mm     levels = [0.3679]
    min = 0.1                    d_l = "2 mm"            along = "x"
    max = 100                    alpha = 24
    num = 24                                             [output]
    scale = "log"                [grid]                  png = "map.png"
    [y] ...                      num_x = 48              csv = "map.csv"
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np

from .._intensity import possible_intensity
from .._table import TABLE_TOLERANCE, in_table_domain
from .._units import UnitError, finite_float, number, parse_integer, parse_quantity, quantity
from .common import (
    CommandError,
    UsageError,
    add_constants_option,
    add_grid_options,
    add_refine_options,
    check_output,
    constants_from,
    grid_field_types,
    grid_from,
    grid_value,
    ladder_note,
    note,
    refine_tolerance,
)

AXIS_UNITS = {
    "v_r": ("velocity", "mm/s", 1e-3), "q": ("flow rate", "m^2/s", 1.0),
    "m_dot": ("mass rate", "g/s", 1e-3), "L": ("length", "m", 1.0),
    "d_s": ("length", "mm", 1e-3), "d_l": ("length", "mm", 1e-3),
    "d_mean": ("length", "mm", 1e-3), "R": ("number", "", 1.0),
    "lam": ("number", "", 1.0), "pe": ("number", "", 1.0),
}
"""Axis name → (kind of quantity, unit on the command line, that unit in SI)."""

FIXED = {  # scene key / option dest → (phase_map keyword, kind, unit)
    "d_s": ("d_s", "length", "mm"), "d_l": ("d_l", "length", "mm"),
    "d_mean": ("d_mean", "length", "mm"), "R": ("R", "number", ""),
    "v_r": ("v_r", "velocity", "mm/s"), "q": ("q", "flow rate", "m^2/s"),
    "m_dot": ("m_dot", "mass rate", "g/s"), "L": ("L", "length", "m"),
    "alpha": ("alpha_deg", "angle", "deg"), "rho": ("rho", "density", "kg/m^3"),
    "solid_fraction": ("f", "number", ""), "gap": ("T", "length", "mm"),
    "width": ("W", "length", "m"),
}
DEFAULT_NUM = 24
SCENE_TABLES = {"x", "y", "fixed", "contour", "output", "grid", "c0", "constants"}
SCENE_KEYS = {  # the keys each table of a scene may hold
    "x": {"name", "min", "max", "num", "scale"}, "y": {"name", "min", "max", "num", "scale"},
    "contour": {"levels", "along"}, "output": {"png", "csv"},
    "grid": {"num_x", "num_z", "dtype", "accurate", "stiff", "safeguard", "refine",
             "tolerance", "table"},
}


_SCENE_EXAMPLE = """\
  [x]
  name = "v_r"
  min = 0.1                  # mm/s
  max = "0.1 m/s"
  num = 24
  scale = "log"
  [y]
  name = "L"
  min = 0.1
  max = 30
  [fixed]
  d_s = 1                    # mm
  d_l = "2 mm"
  alpha = 24
  [contour]
  levels = [0.3679, 0.2]
  along = "x"
  [grid]
  num_x = 96
  num_z = 48                 # also: accurate, stiff, safeguard, refine, tolerance, table,
                             # and the fields of --grid (grading = "front", ...)
  [output]                   # names relative to the folder the command runs in,
  png = "fig9.png"           # as those of --png and --csv (not to the scene file's)
  csv = "fig9.csv"
"""


def add_phase_parser(commands):
    import argparse

    phase = commands.add_parser(
        "phase", help="an I_d map over two parameters, or its I_d = level contours",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="An I_d map over two parameters, or the contours I_d = level refined by\n"
                    "root finds on the solver, from options or a TOML scene file (options\n"
                    "override the file). An axis is NAME:MIN:MAX[:NUM[:log|lin]], NAME one of\n"
                    "v_r (mm/s), q (m²/s), m_dot (g/s), L (m), d_s, d_l, d_mean (mm), R, or the\n"
                    "pair lam, pe; MIN and MAX may carry their own unit (v_r:0.1mm/s:0.1m/s).\n"
                    "The parameters not on an axis are fixed with the options below.",
        epilog="examples:\n"
               "  segjax phase --x v_r:0.1:100 --y L:0.1:30 --d-s 1 --d-l 2 --level 0.3679 \\\n"
               "               --png fig9.png\n"
               "  segjax phase --x lam:0.05:5:32 --y pe:1:200:32 --csv map.csv\n"
               "  segjax phase scene.toml\n\n"
               "a scene file (numbers in the units above, or strings with a unit):\n"
               + _SCENE_EXAMPLE)
    phase.add_argument("scene", nargs="?", help="TOML scene file (options override it)")
    phase.add_argument("--x", metavar="NAME:MIN:MAX[:NUM[:SCALE]]", help="horizontal axis")
    phase.add_argument("--y", metavar="NAME:MIN:MAX[:NUM[:SCALE]]", help="vertical axis")
    fixed = phase.add_argument_group("fixed parameters (physical units; a value may carry its "
                                     "own)")
    for dest, (_, kind, unit) in FIXED.items():
        flag = "--" + dest.replace("_", "-")
        metavar = unit.upper().replace("^", "") or "X"
        fixed.add_argument(flag, dest=dest, type=quantity(kind, unit, positive=dest != "alpha"),
                           metavar=metavar, help=f"{dest}{', ' + unit if unit else ''}")
    phase.add_argument("--c0", type=number, help="feed fraction of small particles (0.5)")
    phase.add_argument("--level", type=number, action="append", metavar="I_D",
                       help="draw the contour I_d = I_D, refined by root finds (repeatable; "
                            "1/e = 0.3679 separates mixed from segregated)")
    phase.add_argument("--along", choices=("x", "y"), help="axis the root finds move along (x)")
    add_constants_option(phase)
    add_grid_options(phase)
    add_refine_options(phase)
    phase.add_argument("--table", action="store_true",
                       help="read I_d off the tabulated intensity where (lam, pe, c0) lie in "
                            "its domain (lam 1e-2 … 1e2, pe 1 … 1e3, c0 0.1 … 0.9: within 1e-3 "
                            "of converged I_d there) and solve only the other points")
    phase.add_argument("--png", metavar="FILE",
                       help="write the map (and contours) as PNG; the points that are not "
                            "resolved are hatched")
    phase.add_argument("--csv", metavar="FILE", help="write the map, or the contour points, "
                                                     "as CSV (SI units)")
    phase.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    phase.add_argument("--no-progress", action="store_true", help="no progress bar")
    phase.set_defaults(handler=run_phase)


# -- reading the scene ------------------------------------------------------------------------
def _scene(path):
    import tomllib

    try:
        with open(path, "rb") as file:
            raw = file.read()
        # A byte-order mark (editors on Windows write one) is not TOML, but no content either.
        scene = tomllib.loads(raw.removeprefix(b"\xef\xbb\xbf").decode("utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise CommandError(f"{path}: not valid TOML: {error}") from None
    except UnicodeDecodeError:
        raise CommandError(f"{path}: not a UTF-8 text file (a TOML scene is text)") from None
    unknown = sorted(set(scene) - SCENE_TABLES)
    if unknown:
        raise CommandError(f"{path}: unknown entry {unknown[0]!r} (known: "
                           f"{', '.join(sorted(SCENE_TABLES))})")
    for table, known in SCENE_KEYS.items():
        if table not in scene:
            continue
        if not isinstance(scene[table], dict):
            raise CommandError(f"{path}: [{table}] must be a table ([{table}] then key = "
                               "value lines)")
        if table == "grid":  # and every other field of segjax.Grid
            known = known | set(grid_field_types())
        unknown = sorted(set(scene[table]) - known)
        if unknown:
            raise CommandError(f"{path} [{table}]: unknown key {unknown[0]!r} (known: "
                               f"{', '.join(sorted(known))})")
    for table in ("fixed", "constants"):
        if table in scene and not isinstance(scene[table], dict):
            raise CommandError(f"{path}: [{table}] must be a table of NAME = value")
    return scene


def _value(where, key, value, kind, unit):
    """A scene value (a number in ``unit`` or a string with its own unit) in SI."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise CommandError(f"{where}: {key} must be a number or a string with a unit; "
                           f"got {value!r}")
    try:
        return parse_quantity(str(value), kind, unit)
    except ValueError as error:
        raise CommandError(f"{where}: {key}: {error}") from None


def _axis_from_text(text):
    parts = text.split(":")
    if len(parts) < 3 or len(parts) > 5:
        raise CommandError(f"axis {text!r} is not NAME:MIN:MAX[:NUM[:log|lin]]")
    spec = {"name": parts[0], "min": parts[1], "max": parts[2]}
    if len(parts) > 3:
        spec["num"] = parts[3]
    if len(parts) > 4:
        spec["scale"] = parts[4]
    return spec


def _axis(spec, where):
    """(name, (min, max, num, scale) in SI) of an axis spec {name, min, max, num, scale}."""
    if not isinstance(spec, dict):
        raise CommandError(f"{where}: expected a table with name, min, max")
    unknown = sorted(set(spec) - {"name", "min", "max", "num", "scale"})
    if unknown:
        raise CommandError(f"{where}: unknown key {unknown[0]!r} (known: name, min, max, num, "
                           "scale)")
    name = spec.get("name")
    if name not in AXIS_UNITS:
        raise CommandError(f"{where}: axis name must be one of {', '.join(AXIS_UNITS)}; "
                           f"got {name!r}")
    kind, unit, _ = AXIS_UNITS[name]
    for key in ("min", "max"):
        if key not in spec:
            raise CommandError(f"{where}: axis {name} needs {key}")
    low = _value(where, "min", spec["min"], kind, unit)
    high = _value(where, "max", spec["max"], kind, unit)
    try:
        num = parse_integer(spec.get("num", DEFAULT_NUM))
    except UnitError:
        raise CommandError(f"{where}: num must be an integer >= 2; got {spec['num']!r}") from None
    if num < 2:
        raise CommandError(f"{where}: num must be an integer >= 2; got {num}")
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise CommandError(f"{where}: axis {name} needs min < max; got {spec['min']!r}, "
                           f"{spec['max']!r}")
    scale = spec.get("scale", "log" if low > 0 else "lin")
    if scale not in ("log", "lin"):
        raise CommandError(f"{where}: scale must be 'log' or 'lin'; got {scale!r}")
    if scale == "log" and low <= 0:
        raise CommandError(f"{where}: a log axis needs min > 0; got {spec['min']!r}")
    return name, (low, high, num, scale)


def _axis_values(low, high, num, scale):
    return np.geomspace(low, high, num) if scale == "log" else np.linspace(low, high, num)


def _settings(args):
    """Axes, fixed parameters, levels, grid options and outputs from the scene and options."""
    scene = _scene(args.scene) if args.scene else {}
    where = str(args.scene) if args.scene else "options"
    axes = []
    for key in ("x", "y"):
        text = getattr(args, key)
        if text is not None:
            axes.append(_axis(_axis_from_text(text), f"--{key}"))
        elif key in scene:
            axes.append(_axis(scene[key], f"{where} [{key}]"))
        else:
            raise UsageError(f"the {key} axis is missing: give --{key} NAME:MIN:MAX or a scene "
                             f"file with a [{key}] table")
    fixed = {}
    table = scene.get("fixed", {})
    for key, value in table.items():
        if key not in FIXED:
            raise CommandError(f"{where} [fixed]: unknown parameter {key!r} (known: "
                             f"{', '.join(FIXED)})")
        keyword, kind, unit = FIXED[key]
        fixed[keyword] = _value(f"{where} [fixed]", key, value, kind, unit)
    for dest, (keyword, _, _) in FIXED.items():
        if getattr(args, dest) is not None:
            fixed[keyword] = getattr(args, dest)
    contour = scene.get("contour", {})
    levels = args.level if args.level else contour.get("levels", [])
    if not isinstance(levels, list):
        levels = [levels]
    levels = [_scene_number(f"{where} [contour]", "levels", v) for v in levels]
    output = scene.get("output", {})
    for key in ("png", "csv"):
        if key in output and not isinstance(output[key], str):
            raise CommandError(f"{where} [output]: {key} must be a file name (a string); "
                               f"got {output[key]!r}")
        if output.get(key) == "":  # an empty name wrote nothing, without a word
            raise CommandError(f"{where} [output]: {key} is empty; give a file name or leave "
                               "the key out")
        if getattr(args, key) == "":
            raise CommandError(f"--{key} '' names no file; give a file name")
    _grid_from_scene(args, scene.get("grid", {}), f"{where} [grid]")
    c0 = args.c0 if args.c0 is not None else _scene_number(where, "c0", scene.get("c0", 0.5))
    if args.c0 is None and not 0.0 < c0 < 1.0:  # named by its file, as the scene's other keys
        raise CommandError(f"{where}: c0 must be in (0, 1); got {c0:g}")
    along = args.along or contour.get("along", "x")
    if along not in ("x", "y"):
        raise CommandError(f"{where} [contour]: along must be 'x' or 'y'; got {along!r}")
    return dict(
        axes=axes, fixed=fixed, levels=levels,
        along=along,
        png=args.png if args.png is not None else output.get("png"),
        csv=args.csv if args.csv is not None else output.get("csv"), c0=c0,
        constants=args.constants or _constants_text(scene.get("constants")),
    )


def _scene_number(where, key, value):
    try:
        return float(parse_quantity(value, "number"))
    except UnitError as error:
        raise CommandError(f"{where}: {key}: {error}") from None


def _grid_from_scene(args, table, where):
    """[grid] keys onto the grid options (an option given on the command line wins); the
    other fields of ``segjax.Grid`` (scheme, grading, …) go to ``args.scene_grid``, read by
    their types, for :func:`segjax._cli.common.grid_from`."""
    fields = grid_field_types()
    args.scene_grid = {key: (grid_value(key, value, f"{where}:"), f"{where}:")
                       for key, value in table.items()
                       if key in fields and key not in SCENE_KEYS["grid"]}
    for key in ("num_x", "num_z"):
        if key in table and getattr(args, key) is None:
            try:
                setattr(args, key, parse_integer(table[key]))
            except UnitError as error:
                raise CommandError(f"{where}: {key}: {error}") from None
    for key in ("accurate", "stiff", "safeguard", "refine", "table"):
        if key in table and not isinstance(table[key], bool):
            raise CommandError(f"{where}: {key} must be true or false; got {table[key]!r}")
    if table.get("accurate"):
        args.accurate = True
    if table.get("stiff"):
        args.stiff = True
    if args.accurate and args.stiff:
        raise CommandError(f"{where}: accurate and stiff do not go together (with the options "
                           "--accurate and --stiff)")
    if table.get("refine"):
        args.refine = True
    if table.get("table"):
        args.table = True
    if "tolerance" in table and args.tolerance is None:
        args.tolerance = _scene_number(where, "tolerance", table["tolerance"])
    if table.get("safeguard") is False:
        args.no_safeguard = True
    if "dtype" in table:
        if table["dtype"] not in ("float64", "float32"):
            raise CommandError(f"{where}: dtype must be 'float64' or 'float32'; got "
                               f"{table['dtype']!r}")
        if args.dtype is None:  # not given on the command line: the scene decides
            args.dtype = table["dtype"]


def _constants_text(table):
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ValueError("scene [constants] must be a table of NAME = value")
    for name, value in table.items():  # a number each: text was spliced into the spec
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CommandError(f"scene [constants]: {name} must be a number; got {value!r}")
    try:
        return ",".join(f"{k}={finite_float(v)!r}" for k, v in table.items()) or None
    except UnitError as error:
        raise CommandError(f"scene [constants]: {error}") from None


# -- running ----------------------------------------------------------------------------------
def run_phase(args):
    from .. import _contour, _phase
    from .._atomic import Staged, check_free
    from .._limits import check_map

    settings = _settings(args)
    if {name for name, _ in settings["axes"]} == {"lam", "pe"} and settings["constants"]:
        raise UsageError("--constants (or a scene's [constants]) has no effect on a (lam, pe) "
                         "map: the constants only turn control parameters into Λ and Pe")
    outputs = {  # the paths really written, checked before any work
        "png": settings["png"] and check_output(settings["png"], args.overwrite,
                                                formats=(".png",), default_suffix=".png",
                                                option="--png"),
        "csv": settings["csv"] and check_output(settings["csv"], args.overwrite,
                                                formats=(".csv",), default_suffix=".csv",
                                                option="--csv"),
    }
    written = [path for path in outputs.values() if path]
    if len(set(written)) < len(written):
        raise CommandError(f"--png and --csv name the same file {written[0]}")
    check_free(written, args.overwrite)
    (x_name, x_axis), (y_name, y_axis) = settings["axes"]
    grid = grid_from(args)
    tolerance = refine_tolerance(args)
    if args.table and args.refine and tolerance < TABLE_TOLERANCE:
        raise CommandError(f"--tolerance {tolerance:g} is below the {TABLE_TOLERANCE:g} the "
                           "tabulated intensity is measured to hold (--table): leave out "
                           "--table to refine every point")
    check_map(x_axis[2] * y_axis[2], _phase.DEFAULT_CHUNK_SIZE, grid.num_x, grid.num_z)
    if (line := ladder_note(args, grid)) is not None:
        note(line)
    x, y = _axis_values(*x_axis), _axis_values(*y_axis)
    constants = constants_from(settings["constants"])
    result = _phase.phase_map(x_name, x, y_name, y, **settings["fixed"], constants=constants,
                              c0=settings["c0"], grid=grid, progress=not args.no_progress,
                              refine=args.refine,
                              tolerance=tolerance, table=args.table)
    contours = [_contour.intensity_contour(result, level, along=settings["along"])
                for level in settings["levels"]]
    print(_summary(result, contours))
    empty = [c.level for c in contours if np.size(c.x) == 0]
    if outputs["csv"] and empty:  # the CSV holds contour points only: say what it lacks
        print(f"note: the contour(s) I_d = {', '.join(f'{v:g}' for v in empty)} cross no "
              f"point of the map; {outputs['csv']} holds the contour points only (leave out "
              "--level to write the map)", file=sys.stderr)
    # Both files are complete in temporary files before either is renamed into place.
    with Staged(args.overwrite) as stage:
        if outputs["csv"]:
            _write_csv(stage.path(outputs["csv"]), result, contours)
        if outputs["png"]:
            _write_png(stage.path(outputs["png"]), result, contours,
                       log=(x_axis[3] == "log", y_axis[3] == "log"))
        if written:
            stage.commit()
    for path in written:
        print(f"written: {path}")
    return 0


def _display(name, values):
    """Values of an axis in its command-line unit, and the label."""
    _, unit, factor = AXIS_UNITS[name]
    return np.asarray(values) / factor, (f"{name} ({unit})" if unit else name)


def _refinement_line(result) -> str:
    """What the refinement did: the points per grid, and how each refined point was accepted —
    by its estimate, or by its status on the grid that gave it (a point may carry an estimate
    above the tolerance there: the status, not the estimate, was what accepted it) — or not."""
    from .._refine import STATUS_TOLERANCE

    refined = result.level > 0
    tolerance = result.tolerance
    resolved = result.resolved
    with np.errstate(invalid="ignore"):
        by_estimate = refined & (result.error <= tolerance)
    by_status = refined & resolved & ~by_estimate
    missed = ~resolved

    def largest(where):
        return f"{np.nanmax(result.error[where]):.1e}" if where.any() else "–"

    ladder = " → ".join(f"{g.num_x} × {g.num_z}" for g in result.grids)
    counts = ", ".join(str(int(np.sum(result.level >= k)))
                       for k in range(1, len(result.grids) + 1))
    line = (f"refined: {int(refined.sum())} point(s) re-solved on {ladder} ({counts} per "
            f"grid) to an estimated I_d error ≤ {tolerance:g}; largest estimate where it "
            f"accepted the point {largest(by_estimate)}")
    if by_status.any():
        line += (f"; {int(by_status.sum())} point(s) accepted by their status on a finer grid "
                 f"(which was measured to bound {STATUS_TOLERANCE:g}), their estimates up to "
                 f"{largest(by_status)}")
    line += f"; {int(missed.sum())} point(s) did not reach the tolerance"
    if (missed & refined).any():
        line += f" (estimates up to {largest(missed & refined)})"
    return line


def _summary(result, contours) -> str:
    x, x_label = _display(result.x_name, result.x)
    y, y_label = _display(result.y_name, result.y)
    resolved = result.resolved
    possible = possible_intensity(result.intensity)
    values = result.intensity[possible]
    spread = f"{values.min():.4f} … {values.max():.4f}" if values.size else "no possible value"
    lines = [
        f"I_d over {x_label} {x[0]:.4g} … {x[-1]:.4g} ({x.size}) × {y_label} "
        f"{y[0]:.4g} … {y[-1]:.4g} ({y.size}): {spread}; resolved at {int(resolved.sum())} of "
        f"{resolved.size} points"
        + (f"; I_d NaN or outside [0, 1] at {int(np.sum(~possible))} (see the warning)"
           if not possible.all() else ""),
    ]
    unresolved = ~np.asarray(resolved, bool)
    if unresolved.any() and result.level is None and not result.setup.table:
        inside = int(np.sum(unresolved & in_table_domain(result.lam, result.pe,
                                                         result.setup.c0)))
        lines.append(f"unresolved at {int(unresolved.sum())} points (hatched in a --png "
                     "picture): --refine re-solves them on finer grids to --tolerance"
                     + ("; --table reads I_d off the table of converged solves (within "
                        f"{TABLE_TOLERANCE:g}) "
                        f"at the {inside} of them inside its domain" if inside else ""))
    if result.setup.table:
        tabulated = np.asarray(result.status.tabulated, bool)
        grid = result.setup.grid
        lines.append(f"off the table: {int(tabulated.sum())} of {tabulated.size} points (the "
                     "tabulated intensity, within 1e-3 of converged I_d); the others solved on "
                     f"{grid.num_x} × {grid.num_z}")
    if result.level is not None:
        lines.append(_refinement_line(result))
    for contour in contours:
        cx, _ = _display(contour.x_name, contour.x)
        cy, _ = _display(contour.y_name, contour.y)
        lines.append(f"I_d = {contour.level:.4g}: {cx.size} points "
                     f"({int(np.sum(contour.converged))} converged)")
        lines += [f"  {x_label} = {a:<10.5g} {y_label} = {b:<10.5g} I_d = {v:.6f}"
                  for a, b, v in zip(cx, cy, contour.intensity, strict=True)]
    return "\n".join(lines)


def _write_csv(path: Path, result, contours):
    def number(value):
        return repr(float(value))

    if contours:
        refined = contours[0].error is not None  # on a refined map: each point's estimate
        rows = ["level,x_name,x,y_name,y,intensity,resolved,converged"
                + (",error_estimate" if refined else "")]
        for c in contours:
            errors = c.error if refined else np.zeros(c.x.shape)
            rows += [f"{number(c.level)},{c.x_name},{number(a)},{c.y_name},{number(b)},"
                     f"{number(v)},{bool(r)},{bool(k)}" + (f",{number(e)}" if refined else "")
                     for a, b, v, r, k, e in zip(c.x, c.y, c.intensity, c.resolved,
                                                 c.converged, errors, strict=True)]
    else:
        refined = result.level is not None or result.setup.table
        # An axis that is Λ or Pe itself is named x_lam / y_pe, so that no two columns share
        # a name (the derived lam and pe columns follow, equal to it).
        axes = [f"{prefix}_{name}" if name in ("lam", "pe") else name
                for prefix, name in (("x", result.x_name), ("y", result.y_name))]
        rows = [f"{axes[0]},{axes[1]},lam,pe,intensity,resolved"
                + (",grid,error_estimate" if refined else "")]
        for j, b in enumerate(result.y):
            rows += [f"{number(a)},{number(b)},{number(result.lam[j, i])},"
                     f"{number(result.pe[j, i])},{number(result.intensity[j, i])},"
                     f"{bool(result.resolved[j, i])}"
                     + (f",{_grid_name(result, j, i)},{number(_error(result, j, i))}"
                        if refined else "")
                     for i, a in enumerate(result.x)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")


def _grid_name(result, j, i) -> str:
    """'NX x NZ' of the grid that gave the map's value at (j, i), or 'table' where it was read
    off the tabulated intensity."""
    if result.status.tabulated[j, i]:
        return "table"
    level = 0 if result.level is None else int(result.level[j, i])
    grid = result.setup.grid if level == 0 else result.grids[level - 1]
    return f"{grid.num_x}x{grid.num_z}"


def _error(result, j, i) -> float:
    """The refinement's I_d error estimate at (j, i); NaN where none was made."""
    return math.nan if result.error is None else float(result.error[j, i])


def _plain_log_formatter(**kwargs):
    """Log-axis tick labels as plain numbers (3, 20, 0.05) on the ticks matplotlib chooses to
    label, instead of "3 × 10⁰" labels that run into each other on a short axis."""
    import matplotlib.ticker

    class PlainLogFormatter(matplotlib.ticker.LogFormatter):
        def __call__(self, x, pos=None):
            return f"{x:g}" if super().__call__(x, pos) else ""

    return PlainLogFormatter(**kwargs)


CONTOUR_COLOURS = ("w", "r", "orange", "c", "m")
"""The contours' colours on a map picture, in the order of ``--level`` (repeated beyond five)."""


def map_figure(result, contours, log):
    """The map as a matplotlib Figure: I_d on cells centred on the map's points, the points
    that are not resolved hatched (and counted in the title), and the contours. ``log``:
    whether (x, y) are drawn on log scales (as the axes were given)."""
    from matplotlib import patheffects
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    from .._controls import axis_label
    from .._drawing import cell_edges
    from .._grid import Grid

    x, x_label = _display(result.x_name, result.x)
    y, y_label = _display(result.y_name, result.y)
    log_x, log_y = log
    x_edges, y_edges = cell_edges(x, log_x), cell_edges(y, log_y)
    figure = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = figure.subplots()
    mesh = ax.pcolormesh(x_edges, y_edges, result.intensity, shading="flat", cmap="viridis",
                         vmin=0, vmax=1)
    figure.colorbar(mesh, ax=ax, label="$I_d$")
    unresolved = np.argwhere(~np.asarray(result.resolved, bool))
    if unresolved.size:
        cells = [[(x_edges[i], y_edges[j]), (x_edges[i + 1], y_edges[j]),
                  (x_edges[i + 1], y_edges[j + 1]), (x_edges[i], y_edges[j + 1])]
                 for j, i in unresolved]
        ax.add_collection(PolyCollection(cells, facecolors="none", edgecolors="0.55",
                                         linewidths=0, hatch="//"))
        title = f"hatched: not resolved ({len(cells)} of {result.resolved.size} points)"
        if result.setup.table:
            title += f"; {int(np.sum(result.status.tabulated))} off the table"
        size = "medium"
        if result.level is None and result.setup.grid == Grid.stiff():
            title += ("\nGrid.stiff()'s status is conservative where Λ·Pe ≳ 100\n(measured "
                      "within ~1e-3 there); --refine estimates each point")
            size = "small"
        ax.set_title(title, fontsize=size)
    elif result.setup.table:
        read = int(np.sum(result.status.tabulated))
        ax.set_title(f"off the table of converged $I_d$: {read} of {result.resolved.size} "
                     "points; every point resolved", fontsize="medium")
    # Every contour is drawn (the colours repeat beyond the palette), each line with a dark
    # outline so that it stands out on any colour of the map, white on yellow too.
    outline = [patheffects.withStroke(linewidth=3.5, foreground="k")]
    for contour, color in zip(contours, itertools.cycle(CONTOUR_COLOURS)):
        cx, _ = _display(contour.x_name, contour.x)
        cy, _ = _display(contour.y_name, contour.y)
        if not cx.size:  # a level the map never crosses: said in the legend, nothing drawn
            ax.plot([], [], " ", label=f"$I_d$ = {contour.level:.3g}: not crossed")
            continue
        order = np.argsort(cy if result.x_name == contour.x_name else cx)
        ax.plot(cx[order], cy[order], "o-", ms=3, color=color, path_effects=outline,
                label=f"$I_d$ = {contour.level:.3g}")
        loose = ~np.asarray(contour.resolved, bool)
        if loose.any():  # contour points whose root find ended on an unresolved solve
            ax.plot(cx[loose], cy[loose], "x", ms=7, mew=1.5, color=color,
                    path_effects=outline, label=f"$I_d$ = {contour.level:.3g}: not resolved")
    for axis, on_log, edges, set_scale, set_limits in (
            (ax.xaxis, log_x, x_edges, ax.set_xscale, ax.set_xlim),
            (ax.yaxis, log_y, y_edges, ax.set_yscale, ax.set_ylim)):
        if on_log:
            set_scale("log")
            axis.set_major_formatter(_plain_log_formatter())
            axis.set_minor_formatter(_plain_log_formatter(labelOnlyBase=False))
        set_limits(edges[0], edges[-1])
    ax.set_xlabel(axis_label(result.x_name) if result.x_name in ("lam", "pe") else x_label)
    ax.set_ylabel(axis_label(result.y_name) if result.y_name in ("lam", "pe") else y_label)
    if contours:
        ax.legend(loc="best", fontsize=8)
    return figure


def _write_png(path: Path, result, contours, log):
    map_figure(result, contours, log).savefig(path, format="png", dpi=120)
