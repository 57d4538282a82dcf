"""The paper's cases, embedded, and the end-to-end reproduction behind ``segjax paper``.

The conditions are the ones the text of Schlick et al. (AIChE J. 2015) states with numbers
(see ``docs/model.md``, "The paper's cases"): the two heaps of Fig. 7, the two velocity profiles of
Fig. 3 and the percolation-length case of Fig. 4. Each goes through the paper's chain

    (d_s, d_l, q, L) → |S| = C_S d_s ln R,  δ = C_δ d̄ Q^{β_δ},  D = C_D sqrt(g d̄³)(d̄/δ)² Q^{β_D}
                     → Λ = |S| L / δ²,  Pe = 2 q δ / (D L)  → deposit → I_d

with d̄ = (d_s + d_l)/2, R = d_l/d_s, Q = q / sqrt(g d̄³) (SI units throughout), and v_r =
q / (L cos α) is reported beside q. :func:`reproduce_paper` adds Figs. 7–11
(``segjax.plotting``, written by ``segjax._cli.paper_figures``), a refit of the constants to
the data in ``fits/`` (``segjax.fitting``) and a Markdown report
(``segjax._cli.paper_report``, which is handed the cases and imports nothing from here).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._atomic import write_text
from .._constants import PAPER_CONSTANTS, ScalingConstants
from .._grid import Grid
from .._kinematics import (
    DEFAULT_HEAP_ANGLE_DEG,
    dimensionless,
    kinematics,
    rise_velocity_from_flow_rate,
)
from .._solve import intensity
from ..plotting import QUICK_GRID

REPORT_NAME = "report.md"
RUN_MARKER = "run.incomplete"
"""Present in the output folder from the start of a run until its report, written last, is
complete: a folder that holds it is an interrupted or failed run."""


class PaperCase(NamedTuple):
    """One condition stated in the paper's text, SI units.

    Attributes:
        label: where the paper uses it, e.g. ``"Fig. 7 (a,c,e)"``.
        d_s, d_l: small and large diameters, m.
        q: 2D flow rate, m²/s.
        L: flowing-layer length, m.
        stated_S: the percolation length |S| the text states for this case (from DEM), m,
            or None.
    """

    label: str
    d_s: float
    d_l: float
    q: float
    L: float
    stated_S: float | None = None


PAPER_CASES = (
    PaperCase("Fig. 7 (a,c,e)", 1.0e-3, 1.5e-3, 1.2e-3, 0.50),
    PaperCase("Fig. 7 (b,d,f)", 1.0e-3, 2.0e-3, 8.2e-4, 0.50),
    PaperCase("Fig. 3 (1.75/3 mm)", 1.75e-3, 3.0e-3, 4.20e-3, 0.40),
    PaperCase("Fig. 3 (3/4 mm)", 3.0e-3, 4.0e-3, 3.30e-3, 0.40),
    # The text gives S_s = −0.1787 mm and S_l = 0.1768 mm measured in DEM: |S| ≈ 0.178 mm.
    PaperCase("Fig. 4", 1.25e-3, 2.25e-3, 4.02e-3, 0.41, stated_S=0.178e-3),
)
"""The paper's conditions with numbers in the text (``docs/model.md``)."""


class Condition(NamedTuple):
    """A condition through the paper's chain; every field broadcasts over the inputs.

    Attributes:
        d_s, d_l: diameters, m.   q: flow rate, m²/s.   L: layer length, m.
        v_r: rise velocity q / (L cos α), m/s.
        S, delta, D: |S| (m), δ (m), D (m²/s) from the scaling laws.
        lam, pe: Λ and Pe.
        intensity: I_d of the deposit.
        resolved: whether the grid resolved the solve (see ``SolveStatus.resolved``).
    """

    d_s: np.ndarray
    d_l: np.ndarray
    q: np.ndarray
    L: np.ndarray
    v_r: np.ndarray
    S: np.ndarray
    delta: np.ndarray
    D: np.ndarray
    lam: np.ndarray
    pe: np.ndarray
    intensity: np.ndarray
    resolved: np.ndarray


def evaluate_condition(d_s, d_l, q, L, *, alpha_deg=DEFAULT_HEAP_ANGLE_DEG, c0=0.5,
                       constants: ScalingConstants | None = None, grid: Grid | None = None,
                       warn=True) -> Condition:
    """Kinematics, (Λ, Pe) and I_d of physical conditions, as NumPy arrays.

    Args:
        d_s, d_l: small and large diameters, m.
        q: 2D flow rate, m²/s.
        L: flowing-layer length, m.
        alpha_deg: heap angle α, degrees (only for the reported v_r = q / (L cos α)).
        c0: feed fraction of small particles.
        constants: scaling constants (the paper's by default).
        grid: discretisation (``Grid()`` by default).
        warn: pass the solver's resolution warning through.

    Returns:
        :class:`Condition`; inputs broadcast, one batched solve for all of them.
    """
    constants = PAPER_CONSTANTS if constants is None else constants
    S, delta, D = kinematics(d_s, d_l, q, constants)
    lam, pe = dimensionless(d_s, d_l, q, L, constants)
    v_r = rise_velocity_from_flow_rate(q, L, alpha_deg)
    value, status = intensity(lam, pe, c0=c0, grid=grid, return_status=True, warn=warn)
    shape = np.shape(value)
    arrays = [np.broadcast_to(np.asarray(a, dtype=float), shape)
              for a in (d_s, d_l, q, L, v_r, S, delta, D, lam, pe, value)]
    return Condition(*arrays, resolved=np.broadcast_to(np.asarray(status.resolved), shape))


def evaluate_cases(cases=PAPER_CASES, **options) -> Condition:
    """:func:`evaluate_condition` of a sequence of :class:`PaperCase` (one batched solve)."""
    columns = {name: np.array([getattr(c, name) for c in cases], dtype=float)
               for name in ("d_s", "d_l", "q", "L")}
    return evaluate_condition(**columns, **options)


def interrupted_run(folder) -> bool:
    """Whether ``folder`` holds a ``segjax paper`` run that did not finish."""
    return (Path(folder) / RUN_MARKER).exists()


def next_free_directory(path) -> Path:
    """``path`` if it does not exist or is an empty folder, else the first free ``path-N``
    (a name that a file holds is not free: it is passed over).

    Raises:
        ValueError: when ``path`` itself exists and is not a folder.
    """
    base = Path(path)
    if base.exists() and not base.is_dir():
        raise ValueError(f"output folder {str(base)!r} exists and is not a folder")
    for number in range(1, 10_000):
        candidate = base if number == 1 else base.with_name(f"{base.name}-{number}")
        if not candidate.exists():
            return candidate
        if candidate.is_dir() and not any(candidate.iterdir()):
            return candidate
    raise ValueError(f"no free output folder next to {str(base)!r} (tried {base.name}-2 … -9999)")


class PaperRun(NamedTuple):
    """What :func:`reproduce_paper` wrote and computed.

    Attributes:
        out_dir: the output folder.
        report: path of the Markdown report.
        cases: :class:`Condition` of :data:`PAPER_CASES` on the run's grid.
        reference: the same on ``Grid.accurate()`` (None in quick runs).
        figures: paths of the PNG figures.
        fit: the ``FitResult`` of the refit.
        seconds: wall time per stage, s.
    """

    out_dir: Path
    report: Path
    cases: Condition
    reference: Condition | None
    figures: list
    fit: object
    seconds: dict


def reproduce_paper(out_dir, *, quick=False, overwrite=False, progress=True,
                    log=None) -> PaperRun:
    """Reproduce the paper end to end into ``out_dir``: cases, Figs. 7–11, refit, report.

    Nothing is read from the network: the cases are :data:`PAPER_CASES`, the constants
    :data:`segjax.PAPER_CONSTANTS`, the data of the refit the files shipped in ``fits/``.

    Args:
        out_dir: output folder (created). It receives ``report.md``, ``cases.csv``,
            ``figures/`` and ``fit/``.
        quick: reduced grids and sweeps (seconds instead of minutes; for tests and trials).
        overwrite: replace the files of an earlier run in ``out_dir``; without it a folder
            that already holds a report is refused.
        progress: show progress bars.
        log: callable taking one line of text for stage messages (default: silent).

    Returns:
        :class:`PaperRun`.

    Raises:
        ValueError: ``out_dir`` holds an earlier run and ``overwrite`` is False.
    """
    # Imported here: they pull in matplotlib and optax, which `segjax solve` does not need.
    from ..fitting import refit_shipped_data
    from .paper_figures import write_paper_figures
    from .paper_report import write_cases_csv, write_report

    say = log if log is not None else (lambda line: None)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"output folder {str(out_dir)!r} exists and is not a folder")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not overwrite:
        raise ValueError(
            f"output folder {str(out_dir)!r} is not empty; pass overwrite=True (--overwrite) "
            "to replace its files, or choose another folder"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    # The report is written last; until then a marker says the run is incomplete (an
    # interrupted or failed run leaves it, and the next run says so).
    marker = out_dir / RUN_MARKER
    write_text(marker, "segjax paper did not finish in this folder: report.md is missing and "
               "other files may be missing\n", overwrite=True)
    grid = QUICK_GRID if quick else Grid()
    seconds = {}

    say(f"[1/4] the paper's {len(PAPER_CASES)} cases: Λ, Pe, S, δ, D, I_d")
    start = time.perf_counter()
    cases = evaluate_cases(grid=grid)
    reference = None if quick else evaluate_cases(grid=Grid.accurate())
    write_cases_csv(out_dir / "cases.csv", PAPER_CASES, cases, overwrite=overwrite)
    seconds["cases"] = time.perf_counter() - start

    say("[2/4] figures 7–11 and the (Λ, Pe) map")
    start = time.perf_counter()
    figures = write_paper_figures(out_dir / "figures", quick=quick, overwrite=overwrite,
                                  progress=progress)
    seconds["figures"] = time.perf_counter() - start

    say("[3/4] refit of the five constants to the data in fits/")
    start = time.perf_counter()
    fit = refit_shipped_data(out_dir / "fit", quick=quick, overwrite=overwrite,
                             progress=progress)
    seconds["refit"] = time.perf_counter() - start

    say("[4/4] report")
    report = write_report(
        out_dir / REPORT_NAME, paper_cases=PAPER_CASES, cases=cases, reference=reference,
        figures=figures, fit=fit, grid=grid, quick=quick, seconds=seconds, out_dir=out_dir,
        overwrite=overwrite,
    )
    marker.unlink()
    return PaperRun(out_dir, report, cases, reference, list(figures), fit, seconds)
