"""A fit beyond the paper's band: the default grid against ``fit(grid="refined")``.

Synthetic data for a material that segregates more strongly and diffuses less than the paper's
beads (C_S = 1.0, C_D = 0.02; the other constants the paper's): two I_d sweeps over the rise
velocity v_r = 1–30 mm/s at L = 0.5 m and 2 m (d_s = 1 mm, d_l = 2 mm; Λ·Pe ≈ 130–180, Pe
≈ 20–320 at the true constants), σ = 0.005, and six values each of δ (5 %), D (10 %) and
|S| (10 %). The I_d data are made on 4096 × 512 (front stations, moving z nodes: the top
grid of the refinement ladder, finer than any grid the fits use) with Gaussian noise of the
stated σ.

Prints, per variant: the grid it fitted on, wall time (first call, compilation included),
steps, χ²/dof, and for each constant the relative error against the truth and that error in
units of the fit's own standard error. A fit whose model is right has χ²/dof ≈ 1 and errors of
a standard error or so; a biased model shows in both.

Usage: ``python benchmarks/fit_beyond_band.py [--seed N | --noise-free] [--out FILE
[--overwrite]]``.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from _output import add_out_options, emit, refuse_existing_out

import segjax
from segjax.fitting import synthetic_set
from segjax.fitting._grid_choice import ladder_grids

TRUE = segjax.ScalingConstants(C_S=1.0, C_delta=4.1, beta_delta=0.35, C_D=0.02, beta_D=1.42)
RISE = np.geomspace(1e-3, 3e-2, 6)  # v_r, m/s


def observation_sets(seed):
    rng = None if seed is None else np.random.default_rng(seed)
    data_grid = ladder_grids()[-1]
    sets = [synthetic_set(f"I_L{L:g}", "intensity",
                          {"d_s": 1e-3, "d_l": 2e-3, "L": L, "alpha_deg": 24.0},
                          sweep="v_r", x=RISE, uncertainty=0.005, constants=TRUE, rng=rng,
                          grid=data_grid)
            for L in (0.5, 2.0)]
    for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "10%")):
        sets.append(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                  x=np.geomspace(1e-4, 3e-3, 6), uncertainty=sigma,
                                  constants=TRUE, rng=rng))
    return sets, data_grid


def constant_cells(result, digits=1):
    """Per constant: its relative error against ``TRUE`` (and in the fit's standard errors)."""
    cells = []
    for n in segjax.CONSTANT_NAMES:
        value, error = getattr(result.constants, n), getattr(result.standard_errors, n)
        truth = getattr(TRUE, n)
        cells.append(f"{value / truth - 1:+.{digits}%} ({(value - truth) / error:+.1f} σ)")
    return cells


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="noise seed (0)")
    parser.add_argument("--noise-free", action="store_true",
                        help="data without noise: what remains is the model's own bias")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    segjax.configure_cpu()

    start = time.perf_counter()
    seed = None if args.noise_free else args.seed
    sets, data_grid = observation_sets(seed)
    made = time.perf_counter() - start
    rows = []
    for name, grid in (("default grid", None), ('grid="refined"', "refined")):
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = segjax.fit(sets, grid=grid, progress=False)
        seconds = time.perf_counter() - start
        cells = constant_cells(result)
        if result.condition_grids is None:
            where = f"{result.grid.num_x} × {result.grid.num_z}"
        else:  # how many solved conditions on each grid
            counts = {}
            for g in result.condition_grids:
                counts[f"{g.num_x} × {g.num_z}"] = counts.get(f"{g.num_x} × {g.num_z}", 0) + 1
            where = ", ".join(f"{n} on {g}" for g, n in counts.items())
        rows.append(f"| {name} | {where} | {seconds:.0f} | "
                    f"{result.steps} | {result.reduced_chi2:.2f} | "
                    f"{result.unresolved_conditions} / {result.solved_conditions} | "
                    + " | ".join(cells) + " |")
    header = (
        "# A fit beyond the paper's band (C_S = 1.0, C_D = 0.02)\n\n"
        f"I_d data made on {data_grid.num_x} × {data_grid.num_z} (front stations, moving z "
        f"nodes) {'without noise' if seed is None else f'with noise, seed {seed}'} "
        f"({made:.0f} s); 12 I_d points, 18 kinematic "
        "points. Wall times on this machine, first call (compilation included). Each "
        "constant: relative error against the truth (error / the fit's standard error). "
        "'unresolved': solved conditions whose status is not resolved at the optimum; for "
        "grid=\"refined\", those that the refinement did not bring within its tolerances "
        "(the status is conservative on front-station, moving-node grids).\n\n"
        "| fit | grid | s | steps | χ²/dof | unresolved | "
        + " | ".join(segjax.CONSTANT_NAMES) + " |\n|" + "---|" * (6 + 5))
    emit(header + "\n" + "\n".join(rows) + "\n", args.out)


if __name__ == "__main__":
    main()
