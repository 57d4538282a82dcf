"""Accuracy, resolution and cost of the solver over the (Λ, Pe) plane the users explore.

The problem (dimensionless): ∂x(u c) + ∂z [w c − Λ h c (1 − c) − (1/Pe) ∂z c] = 0 on
x ∈ [0, 1], z ∈ [−1, 0], c(0, z) = c0 = 0.5; output Danckwerts' I_d of the deposit c(x, −1).
The plane: Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], log-spaced, ``--size`` points per axis.

A converged reference map is computed once and stored in
``benchmarks/results/plane_reference[_N].npz`` with the solver fingerprint and the command that
made it (``--reference-only`` computes only that; an existing reference is reused as long as
its size matches):

- I_d: the Crank–Nicolson scheme on ``Grid.sharp_fronts()`` (8192 × 1024) with the
  quadratic stations shared by every heap (``grading="quadratic"``); the
  difference |I_h − I_2h| to its half grid (4096 × 512) is stored as the reference's own
  uncertainty (a bound on the error of I_h wherever the scheme converges at first order or
  better; it exceeds 1e-4 only where fronts are sharp). A reference of Richardson-extrapolated
  ``Grid.accurate()`` (1024 × 384) solves was off by up to 3e-3 there;
- ∂I_d/∂Λ and ∂I_d/∂Pe: central differences (relative step 1e-3) on ``Grid.sharp_fronts()``,
  stored as NaN (unknown) where that grid's cell Péclet number exceeds 2: its capped flux then
  replaces 1/Pe, and its derivatives are not those of the converged solution.

Then, for each variant in one run (the default grid beside the stations that follow each
heap's front, ``Grid(grading="front")``, at 96 × 48, 72 × 48 and 64 × 48, the fitted-flux TR-BDF2
scheme, and the front stations with z nodes that follow the layer,
``Grid(grading="front", z_grading="interface")``, at 96 × 48 and 384 × 48, the same with
backward Euler on 192 stations extrapolated in x (``richardson=True``, against 96),
``Grid.stiff()``, and ``Grid.stiff()`` extrapolated against its half grid, 512 × 64): the
resolved fraction (``status.resolved``), the worst and median |ΔI_d| over the plane, the
worst relative error of each derivative (``jax.grad`` through the solver) and the number of
points where it is below 1e-3 of the reference (a lost derivative), and the wall time
per solve of the whole plane in one batch (minimum of 3; the machine is shared, so only the
ratio between variants measured in the same run means much).

    python benchmarks/plane.py                  # 12 × 12 (reference ≈ 8 min on 2 cores)
    python benchmarks/plane.py --size 40        # the 40 × 40 map (reference ≈ 1.1 h)
    python benchmarks/plane.py --size 40 --no-derivatives   # I_d only (reference ≈ 20 min)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _fingerprint import solver_fingerprint
from _output import refuse_existing, share
from _plane import plane
from _timing import interleaved_minimum
from _variants import BEFORE, COMPARED, EXTRAPOLATED, FINE_MOVING, STIFF, variants

import segjax
from segjax import Grid

jax.config.update("jax_enable_x64", True)

C0 = 0.5
FD_STEP = 1e-3
RESULTS = Path(__file__).resolve().parent / "results"
FINGERPRINT = solver_fingerprint()

VARIANTS = variants(COMPARED, BEFORE, FINE_MOVING, EXTRAPOLATED, STIFF)


def intensity(lam, pe, grid):
    return np.asarray(segjax.intensity(lam, pe, c0=C0, grid=grid, warn=False))


def compute_reference(size, path, derivatives=True):
    lam, pe = plane(size)
    fine = Grid.sharp_fronts()  # quadratic stations, shared by every heap
    start = time.perf_counter()

    def solve(lam, pe, grid=fine):
        # in slices, so that the batch of a larger plane stays within memory
        values, peclet = [], []
        for k in range(0, lam.size, 64):
            value, status = segjax.intensity(lam[k:k + 64], pe[k:k + 64], c0=C0, grid=grid,
                                             warn=False, return_status=True)
            values.append(np.asarray(value))
            peclet.append(np.asarray(status.cell_peclet))
        return np.concatenate(values), np.concatenate(peclet)

    value_fine, cell_peclet = solve(lam, pe)
    value_half, _ = solve(lam, pe, fine.coarsened())
    if derivatives:
        d_lam = (solve(lam * (1 + FD_STEP), pe)[0]
                 - solve(lam * (1 - FD_STEP), pe)[0]) / (2 * FD_STEP * lam)
        d_pe = (solve(lam, pe * (1 + FD_STEP))[0]
                - solve(lam, pe * (1 - FD_STEP))[0]) / (2 * FD_STEP * pe)
        unknown = cell_peclet > 2.0
    else:  # --no-derivatives: I_d only (a third of the cost)
        d_lam, d_pe = np.zeros_like(lam), np.zeros_like(lam)
        unknown = np.ones(lam.shape, bool)
    d_lam[unknown] = np.nan
    d_pe[unknown] = np.nan
    np.savez(path, lam=lam, pe=pe, intensity=value_fine,
             uncertainty=np.abs(value_fine - value_half), d_lam=d_lam, d_pe=d_pe,
             fingerprint=FINGERPRINT, command=" ".join(["python"] + sys.argv),
             seconds=time.perf_counter() - start)
    print(f"reference stored in {path} ({time.perf_counter() - start:.0f} s)")


def measure(grid, lam, pe, reference, richardson=False):
    lam_j, pe_j = jnp.asarray(lam), jnp.asarray(pe)
    options = dict(c0=C0, grid=grid, warn=False, richardson=richardson)
    value, status = segjax.intensity(lam_j, pe_j, return_status=True, **options)

    def call():
        return segjax.intensity(lam_j, pe_j, **options)

    jax.block_until_ready(call())  # compiled before it is timed
    total = lambda a, b: jnp.sum(segjax.intensity(a, b, **options))  # noqa: E731
    if np.any(np.isfinite(reference["d_pe"])):
        d_lam, d_pe = (np.asarray(d) for d in jax.grad(total, argnums=(0, 1))(lam_j, pe_j))
    else:  # a reference without derivatives
        d_lam = d_pe = np.full(lam.shape, np.nan)
    error = np.abs(np.asarray(value) - reference["intensity"])
    row = dict(resolved=float(np.mean(np.asarray(status.resolved))),
               within=float(np.mean(error <= 1e-3)),
               worst=float(np.max(error)), median=float(np.median(error)),
               call=call)
    for name, mine in (("d_lam", d_lam), ("d_pe", d_pe)):
        # Where the reference's derivative is unknown (NaN: its grid's cell Péclet number
        # exceeds 2) there is nothing to compare with: those points are left out of the
        # derivative columns and counted in the header.
        true = reference[name]
        known = np.isfinite(true)
        relative = np.abs(mine - true)[known] / np.abs(true[known])
        row[name] = float(np.max(relative)) if relative.size else float("nan")
        row[name + "_lost"] = int(np.sum(np.abs(mine[known]) < 1e-3 * np.abs(true[known])))
        row[name + "_within2"] = (float(np.mean(relative <= 0.02)) if relative.size
                                  else float("nan"))
    silent = np.asarray(status.resolved) & (error > 1e-3 + reference["uncertainty"])
    row["silent"] = int(np.sum(silent))
    row["error_map"], row["resolved_map"] = error, np.asarray(status.resolved)
    return row


def draw_maps(rows, lam, pe, size, path):
    """One panel per variant: log10 |ΔI_d| over the plane, the 1e-3 contour, and a cross on
    every point the solver itself reports as not resolved."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from segjax.plotting import cell_edges

    lam_axis, pe_axis = lam.reshape(size, size)[:, 0], pe.reshape(size, size)[0]
    fig, axes = plt.subplots(1, len(rows), figsize=(5.2 * len(rows), 4.4), sharey=True,
                             constrained_layout=True)
    for ax, (label, row) in zip(np.atleast_1d(axes), rows.items(), strict=True):
        error = np.log10(np.maximum(row["error_map"], 1e-7)).reshape(size, size)
        mesh = ax.pcolormesh(cell_edges(lam_axis, log=True), cell_edges(pe_axis, log=True),
                             error.T, cmap="magma_r", vmin=-7, vmax=-1, shading="flat")
        ax.contour(lam_axis, pe_axis, error.T, levels=[-3], colors="w", linewidths=1.5,
                   linestyles="solid")
        unresolved = ~row["resolved_map"]
        ax.scatter(lam[unresolved], pe[unresolved], marker="x", s=12, c="c", lw=0.8,
                   label="status.resolved false")
        ax.set(xscale="log", yscale="log", xlabel="Λ", title=label)
        ax.legend(loc="lower left", fontsize=8)
    np.atleast_1d(axes)[0].set_ylabel("Pe")
    fig.colorbar(mesh, ax=axes, label="log10 |I_d − reference| (white: 1e-3)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=12)
    parser.add_argument("--reference-only", action="store_true")
    parser.add_argument("--no-derivatives", action="store_true",
                        help="a reference of I_d only (no central differences): a third of "
                             "the cost, and no derivative columns")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    RESULTS.mkdir(exist_ok=True)
    ref_path = RESULTS / f"plane_reference_{args.size}.npz"
    if not args.reference_only:
        refuse_existing(parser, [RESULTS / f"plane_{args.size}.md",
                                 RESULTS / f"plane_{args.size}.png"], args.overwrite)
    if not ref_path.exists():
        compute_reference(args.size, ref_path, derivatives=not args.no_derivatives)
    if args.reference_only:
        return
    out = RESULTS / f"plane_{args.size}.md"
    figure = RESULTS / f"plane_{args.size}.png"
    refuse_existing(parser, [out, figure], args.overwrite)
    reference = dict(np.load(ref_path))
    lam, pe = reference["lam"], reference["pe"]
    lines = [f"# The (Λ, Pe) plane, {args.size} × {args.size}, c0 = {C0}", "",
             f"Solver fingerprint {FINGERPRINT}; reference made by `{reference['command']}` "
             f"(fingerprint {reference['fingerprint']}); reference uncertainty "
             f"|I_h − I_2h| on 8192 × 1024: worst {reference['uncertainty'].max():.1e}, "
             f"median {np.median(reference['uncertainty']):.1e}. Shared 2-core CPU: times "
             "are comparable within this table only (least of 3 rounds, each round timing "
             "every variant once). Derivative columns: over the "
             f"{int(np.sum(np.isfinite(reference['d_pe'])))} points where the reference "
             "derivatives are known (cell Péclet ≤ 2 on its grid); 'lost': below 1e-3 of the "
             "reference. 'silent': resolved, yet ΔI_d > 1e-3 + the reference's uncertainty.",
             "",
             "| variant | resolved | ΔI_d ≤ 1e-3 | worst ΔI_d | median ΔI_d | silent "
             "| worst rel. err ∂/∂Λ | within 2 % | lost | worst rel. err ∂/∂Pe | within 2 % "
             "| lost | ms / solve (batch) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = {}
    for label, (grid, richardson) in VARIANTS.items():
        rows[label] = measure(grid, lam, pe, reference, richardson)
        print(f"measured: {label}", flush=True)
    seconds = interleaved_minimum({label: r["call"] for label, r in rows.items()}, rounds=3)

    def cell(value, spec):  # "–" where the reference has no derivatives
        return "–" if np.isnan(value) else format(value, spec)

    for label, r in rows.items():
        r["ms"] = 1e3 * seconds[label] / lam.size
        lines.append(
            f"| {label} | {share(r['resolved'])} | {share(r['within'])} | {r['worst']:.1e} | "
            f"{r['median']:.1e} | {r['silent']} | {cell(r['d_lam'], '.2g')} | "
            f"{share(r['d_lam_within2'])} | {r['d_lam_lost']} | {cell(r['d_pe'], '.2g')} | "
            f"{share(r['d_pe_within2'])} | {r['d_pe_lost']} | {r['ms']:.2f} |")
        print(lines[-1], flush=True)
    out.write_text("\n".join(lines) + "\n")
    draw_maps({k: r for k, r in rows.items() if k not in BEFORE}, lam, pe, args.size, figure)
    print(f"written {out} and {figure}")


if __name__ == "__main__":
    main()
