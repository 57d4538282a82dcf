"""Posterior reports: a JSON record, a corner plot of the constants, predictive bands.

``write_posterior_report`` writes three files beside a fit report:

- ``posterior_report.json``: :meth:`Posterior.record` (medians, 50 %/90 % intervals, the fit's
  values and standard errors, the diagnostics, the prior-dominated directions), and at the
  ``intensity_cases`` the I_d draws' median and 90 % interval against the delta method, and the
  critical rise velocity's posterior median and 90 % interval against its delta-method band
  (over the draws that cross the level, with the share of those that do not);
- ``posterior_corner.png``: every pair of log₁₀ constants (2D histograms of the draws, the
  fit's optimum as a cross, the paper's constants as a dot) and each marginal against the
  prior's density;
- ``posterior_bands.png``: per observation set, the data ±σ and the posterior predictive
  median with its 90 % band.

Nothing is replaced without ``overwrite=True``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._atomic import Staged
from .._constants import CONSTANT_NAMES, PAPER_CONSTANTS
from .._json import json_safe
from ._data import ObservationSet
from ._identifiability import intensity_uncertainty
from ._loss import TabulatedModel
from ._predictive import critical_rate_distribution, outside_table, predictive_curves
from ._report import (
    _UNITS,
    check_report_sets,
    check_writable,
    checked_extra,
    draw_data,
    draw_point,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

NAMES = ("posterior_report.json", "posterior_corner.png", "posterior_bands.png")


def _figure(width, height):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def plot_corner(posterior) -> Figure:
    """Pairs of log₁₀ constants (free ones) from the draws; marginals against the prior."""
    free = list(posterior.free)
    x = posterior.flat_log_draws[:, free] / math.log(10.0)
    n = len(free)
    figure = _figure(2.1 * n, 2.1 * n)
    prior_mean = posterior.prior.mean_log[free] / math.log(10.0)
    prior_sd = posterior.prior.sd_log[free] / math.log(10.0)
    optimum = posterior.fit.theta[free] / math.log(10.0)
    paper = np.log10(np.array(PAPER_CONSTANTS))[free]
    for i in range(n):
        for j in range(i + 1):
            axes = figure.add_subplot(n, n, i * n + j + 1)
            if i == j:
                axes.hist(x[:, i], bins=30, density=True, color="C0", alpha=0.7,
                          label="posterior")
                grid = np.linspace(*axes.get_xlim(), 200)
                axes.plot(grid, np.exp(-0.5 * ((grid - prior_mean[i]) / prior_sd[i]) ** 2)
                          / (prior_sd[i] * math.sqrt(2 * math.pi)), color="0.4", lw=1,
                          label="prior")
                axes.axvline(optimum[i], color="C3", lw=1, label="fit")
                axes.set_yticks([])
                if i == 0:
                    axes.legend(fontsize=6)
            else:
                axes.hist2d(x[:, j], x[:, i], bins=30, cmap="Blues")
                axes.plot(optimum[j], optimum[i], "x", color="C3")
                axes.plot(paper[j], paper[i], ".", color="k")
            if i == n - 1:
                axes.set_xlabel(f"log10 {CONSTANT_NAMES[free[j]]}", fontsize=7)
            if j == 0 and i > 0:
                axes.set_ylabel(f"log10 {CONSTANT_NAMES[free[i]]}", fontsize=7)
            axes.tick_params(labelsize=6)
    d = posterior.diagnostics
    figure.suptitle(f"posterior: {posterior.num_chains} chains × {posterior.num_samples} draws; "
                    f"max R-hat {np.nanmax(d.rhat):.3f}, min ESS {np.nanmin(d.ess_bulk):.0f}, "
                    f"{d.divergences} divergences (× fit optimum, • paper)", fontsize=8)
    return figure


def plot_bands(posterior, sets: list[ObservationSet], curves: dict | None = None) -> Figure:
    """Data ±σ against the posterior predictive median and 90 % band, one panel per set."""
    curves = predictive_curves(posterior, sets)[0] if curves is None else curves
    columns = min(3, len(sets))
    rows = math.ceil(len(sets) / columns)
    figure = _figure(4.2 * columns, 3.3 * rows)
    for k, s in enumerate(sets):
        axes = figure.add_subplot(rows, columns, k + 1)
        scale, label = _UNITS[s.kind]
        xs, band = curves[s.name]
        low, median, high = band * scale
        if xs is not None and (s.kind == "deposit" or s.sweep is not None):
            factor = 1.0 if s.kind == "deposit" else _UNITS[s.sweep][0]
            xs, x_data = xs * factor, s.x * factor
            axes.fill_between(xs, low, high, color="C0", alpha=0.3, linewidth=0,
                              label="90 % (posterior)")
            axes.plot(xs, median, color="C0", label="median")
            axes.set_xlabel("x / L" if s.kind == "deposit" else _UNITS[s.sweep][1])
        else:
            x_data = draw_point(axes, median, [median - low, high - median], color="C0",
                                label="median, 90 %")
        draw_data(axes, s, x_data, scale, label)
        axes.set_title(s.name + (" — SYNTHETIC" if s.synthetic else ""), fontsize=8)
        axes.legend(fontsize=6)
    figure.suptitle("posterior predictive (model values; observation noise not added)",
                    fontsize=9)
    return figure


def predictive_record(posterior, intensity_cases: dict, draws: int = 200) -> dict:
    """I_d and v_r* at each case (name → (d_s, d_l, q, L)): posterior against delta method."""
    record = {}
    if isinstance(posterior.grid, TabulatedModel):  # only the cases the table holds
        for name, case in intensity_cases.items():
            if outside := outside_table(posterior, *case):
                record[name] = (f"not computed: outside the table's domain at the fit's "
                                f"constants ({outside})")
        intensity_cases = {k: v for k, v in intensity_cases.items() if k not in record}
    _, found = predictive_curves(posterior, [], draws=draws, intensity_cases=intensity_cases)
    for name, (d_s, d_l, q, L) in intensity_cases.items():
        values = found[name]
        value, std = intensity_uncertainty(posterior.fit, d_s, d_l, q, L)
        rate = critical_rate_distribution(posterior, d_s, d_l, L, draws=draws)
        record[name] = {
            "conditions": {"d_s": d_s, "d_l": d_l, "q": q, "L": L},
            "I_d": {"median": float(np.median(values)),
                    "interval_90": np.quantile(values, [0.05, 0.95]).tolist(),
                    "delta_method": {"value": float(value), "standard_error": float(std)}},
            "critical_rise_velocity_m_per_s": {
                "median": float(rate.median), "interval_90": [float(rate.lower),
                                                              float(rate.upper)],
                # the share of draws with no v_r* in the bracket; median and interval are
                # those of the others
                "fraction_of_draws_without_crossing": float(rate.no_crossing),
                "delta_method": {"value": float(rate.delta_value),
                                 "interval_90": [float(rate.delta_lower),
                                                 float(rate.delta_upper)]}},
        }
    return record


def posterior_paths(out_dir):
    out_dir = Path(out_dir)
    return tuple(out_dir / name for name in NAMES)


def write_posterior_report(posterior, sets: list[ObservationSet], out_dir, *,
                           overwrite: bool = False, intensity_cases: dict | None = None,
                           extra: dict | None = None):
    """Write the three files of the module docstring into ``out_dir``; returns their paths.

    Raises:
        FileExistsError: when one of them exists and ``overwrite`` is False (nothing is
            written then).
        ValueError: before any work, as for :func:`~segjax.fitting.write_report`: what would
            stop the files from being written, ``sets`` that are not the posterior's, an
            ``extra`` that would replace the record's own entries or is not JSON.
    """
    paths = posterior_paths(out_dir)
    check_writable(paths, overwrite)
    sets = check_report_sets(tuple(posterior.observation_names), sets, "posterior")
    record = posterior.record()
    record["summary"] = posterior.summary()
    extra = checked_extra(extra, (*record, "predictive"))
    if intensity_cases:
        record["predictive"] = predictive_record(posterior, intensity_cases)
    record.update(extra)
    text = json.dumps(json_safe(record), indent=1, ensure_ascii=False) + "\n"
    corner = plot_corner(posterior)
    bands = plot_bands(posterior, sets)
    paths[0].parent.mkdir(parents=True, exist_ok=True)
    with Staged(overwrite=overwrite) as stage:  # all three complete, or none replaced
        stage.path(paths[0]).write_text(text, encoding="utf-8")
        corner.savefig(stage.path(paths[1]), dpi=110, format="png")
        bands.savefig(stage.path(paths[2]), dpi=110, format="png")
        stage.commit()
    return paths
