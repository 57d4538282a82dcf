"""The cost of one eager call of ``segjax.tabulated_intensity`` (not under ``jax.jit``): the
input checks, the dispatch and the spline, per call and per point, at 1, 1600 and 160 000
points (least of 50 calls after a compiling one; c0 = 0.5, arrays of Λ and Pe).

    python benchmarks/bench_table_call.py [--out results/table_call.md]
"""

from __future__ import annotations

import argparse

import jax
import numpy as np
from _output import add_out_options, emit, refuse_existing_out
from _timing import least_time

import segjax


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    lines = ["# One eager call of `tabulated_intensity`", "",
             f"On {jax.devices()[0].platform}; least of 50 calls after a compiling one.", "",
             "| points | µs per call | µs per point |", "|---|---|---|"]
    for count in (1, 1600, 160_000):
        lam = 10.0 ** np.linspace(-2.0, 2.0, count)
        pe = 10.0 ** np.linspace(0.0, 3.0, count)
        seconds = least_time(lambda lam=lam, pe=pe: segjax.tabulated_intensity(lam, pe),
                             repeats=50)
        lines.append(f"| {count} | {1e6 * seconds:.1f} | {1e6 * seconds / count:.3g} |")
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
