"""The critical rise velocity beyond the paper's band: root finds on the table
(``critical_rise_velocity(..., grid="table")``) against root finds on the default grid.

A 1 mm / 2 mm mixture with another material's constants (C_S = 1.0, C_D = 0.02, as in
``fit_beyond_band.py``: the crossing of I_d = 1/e lies at Pe ≈ 320–390), and the paper's
constants inside the band for comparison. For each condition and model: v_r*, its (Λ, Pe),
the wall time of the call (first call of each model compiles), and I_d there on
``Grid.stiff()`` extrapolated against its half grid (``richardson=True``: within 6.5e-4 of
the converged references over the 40 × 40 plane, median 1.3e-6) minus the level: how far the
root of each model is from the converged root.

    python benchmarks/critical_table.py [--out results/critical_table.md]
"""

from __future__ import annotations

import argparse
import time

from _output import add_out_options, emit, refuse_existing_out
from fit_beyond_band import TRUE as BEYOND_BAND

import segjax


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    level = segjax.MIXED_THRESHOLD
    rows = []
    for label, constants in (("C_S = 1, C_D = 0.02", BEYOND_BAND),
                             ("the paper's", segjax.PAPER_CONSTANTS)):
        for L in (0.5, 2.0):
            for model in ("table", None):
                start = time.perf_counter()
                rate = segjax.critical_rise_velocity(1e-3, 2e-3, L, constants=constants,
                                                     grid=model)
                seconds = time.perf_counter() - start
                v = float(rate.value)
                q = segjax.flow_rate_from_rise_velocity(v, L)
                lam, pe = (float(a) for a in segjax.dimensionless(1e-3, 2e-3, q, L, constants))
                converged = segjax.intensity(lam, pe, grid=segjax.Grid.stiff(),
                                             richardson=True, warn=False)
                rows.append(f"| {label} | {L:g} | {'table' if model else 'default grid'} | "
                            f"{1e3 * v:.4f} | {lam:.4g} | {pe:.4g} | {seconds:.2f} | "
                            f"{float(converged) - level:+.1e} |")
    lines = [
        "# The critical rise velocity off the table and on the default grid", "",
        "1 mm / 2 mm, level 1/e, α = 24°. Wall seconds of one call (the first of each model "
        "compiles). The last column: I_d at v_r* on `Grid.stiff()` extrapolated "
        "(`richardson=True`) minus the level.", "",
        "| constants | L, m | model | v_r*, mm/s | Λ | Pe | s | converged I_d − level |",
        "|" + "---|" * 8, *rows]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
