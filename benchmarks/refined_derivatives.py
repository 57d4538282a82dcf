"""∂I_d/∂Λ and ∂I_d/∂Pe refined to a relative tolerance, against converged derivatives.

Points: the (Λ, Pe) plane of ``benchmarks/plane.py`` and its stored reference
(``plane_reference_<size>.npz``: converged I_d and, where its grid resolves them, converged
derivatives), and five stiff cases with converged ∂I_d/∂Pe (refinement with Richardson
extrapolation). Rows, in one run:

- the default grid (forward mode; accepted where its status says resolved);
- ``Grid.stiff()`` at every point (its status);
- ``segjax.refined_intensity(..., derivatives=True)``: the derivatives on the grid that gave
  I_d within 1e-3;
- ``segjax.refined_intensity(..., derivative_tolerance=0.02)``: climbing until the
  derivatives' estimates are within 2 % as well.

Columns: the share accepted (I_d and, for the last row, the derivatives), over the points
with known reference derivatives the share with both derivatives within 2 %, the worst
relative errors, 'silent' points (accepted, yet a derivative more than 2 % off and more than
1e-4 off in p ∂I_d/∂p), derivatives lost (below 1e-3 of the reference), wall time.

    python benchmarks/refined_derivatives.py --size 12 \
        --out benchmarks/results/refined_derivatives_12.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out

import segjax
from segjax import Grid
from segjax._refined_derivatives import LOG_DERIVATIVE_FLOOR, derivatives_on

jax.config.update("jax_enable_x64", True)

RESULTS = Path(__file__).resolve().parent / "results"
TOLERANCE = 0.02
STIFF = {(0.3, 200.0): 2.125e-4, (1.0, 300.0): 3.58e-5, (0.1, 1000.0): 1.82e-5,
         (3.0, 50.0): 6.97e-4, (30.0, 10.0): 1.209e-3}
"""Converged ∂I_d/∂Pe at five stiff cases."""


def off(d_lam, d_pe, reference):
    """Relative errors of both derivatives against the reference, and where one of them is
    off by more than the tolerance and by more than the floor in p ∂I_d/∂p."""
    rel_lam = np.abs(d_lam - reference["d_lam"]) / np.abs(reference["d_lam"])
    rel_pe = np.abs(d_pe - reference["d_pe"]) / np.abs(reference["d_pe"])
    log_lam = np.abs(d_lam - reference["d_lam"]) * reference["lam"]
    log_pe = np.abs(d_pe - reference["d_pe"]) * reference["pe"]
    bad = (((rel_lam > TOLERANCE) & (log_lam > LOG_DERIVATIVE_FLOOR))
           | ((rel_pe > TOLERANCE) & (log_pe > LOG_DERIVATIVE_FLOOR)))
    return rel_lam, rel_pe, bad


def relative_estimate(error, value) -> str:
    """An estimate relative to its derivative, or 'status' where none was made (NaN)."""
    return "status" if not np.isfinite(error) else f"{error / abs(value):.2%}"


def row(label, d_lam, d_pe, accepted, reference, known, seconds):
    rel_lam, rel_pe, bad = off(d_lam, d_pe, reference)
    within = (rel_lam <= TOLERANCE) & (rel_pe <= TOLERANCE)
    lost = (np.abs(d_lam) < 1e-3 * np.abs(reference["d_lam"])) | (
        np.abs(d_pe) < 1e-3 * np.abs(reference["d_pe"]))
    silent = accepted & known & bad
    return (f"| {label} | {accepted.mean():.1%} | {within[known].mean():.1%} | "
            f"{rel_lam[known].max():.2g} | {rel_pe[known].max():.2g} | {int(silent.sum())} | "
            f"{int((lost & known).sum())} | {seconds:.0f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=12)
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    path = RESULTS / f"plane_reference_{args.size}.npz"
    if not path.exists():
        parser.error(f"no reference {path}: run `python benchmarks/plane.py --size {args.size}` "
                     "first (with derivatives)")
    reference = dict(np.load(path))
    lam, pe = reference["lam"], reference["pe"]
    known = np.isfinite(reference["d_lam"]) & np.isfinite(reference["d_pe"])
    if not known.any():
        parser.error(f"{path} holds no derivatives: make it without --no-derivatives")
    lines = [f"# ∂I_d/∂Λ, ∂I_d/∂Pe refined to {TOLERANCE:.0%}: the {args.size} × {args.size} "
             "(Λ, Pe) plane, c0 = 0.5", "",
             f"`python benchmarks/refined_derivatives.py --size {args.size}`. Solver "
             f"fingerprint {solver_fingerprint()}; reference `{reference['command']}` "
             f"(fingerprint {reference['fingerprint']}), derivatives known at "
             f"{int(known.sum())} of {lam.size} points. 'within 2 %', worst errors: over "
             "those points. 'silent': accepted, yet a derivative off by more than 2 % and by "
             f"more than {LOG_DERIVATIVE_FLOOR:g} in p ∂I_d/∂p. 'lost': below 1e-3 of the "
             "reference. Shared 2-core CPU, first calls (compilation included): times are "
             "comparable within this table only.", "",
             "| variant | accepted | within 2 % | worst rel. err ∂/∂Λ | worst rel. err ∂/∂Pe "
             "| silent | lost | s |", "|---|---|---|---|---|---|---|---|"]

    for label, grid in (("default grid, 96 × 48 (status)", Grid()),
                        ("Grid.stiff() at every point (status)", Grid.stiff())):
        start = time.perf_counter()
        _, status, d_lam, d_pe = derivatives_on(grid, lam, pe, 0.5)
        seconds = time.perf_counter() - start
        lines.append(row(label, d_lam, d_pe, np.asarray(status.resolved), reference, known,
                         seconds))
    results = {}
    for label, options in (("refined_intensity(derivatives=True): I_d's grid",
                            dict(derivatives=True)),
                           (f"refined_intensity(derivative_tolerance={TOLERANCE:g})",
                            dict(derivative_tolerance=TOLERANCE))):
        start = time.perf_counter()
        r = segjax.refined_intensity(lam, pe, **options)
        seconds = time.perf_counter() - start
        results[label] = r
        counts = np.bincount(r.level, minlength=len(r.grids))
        lines.append(row(f"{label}; points per grid {' / '.join(map(str, counts))}", r.d_lam,
                         r.d_pe, r.resolved, reference, known, seconds))
    r = results[f"refined_intensity(derivative_tolerance={TOLERANCE:g})"]
    estimated = np.isfinite(r.d_pe_error)
    miss = np.abs(r.d_pe - reference["d_pe"])
    under = estimated & known & (miss > r.d_pe_error)
    worst_under = (miss[under] / np.abs(reference["d_pe"][under])).max() if under.any() else 0.0
    lines += ["", f"With the derivative tolerance: {int(estimated.sum())} points carry "
              f"estimates; at {int(under.sum())} of the {int((estimated & known).sum())} with "
              "a known reference the ∂I_d/∂Pe estimate is below its error (the largest such "
              f"error {worst_under:.2%} "
              "relative)."]
    rel_lam, rel_pe, bad = off(r.d_lam, r.d_pe, reference)
    for j in np.nonzero(r.resolved & known & bad)[0]:
        g = r.grids[int(r.level[j])]
        lines.append(
            f"Silent: (Λ, Pe) = ({lam[j]:.3g}, {pe[j]:.3g}) on {g.num_x} × {g.num_z}: "
            f"∂I_d/∂Λ off by {rel_lam[j]:.2%} (estimate "
            f"{relative_estimate(r.d_lam_error[j], r.d_lam[j])}), ∂I_d/∂Pe by "
            f"{rel_pe[j]:.2%} (estimate {relative_estimate(r.d_pe_error[j], r.d_pe[j])}).")
    lines += ["",
              "Five stiff cases (∂I_d/∂Pe, relative error to the converged value):", "",
              "| (Λ, Pe) | default grid | I_d's grid | with the derivative tolerance "
              "| its estimate | grid |", "|---|---|---|---|---|---|"]
    cases = np.array(list(STIFF))
    converged = np.array(list(STIFF.values()))
    _, _, _, default_pe = derivatives_on(Grid(), cases[:, 0], cases[:, 1], 0.5)
    plain = segjax.refined_intensity(cases[:, 0], cases[:, 1], derivatives=True)
    tight = segjax.refined_intensity(cases[:, 0], cases[:, 1],
                                     derivative_tolerance=TOLERANCE)
    for j, (a, b) in enumerate(STIFF):
        g = tight.grids[int(tight.level[j])]
        lines.append(f"| ({a:g}, {b:g}) | {default_pe[j] / converged[j] - 1:+.1%} | "
                     f"{plain.d_pe[j] / converged[j] - 1:+.2%} | "
                     f"{tight.d_pe[j] / converged[j] - 1:+.2%} | "
                     f"{relative_estimate(tight.d_pe_error[j], tight.d_pe[j])} | "
                     f"{g.num_x} × {g.num_z} |")
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
