"""A fit beyond the paper's band off the table: ``fit(grid="table")`` on the data of
``fit_beyond_band.py``.

The same synthetic material (C_S = 1.0, C_D = 0.02; Λ·Pe ≈ 130–180, Pe ≈ 20–320), its two
I_d sweeps made on 4096 × 512 and its δ, D and |S| values, fitted from the paper's constants
with the model's I_d read off :func:`segjax.tabulated_intensity` (no solve). Prints, per data
variant (without noise, and with noise of seed 0), wall time (first call of the variant,
compilation included; the second variant reuses the first's compiled model), steps, χ²/dof,
and each constant's relative error against the truth (and in the fit's standard errors), to
set beside ``fit_beyond_band.py``'s rows for the default grid and ``grid="refined"``
(``results/fit_beyond_band*.md``).

    python benchmarks/fit_table.py [--out results/fit_table.md]
"""

from __future__ import annotations

import argparse
import time

from _output import add_out_options, emit, refuse_existing_out
from fit_beyond_band import constant_cells, observation_sets

import segjax


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    rows = []
    for label, seed in (("without noise", None), ("noise, seed 0", 0)):
        sets, _ = observation_sets(seed)
        start = time.perf_counter()
        result = segjax.fit(sets, grid="table", progress=False)
        seconds = time.perf_counter() - start
        cells = constant_cells(result, digits=2)
        rows.append(f"| {label} | {seconds:.2f} | {result.steps} | {result.reduced_chi2:.2f} | "
                    + " | ".join(cells) + " |")
    header = ("# A fit beyond the paper's band off the table: `fit(grid=\"table\")`\n\n"
              "The data of `fit_beyond_band.py` (I_d made on 4096 × 512; 12 I_d points, 18 "
              "kinematic points), fitted from the paper's constants. Wall time on this "
              "machine (the first row's includes the compilation). Each constant: relative "
              "error against the truth (error / the fit's standard error).\n\n"
              "| data | s | steps | χ²/dof | " + " | ".join(segjax.CONSTANT_NAMES)
              + " |\n|" + "---|" * 9)
    emit(header + "\n" + "\n".join(rows) + "\n", args.out)


if __name__ == "__main__":
    main()
