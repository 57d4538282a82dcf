"""Fit reports: a JSON record of a :class:`FitResult` and a PNG of data against model.

The JSON holds the constants with standard errors, χ², the Gauss–Newton eigen-analysis (which
directions the data determine, which they do not), correlations, the per-set residuals and the
optimiser's history; null stands for a value that does not exist (the standard error along an
undetermined direction, the correlation of a fixed constant). The PNG has one panel per
observation set: the data with their stated ±σ, the fitted model, and its ±1σ band from the
fit's covariance (delta method). Neither file is ever replaced without ``overwrite=True``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._atomic import Staged, check_free
from .._constants import CONSTANT_NAMES, PAPER_CONSTANTS
from .._json import json_safe
from .._validate import check_bool
from ._curves import model_with_uncertainty
from ._data import ObservationSet
from ._identifiability import describe_direction

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_UNITS = {  # plotting unit: (factor from SI, label)
    "deposit": (1.0, "c (deposit)"), "intensity": (1.0, "I_d"),
    "delta": (1e3, "δ [mm]"), "D": (1e6, "D [mm²/s]"), "S": (1e3, "|S| [mm]"),
    "d_s": (1e3, "d_s [mm]"), "d_l": (1e3, "d_l [mm]"), "L": (1.0, "L [m]"),
    "q": (1e3, "q [10⁻³ m²/s]"), "v_r": (1e3, "v_r [mm/s]"), "m_dot": (1e3, "ṁ [g/s]"),
}


REPORT_KEYS = ("constants", "determined", "grid_resolved", "chi2", "dof", "reduced_chi2", "loss",
               "fit", "identifiability", "log_constants", "observation_sets", "history",
               "intensity_with_uncertainty")
"""The entries of a fit report's JSON (the last with ``intensity_cases``): ``extra`` may not
replace them."""


def checked_extra(extra, reserved) -> dict:
    """``extra`` (more entries for a report's JSON) as a dict, checked before any work: a
    mapping with text keys, none of them one of ``reserved`` (the report's own, which it
    replaced), and values that JSON can hold (``object()`` failed after the model curves, and
    left the report folder made but empty)."""
    if extra is None:
        return {}
    if not isinstance(extra, Mapping):
        raise ValueError(f"extra must be a dict of more entries for the JSON record; got "
                         f"{extra!r}")
    keys = [key for key in extra if not isinstance(key, str)]
    if keys:
        raise ValueError(f"extra's keys must be strings; got {keys[0]!r}")
    clash = [key for key in extra if key in reserved]
    if clash:
        raise ValueError(f"extra would replace the report's own entries {clash}: give them "
                         "other names (the report's entries: " + ", ".join(reserved) + ")")
    for key, value in extra.items():
        try:
            json.dumps(json_safe(value), allow_nan=False)
        except (TypeError, ValueError, RecursionError) as error:
            raise ValueError(f"extra[{key!r}] cannot be written as JSON ({error}); give "
                             "numbers, strings, True/False/None, lists and dicts") from None
    return dict(extra)


def check_report_sets(fitted, sets, what: str = "fit") -> list:
    """``sets`` as a list, refused unless they are the observation sets named ``fitted`` (the
    fit's): a set left out raised a bare KeyError of its name."""
    if isinstance(sets, ObservationSet):
        sets = [sets]
    try:
        sets = list(sets)
    except TypeError:
        raise ValueError(f"sets must be the observation sets of the {what}; got "
                         f"{sets!r}") from None
    others = [s for s in sets if not isinstance(s, ObservationSet)]
    if others:
        raise ValueError(f"sets must be ObservationSet objects (those of the {what}); got "
                         f"{others[0]!r}")
    names = [s.name for s in sets]
    missing = [n for n in fitted if n not in names]
    foreign = [n for n in names if n not in fitted]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if missing or foreign or repeated:
        problems = [f"{label} {found}" for label, found in (
            ("missing", missing), ("not in the " + what, foreign), ("repeated", repeated))
            if found]
        raise ValueError(f"sets must be the {len(fitted)} observation sets of the {what} "
                         f"({', '.join(fitted)}); {'; '.join(problems)}")
    return sets


def report_dict(result, sets: list[ObservationSet], extra: dict | None = None) -> dict:
    """The JSON-ready record of a fit (see the module docstring)."""
    ident = result.identifiability
    by_name = {s.name: s for s in sets}
    record = {
        "constants": {
            name: {"value": value, "standard_error": error, "fixed": name in result.fixed,
                   "paper": getattr(PAPER_CONSTANTS, name)}
            for name, value, error in zip(CONSTANT_NAMES, result.constants,
                                          result.standard_errors, strict=True)},
        "determined": result.determined,
        "grid_resolved": {"solved_conditions": result.solved_conditions,
                          "unresolved_conditions": result.unresolved_conditions,
                          "grid_selection": result.grid_selection,
                          # with grid="refined": each solved condition's grid
                          "condition_grids": None if result.condition_grids is None else
                          [f"{g.num_x}x{g.num_z}" for g in result.condition_grids]},
        "chi2": result.chi2, "dof": result.dof, "reduced_chi2": result.reduced_chi2,
        "loss": result.loss,
        "fit": {"optimizer": result.optimizer, "gradient": result.gradient,
                "steps": result.steps, "converged": result.converged, "seed": result.seed,
                "initial": dict(zip(CONSTANT_NAMES, result.initial, strict=True)),
                "fixed": list(result.fixed), "grid": dataclasses.asdict(result.grid)},
        "identifiability": {
            "parameters": list(ident.names),
            "gauss_newton": ident.gauss_newton,
            "eigenvalues": ident.eigenvalues,
            "eigenvectors_columns": ident.eigenvectors,
            "direction_standard_errors": ident.direction_errors,
            "rank": ident.rank,
            "undetermined": [describe_direction(v, ident.names) for v in ident.undetermined.T],
            "poorly_determined": [describe_direction(v, ident.names)
                                  for v in ident.poorly_determined.T],
            "covariance_scale": ident.scale,
        },
        "log_constants": {"names": [f"log {n}" for n in CONSTANT_NAMES],
                          "covariance": result.covariance, "correlations": result.correlations},
        "observation_sets": [
            {"name": name, "kind": by_name[name].kind, "synthetic": by_name[name].synthetic,
             "source": by_name[name].source, "points": int(r.size),
             "chi2": float(r @ r), "rms_residual": float(np.sqrt(np.mean(r * r))),
             "residuals": r}
            for name, r in result.residuals.items()],
        "history": {"loss": result.history["loss"],
                    "gradient_norm": result.history["gradient_norm"]},
    }
    if extra:
        record.update(extra)  # checked by checked_extra: none of the record's own keys
    return json_safe(record)


def _curve(s: ObservationSet):
    """A template of ``s`` on a dense set of points, for the model line."""
    if s.kind == "deposit":
        x = np.linspace(0.0, 1.0, 101)
    elif s.sweep is not None:
        low, high = float(np.min(s.x)), float(np.max(s.x))
        x = np.geomspace(0.8 * low, 1.25 * high, 41)
    else:
        return s
    return dataclasses.replace(s, x=x, values=np.full(x.size, 0.5), sigma=np.ones(x.size))


def _intensity_template(name, d_s, d_l, q, L, c0=0.5):
    return ObservationSet(name=name, kind="intensity", conditions={"d_s": d_s, "d_l": d_l,
                          "q": q, "L": L}, sweep=None, x=None, values=np.full(1, 0.5),
                          sigma=np.ones(1), c0=c0)


def model_curves(result, sets: list[ObservationSet], intensity_cases: dict | None = None):
    """Model ± 1σ (delta method) on dense curves for each set, and I_d ± σ at extra cases.

    Evaluated by the fit's own compiled Jacobian, in chunks of the fit's shapes (no new
    compilation of the model; see ``_curves``).

    Returns:
        ``(curves, cases)``: name → (x, value, std) for each set (x is None for a single
        number), and name → (I_d, std) for each entry (d_s, d_l, q, L) of ``intensity_cases``.
    """
    cases = intensity_cases or {}
    templates = [_curve(s) for s in sets]
    extra = [_intensity_template(f"case:{name}", *map(float, condition))
             for name, condition in cases.items()]
    value, std, layout = model_with_uncertainty(result, sets, templates + extra)
    where = dict(zip(layout.names, layout.slices, strict=True))
    curves = {t.name: (t.x, value[where[t.name]], std[where[t.name]]) for t in templates}
    found = {name: (float(value[where[f"case:{name}"]][0]), float(std[where[f"case:{name}"]][0]))
             for name in cases}
    return curves, found


def draw_point(axes, value, yerr, *, color, label):
    """A single model value (an I_d or a kinematic number) with its error bar, drawn beside
    the data at x = 0; returns the x of the data point (0)."""
    axes.errorbar([0.1], value, yerr=yerr, fmt="s", color=color, capsize=4, label=label)
    axes.set_xlim(-0.5, 0.6)
    axes.set_xticks([])
    return np.zeros(1)


def draw_data(axes, s: ObservationSet, x_data, scale: float, label: str):
    """The observations of one set ±σ (in display units: ``scale``) and the y label."""
    axes.errorbar(x_data, s.values * scale, yerr=s.sigma * scale, fmt="o", ms=3,
                  color="k", ecolor="0.5", capsize=2, label="data ±σ")
    axes.set_ylabel(label)


def plot_fit(result, sets: list[ObservationSet], curves: dict | None = None) -> Figure:
    """Data (±σ) against the fitted model (±1σ band) for every observation set.

    ``curves``: the first output of :func:`model_curves` (computed when not given).
    """
    # Imported here: matplotlib is needed only for the picture, not to fit.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    curves = model_curves(result, sets)[0] if curves is None else curves
    columns = min(3, len(sets))
    rows = math.ceil(len(sets) / columns)
    figure = Figure(figsize=(4.2 * columns, 3.3 * rows), layout="constrained")
    FigureCanvasAgg(figure)
    for k, s in enumerate(sets):
        axes = figure.add_subplot(rows, columns, k + 1)
        scale, label = _UNITS[s.kind]
        xs, model, band = curves[s.name]
        model, band = model * scale, band * scale
        if s.kind == "deposit" or s.sweep is not None:
            if s.kind != "deposit":
                xs, x_data = xs * _UNITS[s.sweep][0], s.x * _UNITS[s.sweep][0]
            else:
                x_data = s.x
            axes.plot(xs, model, color="C3", label="model (fit)")
            finite = np.isfinite(band)
            axes.fill_between(xs[finite], (model - band)[finite], (model + band)[finite],
                              color="C3", alpha=0.25, linewidth=0, label="±1σ (fit)")
            axes.set_xlabel("x / L" if s.kind == "deposit" else _UNITS[s.sweep][1])
            if s.kind != "deposit" and np.max(xs) > 20 * np.min(xs):
                axes.set_xscale("log")
        else:
            x_data = draw_point(axes, model, np.where(np.isfinite(band), band, 0.0),
                                color="C3", label="model (fit)")
        draw_data(axes, s, x_data, scale, label)
        tag = " — SYNTHETIC" if s.synthetic else ""
        r = result.residuals[s.name]
        axes.set_title(f"{s.name}{tag}\nχ²/n = {float(r @ r) / r.size:.2f}", fontsize=8)
        axes.legend(fontsize=6)
    title = "fit: " + ", ".join(f"{n} = {v:.4g}" for n, v in zip(CONSTANT_NAMES,
                                                                 result.constants, strict=True))
    ident = result.identifiability
    if not result.determined:
        title += "\nUNDETERMINED (ridge point nearest the initial guess): " + "; ".join(
            describe_direction(v, ident.names) for v in ident.undetermined.T)
    figure.suptitle(title, fontsize=9)
    return figure


def report_paths(out_dir, name: str = "fit_report"):
    """The two files a report writes: ``name.json`` and ``name.png`` in ``out_dir``.

    Raises:
        ValueError: ``name`` is not a plain file stem (a path, or a hidden name), which would
            put the report outside ``out_dir``.
    """
    if not isinstance(name, str) or not name or name != Path(name).name or name in (".", "..") \
            or name.startswith(".") or "/" in name or "\\" in name:
        raise ValueError(f"the report name must be a plain file stem like 'fit_report' "
                         f"(no folder, not hidden); got {name!r}")
    out_dir = Path(out_dir)
    return out_dir / f"{name}.json", out_dir / f"{name}.png"


def check_writable(paths, overwrite: bool, option: str = "out_dir"):
    """Refuse, before any work, what would stop the files ``paths`` (of one folder) from
    being written when the work is done.

    ``option`` names the folder in the messages (``"--out"`` on the command line).

    Raises:
        ValueError: ``overwrite`` is not True or False (``"no"`` replaced a report); the
            folder is a file, or it (or the folder that it would be made in) takes no new
            file (``/proc/x``); one of ``paths`` is a folder, a device or a pipe, or a link
            to a missing file.
        FileExistsError: naming the first existing path (or an interrupted earlier write of
            the same report), unless ``overwrite``.
    """
    check_bool("overwrite", overwrite)
    paths = [Path(p) for p in paths]
    folder = paths[0].parent
    nearest = folder  # the folder itself, or the one that it will be made in
    while not nearest.is_dir():
        if nearest.exists() or nearest.is_symlink():
            where = "" if nearest == folder else f": {str(nearest)!r}"
            raise ValueError(f"{option} {str(folder)!r}{where} exists and is not a folder")
        nearest = nearest.parent
    try:
        handle, probe = tempfile.mkstemp(prefix=".segjax-probe-", dir=nearest)
    except OSError as error:
        where = "it" if nearest == folder else f"folder {str(nearest)!r}"
        raise ValueError(f"{option} {str(folder)!r}: {where} takes no new file "
                         f"({error.strerror or error})") from None
    os.close(handle)
    os.unlink(probe)
    for path in paths:
        if path.is_symlink() and not path.exists():
            raise ValueError(f"{option} {str(folder)!r}: {path.name} is a link to a missing "
                             f"file ({os.readlink(path)!r}); remove it or choose another "
                             f"{option}")
        if path.is_dir():
            raise ValueError(f"{option} {str(folder)!r}: {path.name} is a folder where the "
                             f"report writes a file; remove it or choose another {option}")
        if path.exists() and not path.is_file():
            raise ValueError(f"{option} {str(folder)!r}: {path.name} exists and is not a "
                             "regular file (a device or a pipe); segjax writes only regular "
                             f"files: remove it or choose another {option}")
    check_free(paths, overwrite)


def write_report(result, sets: list[ObservationSet], out_dir, *, name: str = "fit_report",
                 overwrite: bool = False, extra: dict | None = None,
                 intensity_cases: dict | None = None):
    """Write ``name.json`` and ``name.png`` into ``out_dir``; returns the two paths.

    Args:
        result, sets: the fit and the observation sets it used.
        out_dir, name: where, and the file stem.
        overwrite: replace existing files.
        extra: more entries for the JSON record.
        intensity_cases: name → (d_s, d_l, q, L) (SI): the record gets I_d ± σ there.

    Raises:
        FileExistsError: when either file exists and ``overwrite`` is False (nothing is
            written then). The two files are renamed into place only once both are
            complete (``segjax._atomic.Staged``).
        ValueError: before any work, for what would stop the report from being written
            (:func:`check_writable`), ``sets`` that are not the fit's, and an ``extra`` that
            would replace the report's own entries or is not JSON (:func:`checked_extra`).
    """
    json_path, png_path = report_paths(out_dir, name)
    check_writable((json_path, png_path), overwrite)
    sets = check_report_sets(tuple(result.residuals), sets)
    extra = checked_extra(extra, REPORT_KEYS)
    curves, cases = model_curves(result, sets, intensity_cases)
    if intensity_cases:
        extra["intensity_with_uncertainty"] = {
            name: {**dict(zip(("d_s", "d_l", "q", "L"), map(float, intensity_cases[name]),
                              strict=True)), "I_d": value, "I_d_standard_error": std}
            for name, (value, std) in cases.items()}
    text = json.dumps(report_dict(result, sets, extra), indent=1, ensure_ascii=False) + "\n"
    figure = plot_fit(result, sets, curves)
    json_path.parent.mkdir(parents=True, exist_ok=True)  # only now: nothing failed
    # Both files are complete in temporary files before either is renamed into place: a
    # failure leaves no half report (and no old one damaged).
    with Staged(overwrite) as stage:
        stage.path(json_path).write_text(text, encoding="utf-8")
        figure.savefig(stage.path(png_path), format="png", dpi=110)
        stage.commit()
    return json_path, png_path
