"""What the safeguard's fallback region is made of: each scheme on the (Λ, Pe) plane with the
safeguard off, against the same scheme with it.

On the default grid most points off by more than 1e-3 had steps redone by first-order
backward Euler (``docs/measurements.md``). This script asks why those steps were rejected:
for each scheme it solves the plane of ``plane.py`` once with ``Grid(safeguard=False)`` (and
30 Newton iterations per step) and counts the points whose field leaves [0, 1] by more than
1e-9, those whose Newton iteration did not converge at some step (last increment above 1e-6),
and those that leave [0, 1] although every step converged (largest increment below 1e-12: the
step equations have a root outside [0, 1] there, which no number of iterations removes), split
at Λ = 3; then once with the safeguard, counting the points with fallback steps. ΔI_d against
the stored reference of ``plane.py``.

    python benchmarks/fallback_anatomy.py [--size 12] [--out FILE [--overwrite]]

The reference ``benchmarks/results/plane_reference_<size>.npz`` must exist (``plane.py
--reference-only --size N`` makes it).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from _fingerprint import solver_fingerprint
from _output import emit
from _plane import plane_arguments

import segjax

RESULTS = Path(__file__).parent / "results"

SCHEMES = {
    "capped flux, Crank–Nicolson (the default)": {},
    "capped flux, Crank–Nicolson, front stations": dict(grading="front"),
    "fitted flux, backward Euler": dict(flux="fitted", scheme="backward_euler"),
    "fitted flux, TR-BDF2": dict(flux="fitted", scheme="tr_bdf2"),
}

BOUND = 1e-9
UNCONVERGED = 1e-6
CONVERGED = 1e-12
LARGE_LAM = 3.0
BARE_ITERATIONS = 30
"""Newton iterations per step with the safeguard off (the default 8 leave some converging
iterations short of 1e-12)."""


def counts(lam, pe, reference, options):
    """The row of one scheme (module docstring)."""
    start = time.perf_counter()
    bare_grid = segjax.Grid(safeguard=False, newton_iterations=BARE_ITERATIONS, **options)
    bare = segjax.solve(lam, pe, grid=bare_grid)
    violation = np.asarray(bare.status.bound_violation)
    increment = np.asarray(bare.status.newton_increment)
    out = violation > BOUND
    converged = increment < CONVERGED
    large = lam >= LARGE_LAM
    error_bare = np.abs(np.asarray(bare.intensity) - reference)
    guarded = segjax.solve(lam, pe, grid=segjax.Grid(**options))
    error = np.abs(np.asarray(guarded.intensity) - reference)
    fallback = np.asarray(guarded.status.fallback_steps) > 0

    def worst(mask):
        return f"{violation[mask].max():.1e}" if mask.any() else "–"

    root_large, root_small = out & converged & large, out & converged & ~large
    return [
        str(int(out.sum())),
        str(int((increment > UNCONVERGED).sum())),
        f"{int(root_large.sum())} (up to {worst(root_large)})",
        f"{int(root_small.sum())} (up to {worst(root_small)})",
        str(int(np.sum(error_bare <= 1e-3))),
        str(int(fallback.sum())),
        str(int(np.sum(fallback & (error > 1e-3)))),
        str(int(np.sum(error <= 1e-3))),
        f"{time.perf_counter() - start:.0f}",
    ]


def main():
    args, _, _ = plane_arguments(__doc__, 12)
    path = RESULTS / f"plane_reference_{args.size}.npz"
    if not path.exists():
        raise SystemExit(f"{path} does not exist: run `python benchmarks/plane.py "
                         f"--reference-only --size {args.size}` first")
    reference = dict(np.load(path))
    lam, pe, value = reference["lam"], reference["pe"], reference["intensity"]
    header = ("| scheme (96 × 48) | safeguard off: leaves [0, 1] | Newton not converged "
              f"| leaves [0, 1], converged, Λ ≥ {LARGE_LAM:g} | the same, Λ < {LARGE_LAM:g} "
              "| within 1e-3 | safeguard on: points with fallback steps | of them off by > 1e-3 "
              "| within 1e-3 | s |")
    lines = [f"# Why steps fall back: the {args.size} × {args.size} (Λ, Pe) plane, c0 = 0.5", "",
             f"`python benchmarks/fallback_anatomy.py --size {args.size}`. Solver fingerprint "
             f"{solver_fingerprint()}; reference `{reference['command']}`. {lam.size} points. "
             f"'leaves [0, 1]': bound violation above {BOUND:g}; 'not converged': last Newton "
             f"increment above {UNCONVERGED:g} at some step; 'converged': below {CONVERGED:g} at "
             f"every step; {BARE_ITERATIONS} Newton iterations per step with the safeguard off. "
             "Shared 2-core CPU, compilation included.", "", header,
             "|" + "---|" * (header.count("|") - 1)]
    for label, options in SCHEMES.items():
        lines.append(f"| {label} | " + " | ".join(counts(lam, pe, value, options)) + " |")
        print(lines[-1], flush=True)
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
