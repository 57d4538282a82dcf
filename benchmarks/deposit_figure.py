"""The deposit at three stiff heaps: the default grid, ``segjax.refined_deposit``, a fine grid.

Draws c(x, −1) at (Λ, Pe) = (3, 50), (10, 100), (30, 1000) on the default grid (96 × 48), as
refined to 2e-3 in L1, and on 4096 × 512 (front stations, moving z nodes; within 6.2e-5 of
8192 × 1024 over the plane, ``benchmarks/results/refined_deposit_12.md``), with each L1 error
∫₀¹ |c − c_ref| dx in the legend, and a zoom on the front.

    python benchmarks/deposit_figure.py --out docs/deposits_refined.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from _output import refuse_existing  # noqa: E402

import segjax  # noqa: E402
from segjax._refine import default_ladder  # noqa: E402
from segjax._refined_deposit import deposit_distance  # noqa: E402

jax.config.update("jax_enable_x64", True)

CASES = ((3.0, 50.0), (10.0, 100.0), (30.0, 1000.0))


def _deposit(solution, j):
    x = np.broadcast_to(np.asarray(solution.x), np.shape(solution.deposit))[j]
    return x, np.asarray(solution.deposit)[j]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("deposits_refined.png"))
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    refuse_existing(parser, [args.out], args.overwrite)
    lam, pe = np.array(CASES).T
    default = segjax.solve(lam, pe, warn=False)
    fine = segjax.solve(lam, pe, grid=default_ladder()[-1], warn=False)
    refined = segjax.refined_deposit(lam, pe)
    figure, axes = plt.subplots(2, len(CASES), figsize=(11, 5.6), sharey="row")
    for j, (a, b) in enumerate(CASES):
        xf, cf = _deposit(fine, j)
        xd, cd = _deposit(default, j)
        xr, cr = refined.x[j], refined.deposit[j]
        grid = refined.grids[int(refined.level[j])]
        front = xf[np.nonzero(cf >= 0.5)[0][-1]]  # the last crossing (c = c0 at the feed too)
        for ax in axes[:, j]:
            ax.plot(xf, cf, color="black", lw=2.5, alpha=0.35, label="4096 × 512")
            ax.plot(xd, cd, "o-", ms=2.5, lw=1, color="tab:red",
                    label=f"default 96 × 48: L1 {deposit_distance(xd, cd, xf, cf):.1e}")
            ax.plot(xr, cr, lw=1.2, color="tab:blue",
                    label=f"refined, {grid.num_x} × {grid.num_z}: L1 "
                          f"{deposit_distance(xr, cr, xf, cf):.1e} "
                          f"(estimate {float(refined.deposit_error[j]):.1e})")
        axes[0, j].set_title(f"Λ = {a:g}, Pe = {b:g}")
        axes[0, j].legend(fontsize=7, loc="center right")
        axes[1, j].set_xlim(front - 0.04, front + 0.04)
        axes[1, j].set_xlabel("x / L")
    axes[0, 0].set_ylabel("deposit c(x, −1)")
    axes[1, 0].set_ylabel("at the front (zoom)")
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
