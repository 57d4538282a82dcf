"""The refit of the data shipped in ``fits/data``: the paper's numbers and synthetic sets.

``fits/data/paper`` holds what the paper's text states as data (Fig. 4: |S| at one condition);
``fits/data/synthetic`` holds sets made by ``fits/make_synthetic.py`` at the paper's constants
plus stated noise (deposits at the conditions of Figs. 3 and 7, I_d sweeps as in Fig. 8, δ and
D against q as in Fig. 6). Together they determine all five constants: the concentration
data fix C_S/C_δ², β_δ, C_δ³/C_D and β_D − 3β_δ, and δ, D and |S| break the remaining ridge.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._grid import Grid
from .._validate import check_bool
from ._data import load_observations
from ._optimize import fit
from ._report import check_writable, report_paths, write_report
from ._result import FitResult

QUICK_FIT_GRID = Grid(num_x=48, num_z=24, safeguard=False, grading="quadratic")
"""The grid of ``quick=True``: ≈ 1e-3 in deposits on the shipped conditions, and it compiles in
half the time (no safeguard branch: the shipped conditions need none; stations shared by every
heap, no pre-pass)."""

FIG7_CASES = {  # (d_s, d_l, q, L) of Fig. 7, SI units
    "fig7_R1.5": (1e-3, 1.5e-3, 1.2e-3, 0.50),
    "fig7_R2": (1e-3, 2e-3, 8.2e-4, 0.50),
}


def shipped_data_dir() -> Path:
    """``fits/data`` of the source tree holding this package."""
    return Path(__file__).resolve().parents[2] / "fits" / "data"


def refit_shipped_data(out_dir, *, quick: bool = False, overwrite: bool = False,
                       progress: bool = True, data_dir=None) -> FitResult:
    """Fit the five constants to the shipped data and write ``fit_report.json`` + ``.png``.

    Args:
        out_dir: folder for the report (created if missing).
        quick: a small grid and at most 40 L-BFGS steps (well under a minute on 2 cores);
            otherwise ``Grid()`` and up to 200 steps.
        overwrite: replace an existing report (otherwise ``FileExistsError``, before any work).
        progress: show progress bars.
        data_dir: the observation sets (default: ``fits/data`` beside the package).

    Returns:
        The :class:`FitResult`; the report also gives I_d ± σ at the two Fig. 7 conditions.
    """
    check_bool("quick", quick)  # "no" was a quick fit
    check_bool("progress", progress)
    json_path, png_path = report_paths(out_dir)
    check_writable((json_path, png_path), overwrite)
    data_dir = shipped_data_dir() if data_dir is None else Path(data_dir)
    if not data_dir.is_dir():
        raise FileNotFoundError(f"no shipped data at {data_dir}: pass data_dir= (the fits/data "
                                "folder of the segjax source tree)")
    sets = load_observations(data_dir)
    grid = QUICK_FIT_GRID if quick else Grid()
    result = fit(sets, grid=grid, max_steps=40 if quick else 200, progress=progress)
    # The data folder relative to the report's (a report names no absolute path of the
    # machine that wrote it; the pair moves together with the source tree).
    data_relative = os.path.relpath(data_dir.resolve(), Path(out_dir).resolve())
    write_report(result, sets, out_dir, overwrite=overwrite, intensity_cases=FIG7_CASES,
                 extra={"data_dir": Path(data_relative).as_posix(), "quick": quick})
    return result
