"""How far apart the table's Λ nodes may be: a cubic spline along Λ at 1/8, 1/16, 1/32 decade.

Where the rising species is a minority of the feed (c0 ≳ 0.6 for the small species' feed),
I_d turns sharply towards 1 at Λ ≈ 1–3 and high Pe. Along Λ ∈ [0.3, 30] at five such (Pe, c0),
a not-a-knot cubic spline in log10 Λ through ``Grid.stiff()`` extrapolated solves (the table's
nodes; the nodes on the table's lattice, ``k · h`` decades) against direct solves of the same
grid at 200 points: the worst difference per spacing h and where it is. It is the Λ axis'
interpolation error (and the nodes' own irregularity in Λ), not the grid's error.

    python benchmarks/lam_spacing.py [--out results/lam_spacing.md]
"""

from __future__ import annotations

import argparse

import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out
from feed_nodes import solve
from scipy.interpolate import CubicSpline

CUTS = ((861.0, 0.75), (1000.0, 0.9), (300.0, 0.8), (1000.0, 0.6), (100.0, 0.85))
SPACINGS = (1 / 8, 1 / 16, 1 / 32)
SPAN = (np.log10(0.3), np.log10(30.0))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    points = np.linspace(*SPAN, 200)
    header = " | ".join(f"1/{round(1 / h)} decade" for h in SPACINGS)
    lines = ["# Λ spacing of the table: a spline along Λ against direct solves", "",
             f"Solver fingerprint {solver_fingerprint()}. Worst |spline − direct solve| over 200 "
             "points of Λ ∈ [0.3, 30] (uniform in log10 Λ) and the Λ where it is, "
             "`Grid.stiff()` with `richardson=True` for both.", "",
             f"| (Pe, c0) | {header} |", "|---|" + "---|" * len(SPACINGS)]
    for pe, c0 in CUTS:
        direct = solve(10.0 ** points, pe, c0)
        cells = []
        for h in SPACINGS:
            nodes = h * np.arange(np.floor(SPAN[0] / h) - 2, np.ceil(SPAN[1] / h) + 3)
            spline = CubicSpline(nodes, solve(10.0 ** nodes, pe, c0), bc_type="not-a-knot")
            error = np.abs(spline(points) - direct)
            cells.append(f"{error.max():.1e} (Λ = {10.0 ** points[error.argmax()]:.2f})")
        lines.append(f"| ({pe:g}, {c0:g}) | " + " | ".join(cells) + " |")
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
