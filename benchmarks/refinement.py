"""A (Λ, Pe) map refined to a tolerance (``phase_map(..., refine=True)``), against the reference.

The plane of ``benchmarks/plane.py`` (Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], ``--size`` points per
axis, c0 = 0.5) and its stored converged reference (``plane_reference_<size>.npz``, made by
``plane.py``). Rows, all in one run on the same machine:

- the default grid alone (``status.resolved`` as its acceptance);
- ``Grid.stiff()`` at every point (its status, or 3 |I − I_half| ≤ tolerance as acceptance);
- the refined map: the default grid, then the ladder 512 × 64 → ``Grid.stiff()`` →
  2048 × 256 → 4096 × 512 at the points not yet accepted (``segjax._refine``).

Columns: the share of points accepted ('resolved' for the map), the share within the tolerance
(``--tolerance``, 1e-3) of the reference, the worst |ΔI_d|, 'silent' points (accepted, yet
|ΔI_d| > tolerance + the reference's own uncertainty), the worst ratio true error / estimate
where the true error exceeds the tolerance,
the points solved on each rung, and the wall time of the whole map (one run, compile
included and excluded: a second run of the same map compiles nothing).

    python benchmarks/refinement.py --size 40 --out benchmarks/results/refinement_40.md
    python benchmarks/refinement.py --size 40 --tolerance 3e-4 \
        --out benchmarks/results/refinement_40_3e-4.md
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
from segjax._refine import default_ladder, error_estimate

jax.config.update("jax_enable_x64", True)

RESULTS = Path(__file__).resolve().parent / "results"


def run_map(lam_axis, pe_axis, *, grid, refine, tolerance):
    start = time.perf_counter()
    m = segjax.phase_map("lam", lam_axis, "pe", pe_axis, grid=grid, refine=refine,
                         tolerance=tolerance, progress=False)
    return m, time.perf_counter() - start


def row(label, value, accepted, reference, seconds, warm, tolerance, counts="–",
        ratio=np.nan):
    error = np.abs(value - reference["intensity"])
    silent = accepted & (error > tolerance + reference["uncertainty"])
    n = value.size
    return (f"| {label} | {accepted.mean():.1%} | {np.mean(error <= tolerance):.1%} | "
            f"{error.max():.1e} | {int(silent.sum())} | "
            f"{'–' if not np.isfinite(ratio) else f'{ratio:.2f}'} | {counts} | "
            f"{seconds:.1f} | {warm:.1f} | {1e3 * warm / n:.2f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=40)
    parser.add_argument("--tolerance", type=float, default=1e-3)
    add_out_options(parser)
    args = parser.parse_args()
    tolerance = args.tolerance
    refuse_existing_out(parser, args)
    path = RESULTS / f"plane_reference_{args.size}.npz"
    if not path.exists():
        parser.error(f"no reference {path}: run `python benchmarks/plane.py --size {args.size} "
                     "--reference-only --no-derivatives` first")
    reference = dict(np.load(path))
    size = args.size
    lam = reference["lam"].reshape(size, size)
    pe = reference["pe"].reshape(size, size)
    lam_axis, pe_axis = lam[:, 0], pe[0]
    # the reference is ordered (Λ, Pe) → map arrays are (Pe rows, Λ columns)
    as_map = {k: (v.reshape(size, size).T if np.ndim(v) == 1 and v.size == size**2 else v)
              for k, v in reference.items()}

    lines = [f"# A (Λ, Pe) map refined to {tolerance:g}, {size} × {size}, c0 = 0.5", "",
             f"`python benchmarks/refinement.py --size {size} --tolerance {tolerance:g}`.",
             "",
             f"Solver fingerprint {solver_fingerprint()}; reference `{reference['command']}` "
             f"(fingerprint {reference['fingerprint']}). Shared 2-core CPU, one device: "
             "times are comparable within this table only. 'accepted': status.resolved "
             "(for the refined map only at a tolerance ≥ 1e-3), or an estimate (2 or "
             "3 × max(|I_k − I_(k−1)|, |I_(k−1) − I_(k−2)| / 8), segjax._refine) within "
             "the tolerance. 'silent': accepted, "
             "yet |ΔI_d| > tolerance + the reference's uncertainty. 'error / estimate': the "
             "worst ratio over the points with an estimate where |ΔI_d| > tolerance (below "
             "1: the estimate bounds the error there). 'first run' includes compilation; "
             "'second run' is the same map again.", "",
             f"| variant | accepted | ΔI_d ≤ {tolerance:g} | worst ΔI_d | silent "
             "| error / estimate "
             "| points per rung | s, first run | s, second run | ms / point |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    options = dict(grid=Grid(), tolerance=tolerance)
    base, first = run_map(lam_axis, pe_axis, refine=False, **options)
    _, warm = run_map(lam_axis, pe_axis, refine=False, **options)
    lines.append(row("default grid, 96 × 48", base.intensity, base.resolved, as_map, first,
                     warm, tolerance))

    stiff = Grid.stiff()
    def stiff_everywhere():
        value, status = segjax.intensity(lam.T, pe.T, grid=stiff, warn=False,
                                         return_status=True)
        half = segjax.intensity(lam.T, pe.T, grid=stiff.coarsened(), warn=False)
        return np.asarray(value), np.asarray(status.resolved), np.asarray(half)

    start = time.perf_counter()
    stiff_everywhere()
    stiff_seconds = time.perf_counter() - start
    start = time.perf_counter()
    value, resolved, half = stiff_everywhere()
    stiff_warm = time.perf_counter() - start
    estimate = error_estimate(value, half)  # two grids: 3 |I − I_half|
    accepted = resolved | (estimate <= tolerance)
    error = np.abs(value - as_map["intensity"])
    big = error > tolerance
    ratio = float(np.max(error[big] / estimate[big])) if big.any() else np.nan
    lines.append(row("Grid.stiff() and its half grid at every point", value, accepted, as_map,
                     stiff_seconds, stiff_warm, tolerance, ratio=ratio))

    refined, first = run_map(lam_axis, pe_axis, refine=True, **options)
    again, warm = run_map(lam_axis, pe_axis, refine=True, **options)
    assert np.array_equal(again.intensity, refined.intensity)
    counts = " / ".join(str(int(np.sum(refined.level >= k)))
                        for k in range(1, len(refined.grids) + 1))
    error = np.abs(refined.intensity - as_map["intensity"])
    big = (error > tolerance) & (refined.level > 0)  # the points that carry an estimate
    ratio = float(np.max(error[big] / refined.error[big])) if big.any() else np.nan
    ladder = " → ".join(f"{g.num_x} × {g.num_z}" for g in default_ladder())
    lines.append(row(f"default, refined on {ladder}",
                     refined.intensity, refined.resolved, as_map, first, warm, tolerance,
                     counts, ratio))
    lines += ["", "The refined points of the map (their error against the reference, and "
              "where the estimate was below it), per grid:", "",
              "| grid | points that ended there | worst ΔI_d | at (Λ, Pe) "
              "| estimate below the error | worst error there |", "|---|---|---|---|---|---|"]
    for k, grid in enumerate(refined.grids, start=1):
        on = refined.level == k
        if not on.any():
            continue
        j, i = np.unravel_index(np.argmax(np.where(on, error, -1.0)), error.shape)
        short = on & (error > refined.error)
        lines.append(f"| {grid.num_x} × {grid.num_z} | {int(on.sum())} | {error[j, i]:.1e} | "
                     f"({lam_axis[i]:.3g}, {pe_axis[j]:.3g}) | {int(short.sum())} | "
                     f"{(error[short].max() if short.any() else 0.0):.1e} |")
    left = ~refined.resolved
    lines += ["", f"Points left not accepted by the refined map: {int(left.sum())} of "
              f"{left.size}"]
    for j, i in zip(*np.nonzero(left), strict=True):
        lines.append(f"- Λ = {lam_axis[i]:.3g}, Pe = {pe_axis[j]:.3g}: I_d = "
                     f"{refined.intensity[j, i]:.5f}, estimate {refined.error[j, i]:.1e}, "
                     f"true error {error[j, i]:.1e} (reference uncertainty "
                     f"{as_map['uncertainty'][j, i]:.1e})")
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
