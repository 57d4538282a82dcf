"""Error against run time of a phase map: read off the table (``table=True``), solved on the
default grid, and refined to 1e-3 on the ladder.

Over the 40 × 40 (Λ, Pe) plane at c0 = 0.5, against the stored converged references of
``plane.py``: for each way to the map, the share of points resolved, the share within 1e-3
of the reference, the worst error, the points marked resolved yet off by more than 1e-3 plus
the reference's own uncertainty (silent), and the wall time of a first call in this process
(compiling included) and of a second one. Then the same for a wider plane, Λ ∈ [1e-3, 1e3] ×
Pe ∈ [0.1, 1e4] (no reference there): how many points the table reads and the time.

    python benchmarks/phase_table.py [--out results/phase_table.md]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out, share

import segjax
from segjax import plotting

RESULTS = Path(__file__).resolve().parent / "results"


def timed(call):
    start = time.perf_counter()
    result = call()
    return result, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    reference = dict(np.load(RESULTS / "plane_reference_40.npz"))
    lam, pe = np.unique(reference["lam"]), np.unique(reference["pe"])
    index = {(float(a), float(b)): k for k, (a, b) in
             enumerate(zip(reference["lam"].ravel(), reference["pe"].ravel(), strict=True))}
    ll, pp = np.meshgrid(lam, pe)
    at = np.array([index[(float(a), float(b))] for a, b in zip(ll.ravel(), pp.ravel(),
                                                                strict=True)])
    true = reference["intensity"].ravel()[at].reshape(ll.shape)
    uncertainty = reference["uncertainty"].ravel()[at].reshape(ll.shape)
    variants = {
        "`table=True`": dict(table=True),
        "default grid `Grid()`": dict(),
        "`refine=True` (default grid, then the ladder)": dict(refine=True),
    }
    rows = []
    for label, options in variants.items():
        def call(options=options):
            return segjax.phase_map("lam", lam, "pe", pe, progress=False, **options)
        m, first = timed(call)
        _, second = timed(call)
        error = np.abs(m.intensity - true)
        silent = int(np.sum(m.resolved & (error > 1e-3 + uncertainty)))
        rows.append(f"| {label} | {share(np.mean(m.resolved))} | {share(np.mean(error <= 1e-3))} "
                    f"| {error.max():.1e} | {silent} | {first:.2f} | {second:.3f} |")
    wide = (np.geomspace(1e-3, 1e3, 40), np.geomspace(0.1, 1e4, 40))
    wide_rows = []
    for label, options in (("`table=True`", dict(table=True)), ("default grid", dict())):
        def call(options=options):
            return segjax.phase_map("lam", wide[0], "pe", wide[1], progress=False, **options)
        m, first = timed(call)
        _, second = timed(call)
        wide_rows.append(f"| {label} | {int(np.sum(m.status.tabulated))} | "
                         f"{share(np.mean(m.resolved))} | {first:.2f} | {second:.3f} |")
    figure_rows = []
    for label, options in (("`table=True` (the default)", dict()),
                           ("`table=False`", dict(table=False))):
        _, seconds = timed(lambda options=options: plotting.figure_lambda_pe(**options))
        figure_rows.append(f"| {label} | {seconds:.2f} |")
    lines = [
        "# Error against run time of a phase map: the table, the default grid, refinement", "",
        f"Solver fingerprint {solver_fingerprint()}; {jax.devices()[0].device_kind}, one "
        "process; times are wall seconds of one call each (first: compiling included, in the "
        "order of the rows; second: the same call again).", "",
        "## The 40 × 40 (Λ, Pe) plane, c0 = 0.5, against its converged references", "",
        "| map | resolved | within 1e-3 | worst error | silent | first call, s | "
        "second call, s |", "|---|---|---|---|---|---|---|", *rows, "",
        "## A wider plane, Λ ∈ [1e-3, 1e3] × Pe ∈ [0.1, 1e4], 40 × 40 (no reference)", "",
        "| map | points off the table | resolved | first call, s | second call, s |",
        "|---|---|---|---|---|", *wide_rows, "",
        "## `plotting.figure_lambda_pe()` (40 × 40, refined where solved)", "",
        "| figure | s (one call, after the maps above) |", "|---|---|", *figure_rows]
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
