"""The Markdown report and CSV table of ``segjax paper``: numbers in, text files out.

Nothing is computed here; the numbers come from ``segjax._cli.paper`` (the cases), the figure
writer and the fit. Units in the tables: diameters, |S| and δ in mm, q in m²/s, L in m, v_r in
mm/s, D in mm²/s (the sizes the paper prints).
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path

import numpy as np

from .._constants import CONSTANT_NAMES, PAPER_CONSTANTS
from .._grid import Grid

CASE_COLUMNS = (
    ("d_s (mm)", "d_s", 1e3), ("d_l (mm)", "d_l", 1e3), ("q (m²/s)", "q", 1.0),
    ("L (m)", "L", 1.0), ("v_r (mm/s)", "v_r", 1e3), ("\\|S\\| (mm)", "S", 1e3),
    ("δ (mm)", "delta", 1e3), ("D (mm²/s)", "D", 1e6), ("Λ", "lam", 1.0), ("Pe", "pe", 1.0),
    ("I_d", "intensity", 1.0),
)
"""(header, Condition field, factor from SI to the printed unit)."""


def _check_free(path: Path, overwrite: bool):
    if path.exists() and not overwrite:
        raise ValueError(f"{str(path)!r} exists; pass overwrite=True (--overwrite) to replace it")


def _fmt(value) -> str:
    return f"{float(value):.4g}"


def markdown_table(header, rows) -> str:
    """A GitHub-flavoured Markdown table from a header and rows of strings."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def cases_table(cases, condition, reference=None, reference_grid=None) -> str:
    """Markdown table of the paper's cases; ``reference`` adds a fine-grid I_d column."""
    header = ["case"] + [h for h, _, _ in CASE_COLUMNS]
    if reference is not None:
        size = "" if reference_grid is None else \
            f" ({reference_grid.num_x} × {reference_grid.num_z})"
        header.append(f"I_d, fine grid{size}")
    rows = []
    for i, case in enumerate(cases):
        row = [case.label] + [_fmt(getattr(condition, f)[i] * k) for _, f, k in CASE_COLUMNS]
        if not condition.resolved[i]:
            row[-1] += " (unresolved)"
        if reference is not None:
            row.append(_fmt(reference.intensity[i]))
        rows.append(row)
    return markdown_table(header, rows)


def write_cases_csv(path, cases, condition, *, overwrite=False) -> Path:
    """The cases as CSV, one row per case, SI units (the header names them)."""
    path = Path(path)
    _check_free(path, overwrite)
    header = ["case", "d_s_m", "d_l_m", "q_m2_per_s", "L_m", "v_r_m_per_s", "S_m", "delta_m",
              "D_m2_per_s", "lam", "pe", "intensity", "resolved"]
    fields = ("d_s", "d_l", "q", "L", "v_r", "S", "delta", "D", "lam", "pe", "intensity")
    lines = [",".join(header)]
    for i, case in enumerate(cases):
        values = [repr(float(getattr(condition, f)[i])) for f in fields]
        lines.append(",".join([f'"{case.label}"', *values, str(bool(condition.resolved[i]))]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _checks(cases, condition) -> list[str]:
    lines = []
    for i, case in enumerate(cases):
        if case.stated_S is not None:
            computed = float(condition.S[i])
            lines.append(
                f"- {case.label}: the text states |S| = {case.stated_S * 1e3:.3f} mm (DEM); "
                f"eq. 8 with C_S = {PAPER_CONSTANTS.C_S} gives {computed * 1e3:.3f} mm "
                f"({100 * (computed / case.stated_S - 1):+.1f} %)."
            )
    return lines


def _fit_section(fit, out_dir: Path) -> list[str]:
    """Constants ± standard errors, χ², what the data determine, sets, I_d ± σ (from JSON)."""
    rows = []
    for name, paper, value, error in zip(CONSTANT_NAMES, PAPER_CONSTANTS, fit.constants,
                                         fit.standard_errors, strict=True):
        shown = "not determined" if not np.isfinite(error) else _fmt(error)
        pull = (value - paper) / error if np.isfinite(error) and error > 0 else float("nan")
        rows.append([name, _fmt(paper), _fmt(value), shown,
                     "" if not np.isfinite(pull) else f"{pull:+.2f}"])
    lines = [
        markdown_table(["constant", "paper", "refit", "standard error",
                        "(refit − paper)/σ"], rows),
        "",
        f"- χ² = {fit.chi2:.4g} for {fit.dof} degrees of freedom (χ²/dof = "
        f"{fit.reduced_chi2:.3g}); {fit.optimizer}, {fit.steps} steps, "
        f"{'converged' if fit.converged else 'NOT converged'}; grid {fit.grid.num_x} × "
        f"{fit.grid.num_z}",
        "- " + ("the data determine all fitted constants" if fit.determined else
                "the data do NOT determine every constant (see the directions below)")
        + "; Gauss–Newton eigenvalues (log-constants): "
        + ", ".join(f"{v:.3g}" for v in np.asarray(fit.identifiability.eigenvalues)),
        "",
        "```",
        fit.summary().rstrip(),
        "```",
    ]
    record_path = out_dir / "fit" / "fit_report.json"
    record = json.loads(record_path.read_text(encoding="utf-8")) if record_path.is_file() else {}
    sets = record.get("observation_sets", [])
    if sets:
        lines += ["", "Observation sets (synthetic ones were made with this library at the "
                  "paper's constants plus the stated noise):", "",
                  markdown_table(["set", "kind", "points", "synthetic", "χ²/n"],
                                 [[s["name"], s["kind"], str(s["points"]),
                                   "yes" if s["synthetic"] else "no",
                                   f"{s['chi2'] / max(s['points'], 1):.2f}"] for s in sets])]
    cases = record.get("intensity_with_uncertainty", {})
    if cases:
        lines += ["", "I_d at the Fig. 7 conditions with the refit constants, ± its standard "
                  "error propagated from their covariance (delta method):", "",
                  markdown_table(["condition", "I_d", "± σ"],
                                 [[name, f"{c['I_d']:.4f}", f"{c['I_d_standard_error']:.4f}"]
                                  for name, c in cases.items()])]
    files = sorted((out_dir / "fit").glob("*.png")) if (out_dir / "fit").is_dir() else []
    lines += [""] + [f"![{p.stem}]({os.path.relpath(p, out_dir)})" for p in files]
    return lines


def write_report(path, *, cases, reference, figures, fit, grid, quick, seconds, out_dir,
                 overwrite=False, paper_cases=None) -> Path:
    """Write the Markdown report of a ``segjax paper`` run and return its path."""
    from .. import __version__
    from .paper import PAPER_CASES

    path = Path(path)
    _check_free(path, overwrite)
    out_dir = Path(out_dir)
    paper_cases = PAPER_CASES if paper_cases is None else paper_cases
    now = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    constants = ", ".join(f"{n} = {v:g}" for n, v in zip(CONSTANT_NAMES, PAPER_CONSTANTS,
                                                          strict=True))
    lines = [
        "# segjax: the paper, reproduced",
        "",
        "Schlick, Fan, Isner, Umbanhowar, Ottino & Lueptow, *Modeling segregation of bidisperse "
        "granular materials using physical control parameters in the quasi-2D bounded heap*, "
        "AIChE Journal 61 (2015) 1524–1534.",
        "",
        f"- segjax {__version__}, {now}; {'quick (reduced sizes)' if quick else 'full'} run",
        f"- grid: num_x = {grid.num_x}, num_z = {grid.num_z}, {grid.scheme}, {grid.dtype}",
        f"- constants (paper): {constants}; g = 9.81 m/s²; heap angle α = 24° (for v_r)",
        "",
        "## The paper's cases",
        "",
        "Conditions stated in the text, through eqs. 8–10 (|S|, δ, D), Λ = |S| L / δ², "
        "Pe = 2 q δ / (D L), and the solver (I_d of the small-particle deposit, c0 = 0.5). "
        "v_r = q / (L cos α).",
        "",
        cases_table(paper_cases, cases, reference, Grid.accurate()),
        "",
    ]
    checks = _checks(paper_cases, cases)
    if checks:
        lines += ["Against the numbers the text states:", "", *checks, ""]
    lines += ["## Figures", ""]
    for figure in figures:
        relative = os.path.relpath(figure, out_dir)
        lines += [f"![{Path(figure).stem}]({relative})", ""]
    lines += ["## Refit of the five constants to the data in `fits/`", ""]
    lines += _fit_section(fit, out_dir)
    lines += ["", "## Run time", "",
              markdown_table(["stage", "wall time (s)"],
                             [[k, f"{v:.1f}"] for k, v in seconds.items()]), ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
