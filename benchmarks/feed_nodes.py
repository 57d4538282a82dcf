"""Where to put the feed nodes of the table of I_d: uniform in c0, or uniform in logit c0.

At seven (Λ, Pe) of the plane (the stiff rows of the issue's table and the worst points of
the uniform feed axis of ``table_route.py --feed-axis``), I_d of ``Grid.stiff()`` with
``richardson=True`` (the table's nodes) at n feeds over [0.1, 0.9], either uniform in c0 or
uniform in logit c0 = ln(c0 / (1 − c0)), a not-a-knot cubic spline through them (in c0 or in
logit c0), against direct solves on the same grid at 40 random feeds in [0.1, 0.9] (seed 0).
The difference is the feed axis' interpolation error (and the nodes' own irregularity in c0),
not the grid's error.

    python benchmarks/feed_nodes.py [--out results/feed_nodes.md]
"""

from __future__ import annotations

import argparse

import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out
from scipy.interpolate import CubicSpline

import segjax

POINTS = ((3.165, 969.4), (23.2, 3.26), (0.3, 200.0), (10.0, 1000.0), (1.0, 300.0),
          (100.0, 1000.0), (0.05, 30.0))
COUNTS = (9, 17, 25)


def logit(c0):
    return np.log(c0 / (1.0 - c0))


def solve(lam, pe, c0):
    """I_d of ``Grid.stiff()`` extrapolated against its half grid (the table's nodes), the
    three inputs broadcast against each other (one-dimensional result)."""
    lam, pe, c0 = (a.ravel() for a in np.broadcast_arrays(*(np.asarray(v, float)
                                                             for v in (lam, pe, c0))))
    return np.asarray(segjax.intensity(lam, pe, c0=c0, grid=segjax.Grid.stiff(),
                                       richardson=True, warn=False))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    feeds = np.sort(np.random.default_rng(0).uniform(0.1, 0.9, 40))
    header = " | ".join(f"{n} uniform | {n} in logit" for n in COUNTS)
    lines = ["# Feed nodes of the table: uniform in c0 or in logit c0", "",
             f"Solver fingerprint {solver_fingerprint()}. Worst |spline − direct solve| over 40 "
             "random feeds in [0.1, 0.9] (seed 0), `Grid.stiff()` with `richardson=True` for "
             "both, per (Λ, Pe) and number of feed nodes.", "",
             f"| (Λ, Pe) | {header} |", "|---|" + "---|" * (2 * len(COUNTS))]
    worst = np.zeros(2 * len(COUNTS))
    for lam, pe in POINTS:
        direct = solve(lam, pe, feeds)
        errors = []
        for n in COUNTS:
            uniform = np.linspace(0.1, 0.9, n)
            errors.append(np.abs(CubicSpline(uniform, solve(lam, pe, uniform))(feeds) - direct))
            even = np.linspace(logit(0.1), logit(0.9), n)
            nodes = 1.0 / (1.0 + np.exp(-even))
            errors.append(np.abs(CubicSpline(even, solve(lam, pe, nodes))(logit(feeds))
                                 - direct))
        row = np.array([e.max() for e in errors])
        worst = np.maximum(worst, row)
        lines.append(f"| ({lam:g}, {pe:g}) | " + " | ".join(f"{e:.1e}" for e in row) + " |")
    lines.append("| worst | " + " | ".join(f"**{e:.1e}**" for e in worst) + " |")
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
