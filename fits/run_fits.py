"""Fit the shipped observation sets and write the reports of ``fits/reports``.

Three fits, each a ``fit_report.json`` + ``fit_report.png`` in its own folder:

- ``all_data``: every set of ``fits/data`` (the paper's |S| and the synthetic deposits, I_d,
  δ and D) — all five constants determined (this is ``segjax.fitting.refit_shipped_data``);
- ``concentrations_only``: deposits and I_d alone — the fit reports the undetermined
  direction (2, 1, 3) in (log C_S, log C_δ, log C_D), with infinite standard errors along it;
- ``concentrations_fixed_C_delta``: the same data with C_δ held at the paper's 4.10 — the
  ridge is gone and the other four constants are determined.

Usage: ``python fits/run_fits.py [--overwrite] [--quick] [--out DIR]``. Refuses to replace an
existing report unless ``--overwrite`` (checked for every report before any fit runs).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import segjax
from segjax.fitting import (
    IdentifiabilityWarning,
    fit,
    load_observations,
    refit_shipped_data,
    shipped_data_dir,
    write_report,
)
from segjax.fitting._report import check_writable, report_paths
from segjax.fitting._shipped import FIG7_CASES, QUICK_FIT_GRID

HERE = Path(__file__).resolve().parent
RUNS = ("all_data", "concentrations_only", "concentrations_fixed_C_delta")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--overwrite", action="store_true", help="replace existing reports")
    parser.add_argument("--quick", action="store_true", help="small grid, few steps")
    parser.add_argument("--out", type=Path, default=HERE / "reports", help="output folder")
    args = parser.parse_args(argv)
    try:
        for run in RUNS:
            check_writable(report_paths(args.out / run), args.overwrite)
    except FileExistsError as error:
        print(error, file=sys.stderr)
        return 1
    grid = QUICK_FIT_GRID if args.quick else segjax.Grid()
    steps = 40 if args.quick else 200

    result = refit_shipped_data(args.out / "all_data", quick=args.quick,
                                overwrite=args.overwrite)
    print("all data:\n" + result.summary())

    concentrations = [s for s in load_observations(shipped_data_dir())
                      if s.kind in ("deposit", "intensity")]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        ridge = fit(concentrations, grid=grid, max_steps=steps)
    notes = [str(w.message) for w in caught if issubclass(w.category, IdentifiabilityWarning)]
    write_report(ridge, concentrations, args.out / "concentrations_only",
                 overwrite=args.overwrite, intensity_cases=FIG7_CASES,
                 extra={"warnings": notes, "quick": args.quick})
    print("concentrations only:\n" + ridge.summary())

    held = fit(concentrations, grid=grid, max_steps=steps, fixed={"C_delta": 4.10})
    write_report(held, concentrations, args.out / "concentrations_fixed_C_delta",
                 overwrite=args.overwrite, intensity_cases=FIG7_CASES,
                 extra={"quick": args.quick})
    print("concentrations, C_delta fixed:\n" + held.summary())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
