"""I_d over the (Λ, Pe) plane from a table of converged solves (an experiment, not the library).

I_d at one feed depends on (Λ, Pe) alone, smoothly in their logarithms. This script tabulates
it once on a log-spaced lattice with ``Grid.stiff()`` extrapolated against its half grid
(``richardson=True``; within 6.5e-4 of the plane's reference on the 40 × 40 plane), fits a
tensor-product cubic spline through the nodes in (log10 Λ, log10 Pe) (SciPy's
``RectBivariateSpline``, interpolating: s = 0), and reads I_d, ∂I_d/∂Λ and ∂I_d/∂Pe off the
spline at the points of the stored plane references of ``plane.py`` (12 × 12 with converged
derivatives, 40 × 40 with I_d; neither plane's points are nodes of the lattice). Two
splines: through I_d itself, and through logit I_d (which is nearly linear in the logarithms
where the heap is mixed or fully segregated).

The lattice: spacing ``--spacing`` decades, over Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3] widened by
two spacings on each side (so that the spline's end conditions act outside the plane); c0 =
0.5 (``--feed-axis``: also 0.1 … 0.9, see :func:`feed_axis`). The tables are stored in
``benchmarks/results/table_route_<spacing>[_c0_<c0>].npz`` and reused.
Times: the spline's evaluation of the 40 × 40 points against the default grid's batched solve
of the same points (``segjax.intensity``, compiled), least of 5, in the same run.

    python benchmarks/table_route.py                     # spacing 1/8 decade (≈ 75 s table)
    python benchmarks/table_route.py --spacing 0.0625    # 1/16 decade (≈ 3 min table)
    python benchmarks/table_route.py --feed-axis         # and the feed as a third axis
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out, share
from _plane import LAM_RANGE, PE_RANGE
from _timing import least_time
from scipy.interpolate import RectBivariateSpline

import segjax
from segjax import Grid

C0 = 0.5
RESULTS = Path(__file__).resolve().parent / "results"
LN10 = np.log(10.0)
FEED_RANGE = (0.1, 0.9)  # the feed nodes of --feed-axis span this, --feed-step apart


def feed_nodes(step):
    """The feeds of the third axis: ``FEED_RANGE`` in steps of ``step``."""
    count = round((FEED_RANGE[1] - FEED_RANGE[0]) / step) + 1
    return np.round(np.linspace(*FEED_RANGE, count), 10)


def lattice(spacing):
    """The nodes' log10 Λ and log10 Pe: the plane widened by two spacings on each side."""
    pad = 2 * spacing

    def axis(low, high):
        start, stop = np.log10(low) - pad, np.log10(high) + pad
        return start + spacing * np.arange(round((stop - start) / spacing) + 1)

    return axis(*LAM_RANGE), axis(*PE_RANGE)


def build_table(spacing, path, c0=C0):
    """The table at ``c0`` on :func:`lattice` (``spacing``), solved now and stored at ``path``."""
    return solve_lattice(*lattice(spacing), path, c0=c0)


def solve_lattice(log_lam, log_pe, path, c0=C0):
    """I_d of ``Grid.stiff()`` extrapolated (``richardson=True``) at every (log10 Λ, log10 Pe)
    of the two axes, at feed ``c0``, stored at ``path`` (with its time and solver fingerprint)."""
    lam, pe = (10.0 ** a for a in np.meshgrid(log_lam, log_pe, indexing="ij"))
    lam, pe = lam.ravel(), pe.ravel()
    grid = Grid.stiff()
    start, values = time.perf_counter(), []
    for k in range(0, lam.size, 64):  # slices: the batch stays within memory
        values.append(np.asarray(segjax.intensity(lam[k:k + 64], pe[k:k + 64], c0=c0, grid=grid,
                                                  richardson=True, warn=False)))
        print(f"table: {min(k + 64, lam.size)} of {lam.size} nodes, "
              f"{time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    seconds = time.perf_counter() - start
    np.savez(path, log_lam=log_lam, log_pe=log_pe,
             intensity=np.concatenate(values).reshape(log_lam.size, log_pe.size),
             seconds=seconds, fingerprint=solver_fingerprint(), c0=c0)
    return np.load(path)


class TableSpline:
    """I_d and its derivatives in Λ and Pe off a spline through the table (of I_d itself, or
    of logit I_d)."""

    def __init__(self, table, logit):
        values = np.asarray(table["intensity"])
        self.logit = logit
        if logit:
            values = np.clip(values, 1e-300, 1.0 - 1e-15)
            values = np.log(values / (1.0 - values))
        self.spline = RectBivariateSpline(table["log_lam"], table["log_pe"], values, kx=3, ky=3,
                                          s=0)

    def __call__(self, lam, pe):
        x, y = np.log10(lam), np.log10(pe)
        value = self.spline.ev(x, y)
        dx, dy = self.spline.ev(x, y, dx=1), self.spline.ev(x, y, dy=1)
        if self.logit:
            value = 1.0 / (1.0 + np.exp(-value))
            dx, dy = dx * value * (1.0 - value), dy * value * (1.0 - value)
        return value, dx / (lam * LN10), dy / (pe * LN10)


def compare(spline, reference):
    value, d_lam, d_pe = spline(reference["lam"], reference["pe"])
    error = np.abs(value - reference["intensity"])
    row = dict(within=np.mean(error <= 1e-3), worst=error.max(), median=np.median(error),
               at=(reference["lam"][np.argmax(error)], reference["pe"][np.argmax(error)]))
    known = np.isfinite(reference["d_pe"])  # none on the 40 × 40 plane (I_d only)
    for name, mine in (("d_lam", d_lam), ("d_pe", d_pe)) if known.any() else ():
        true = reference[name][known]
        relative = np.abs(mine[known] - true) / np.abs(true)
        row[name] = (relative.max(), np.mean(relative <= 0.02),
                     int(np.sum(np.abs(mine[known]) < 1e-3 * np.abs(true))),
                     int(np.sum(np.sign(mine[known]) != np.sign(true))))
    row["known"] = int(known.sum())
    return row


def feed_axis(spacing, base_table, step=0.1, samples=192, seed=0):
    """The feed as a third axis: a table per feed of :func:`feed_nodes` (each made as the
    c0 = 0.5 one and stored beside it), each read off its spline at the point's (Λ, Pe), then a
    cubic spline in c0 through those values; against direct solves on the tables' own grid
    (``Grid.stiff()``, ``richardson=True``) at ``samples`` random points of the plane with
    c0 uniform in [0.1, 0.9], off the feed nodes. This measures what the third axis adds
    to the nodes' own errors, not those errors (there is no converged reference at other
    feeds)."""
    from scipy.interpolate import CubicSpline

    feeds = feed_nodes(step)
    tables, seconds = [], 0.0
    for c0 in feeds:
        path = RESULTS / f"table_route_{spacing:g}_c0_{c0:g}.npz"
        table = (base_table if c0 == C0 else
                 np.load(path) if path.exists() else build_table(spacing, path, c0=c0))
        tables.append(TableSpline(table, logit=False))
        seconds += float(table["seconds"])
    rng = np.random.default_rng(seed)
    lam = 10.0 ** rng.uniform(*np.log10(LAM_RANGE), samples)
    pe = 10.0 ** rng.uniform(*np.log10(PE_RANGE), samples)
    c0 = rng.uniform(feeds[0], feeds[-1], samples)
    across = np.stack([spline(lam, pe)[0] for spline in tables])  # (feeds, samples)
    read = np.array([CubicSpline(feeds, across[:, k])(c0[k]) for k in range(samples)])
    direct = np.concatenate([np.asarray(segjax.intensity(
        lam[k:k + 64], pe[k:k + 64], c0=c0[k:k + 64], grid=Grid.stiff(), richardson=True,
        warn=False)) for k in range(0, samples, 64)])
    error = np.abs(read - direct)
    worst = int(np.argmax(error))
    return [f"The feed as a third axis: tables at c0 = {', '.join(f'{c:g}' for c in feeds)} "
            f"({seconds:.0f} s of solves in all), a cubic spline in c0 through their values; "
            f"against direct solves on the same grid at {samples} random points of the plane, "
            f"c0 uniform in [{feeds[0]:g}, {feeds[-1]:g}] (seed {seed}): within 1e-3 at "
            f"{share(np.mean(error <= 1e-3))}, worst {error[worst]:.1e} at (Λ, Pe, c0) = "
            f"({lam[worst]:.3g}, {pe[worst]:.3g}, {c0[worst]:.3f}), median "
            f"{np.median(error):.1e}; within 1e-4 at {share(np.mean(error <= 1e-4))}."]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacing", type=float, default=0.125,
                        help="the lattice's spacing in decades of Λ and Pe (0.125)")
    parser.add_argument("--feed-axis", action="store_true",
                        help="also tables at c0 = 0.1 … 0.9 and a cubic spline in c0 through "
                             "them, against direct solves (≈ 10 min more at 1/8 decade)")
    parser.add_argument("--feed-step", type=float, default=0.1,
                        help="the feed nodes' spacing with --feed-axis (0.1; 0.05 adds eight "
                             "tables)")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    if not 0.01 <= args.spacing <= 0.5:
        parser.error(f"--spacing must be in [0.01, 0.5] decades; got {args.spacing}")
    steps = (FEED_RANGE[1] - FEED_RANGE[0]) / args.feed_step
    if not 0.01 <= args.feed_step <= 0.4 or abs(steps - round(steps)) > 1e-9:
        parser.error(f"--feed-step must divide 0.8 into whole steps within [0.01, 0.4]; got "
                     f"{args.feed_step}")
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"table_route_{args.spacing:g}.npz"
    table = np.load(path) if path.exists() else build_table(args.spacing, path)
    references = {size: dict(np.load(RESULTS / f"plane_reference_{size}.npz"))
                  for size in (12, 40)}
    splines = {"spline through I_d": TableSpline(table, logit=False),
               "spline through logit I_d": TableSpline(table, logit=True)}
    shape = table["intensity"].shape
    lines = [f"# I_d from a table of converged solves, c0 = {C0}", "",
             f"Solver fingerprint {solver_fingerprint()}; table of {shape[0]} × {shape[1]} nodes "
             f"({args.spacing:g} decade apart; `Grid.stiff()` with `richardson=True`), made in "
             f"{float(table['seconds']):.0f} s at fingerprint {table['fingerprint']}. I_d "
             "columns: the 40 × 40 plane and, in brackets, the 12 × 12 one, against their "
             "stored references (`plane.py`); derivative columns: the 12 × 12 plane, over the "
             f"{references[12]['d_pe'][np.isfinite(references[12]['d_pe'])].size} points with "
             "converged reference derivatives ('lost': below 1e-3 of the reference).", "",
             "| interpolant | ΔI_d ≤ 1e-3 | worst ΔI_d (at Λ, Pe) | median ΔI_d "
             "| ∂/∂Λ within 2 % / worst / lost / wrong sign "
             "| ∂/∂Pe within 2 % / worst / lost / wrong sign |",
             "|---|---|---|---|---|---|"]
    for label, spline in splines.items():
        big, small = compare(spline, references[40]), compare(spline, references[12])
        derivative = [f"{share(s[1])} / {s[0]:.2g} / {s[2]} / {s[3]}"
                      for s in (small["d_lam"], small["d_pe"])]
        lines.append(f"| {label} | {share(big['within'])} ({share(small['within'])}) | "
                     f"{big['worst']:.1e} ({big['at'][0]:.3g}, {big['at'][1]:.3g}) "
                     f"({small['worst']:.1e}) | {big['median']:.1e} ({small['median']:.1e}) | "
                     f"{derivative[0]} | {derivative[1]} |")
    lam, pe = references[40]["lam"], references[40]["pe"]
    grid = Grid()
    solve = jax.jit(lambda a, b: segjax.intensity(a, b, c0=C0, grid=grid, warn=False))
    solve_seconds = least_time(lambda: solve(lam, pe))
    spline = splines["spline through I_d"]
    spline_seconds = least_time(lambda: spline(lam, pe))
    per_point = lam.size
    lines += ["", f"Time over the {per_point} points of the 40 × 40 plane (least of 5, this "
              f"run): the default grid's batched solve {1e3 * solve_seconds / per_point:.3g} "
              "ms per point; the spline's I_d and both derivatives "
              f"{1e6 * spline_seconds / per_point:.3g} µs per point."]
    if args.feed_axis:
        lines += ["", *feed_axis(args.spacing, table, step=args.feed_step)]
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
