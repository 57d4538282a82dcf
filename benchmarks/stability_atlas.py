"""Stability atlas of the steady heap solver over (Λ, Pe) ∈ [1e-4, 1e3] × [1e-2, 1e5].

The problem (docs/model.md): ∂x(u c) + ∂z [w c − Λ h c (1 − c) − (1/Pe) ∂z c] = 0 on the flowing
layer x ∈ [0, 1], z ∈ [−1, 0], c(0, z) = c0 (``--c0``, 0.5 unless given); the deposit
c(x, −1) and Danckwerts' I_d = ∫ (c(x, −1) − c̄)² dx / (c̄ (1 − c̄)), all dimensionless.
Λ = |S| L / δ² is the segregation number and Pe = 2 q δ / (D L) the Péclet number.

Every point of a log-spaced (Λ, Pe) grid is solved on the default grid ``segjax.Grid()`` and on
a fine grid (each size times ``--fine-factor``), and the script records:

- finite: the deposit, the field, the weights and I_d are all finite (both grids);
- the field's min and max (from ``return_field=True``, not from the solver's own status) and
  the bound violation max(−min c, max c − 1, 0);
- the mass-balance error |Σ_n w_n c(x_n, −1) − c0| with the solver's weights (exact: 0);
- |ΔI_d| = |I_d(default) − I_d(fine)|, and the estimate a user can get from the solver,
  3 |I_d(default) − I_d(default.coarsened())| (what the warning of ``segjax.solve`` reports),
  and whether that warning reports the point (``segjax._solve.warned``);
- whether ∂I_d/∂Λ and ∂I_d/∂Pe (``jax.vmap(jax.grad(segjax.intensity))``, default grid) are
  finite, and how they compare with central differences (relative step 1e-4 in Λ and Pe);
- the status: ``resolved``, fallback steps, cell Péclet number, Newton increment;
- |I_d(float32) − I_d(float64)| on the default grid.

A point is *unflagged wrong* when |ΔI_d| > ``--tolerance`` (1e-3, the default grid's claim)
and ``status.resolved`` is true: a silent wrong number. Outputs in ``benchmarks/results/``:
``stability_atlas[_quick].png`` (maps), ``stability_atlas[_quick].md`` (counts and the worst
points) and ``stability_atlas[_quick].npz`` (every per-point array); existing files are kept
unless ``--overwrite``.

    python benchmarks/stability_atlas.py --quick       # 12 × 12, ~1 min on 2 cores
    python benchmarks/stability_atlas.py               # 40 × 40, ≲ 10 min on 2 cores
    python benchmarks/stability_atlas.py --c0 0.9      # the same at a feed of 90 % small
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _fingerprint import solver_fingerprint
from _output import refuse_existing
from _plane import ATLAS_LAM_RANGE, ATLAS_PE_RANGE
from tqdm import tqdm

import segjax
from segjax import Grid
from segjax._atomic import Staged, save_figure, write_text
from segjax._solve import warned

C0 = 0.5
LAM_RANGE, PE_RANGE = ATLAS_LAM_RANGE, ATLAS_PE_RANGE
RESULTS = Path(__file__).resolve().parent / "results"
FD_STEP = 1e-4


FINGERPRINT = solver_fingerprint()
"""Taken at import, with the solver modules, in case the sources change during a run."""


VARIANTS = {
    "default": Grid(),
    "interface": Grid(z_grading="interface"),
    "front": Grid(grading="front"),
    "front_interface": Grid(grading="front", z_grading="interface"),
    "stiff": Grid.stiff(),
    "backward_euler_front_interface": Grid(num_x=192, scheme="backward_euler", grading="front",
                                           z_grading="interface"),
}
"""Grids the atlas can check (``--variant``); the fine grid refines the variant's sizes."""


def chunks(order: np.ndarray, size: int):
    """Index chunks of ``order`` of exactly ``size`` (the last padded by repetition), so that
    every call has one shape and compiles once; sorted by stiffness, so that a chunk of smooth
    points does not pay for the safeguard's retries of a stiff one."""
    for start in range(0, order.size, size):
        part = order[start:start + size]
        yield part, np.concatenate([part, np.repeat(part[-1:], size - part.size)])


def solve_points(grid: Grid, lam, pe, order, chunk: int, desc: str, c0: float):
    """Solve every point on ``grid`` with the field; per-point diagnostics as NumPy arrays."""
    n = lam.size
    out = {k: np.full(n, np.nan) for k in (
        "intensity", "field_min", "field_max", "mass_error", "fallback", "cell_peclet",
        "newton_increment", "status_bound")}
    out["finite"] = np.zeros(n, bool)
    out["resolved"] = np.zeros(n, bool)
    out["converged"] = np.ones(n, bool)
    for part, padded in tqdm(list(chunks(order, chunk)), desc=desc, leave=False):
        s = segjax.solve(lam[padded], pe[padded], c0=c0, grid=grid, return_field=True,
                         warn=False)
        k = part.size
        field = np.asarray(s.field, float)[:k]
        deposit = np.asarray(s.deposit, float)[:k]
        weights = np.asarray(s.weights, float)[:k]
        intensity = np.asarray(s.intensity, float)[:k]
        finite = (np.isfinite(field).all(axis=(1, 2)) & np.isfinite(deposit).all(axis=1)
                  & np.isfinite(weights).all(axis=1) & np.isfinite(intensity))
        out["intensity"][part] = intensity
        out["finite"][part] = finite
        out["field_min"][part] = np.nanmin(field, axis=(1, 2))
        out["field_max"][part] = np.nanmax(field, axis=(1, 2))
        out["mass_error"][part] = np.abs(np.sum(weights * deposit, axis=1) - c0)
        status = s.status
        out["fallback"][part] = np.asarray(status.fallback_steps)[:k]
        out["cell_peclet"][part] = np.asarray(status.cell_peclet)[:k]
        out["newton_increment"][part] = np.asarray(status.newton_increment)[:k]
        out["status_bound"][part] = np.asarray(status.bound_violation)[:k]
        out["resolved"][part] = np.asarray(status.resolved)[:k]
        if hasattr(status, "converged"):
            out["converged"][part] = np.asarray(status.converged)[:k].astype(bool)
    out["bound_violation"] = np.maximum(np.maximum(-out["field_min"], out["field_max"] - 1.0),
                                        0.0)
    return out


def intensities(grid: Grid, lam, pe, order, chunk: int, desc: str, c0: float):
    """I_d alone (lean path) at every point."""
    values = np.full(lam.size, np.nan)
    for part, padded in tqdm(list(chunks(order, chunk)), desc=desc, leave=False):
        values[part] = np.asarray(segjax.intensity(lam[padded], pe[padded], c0=c0, grid=grid,
                                                   warn=False), float)[:part.size]
    return values


def gradients(grid: Grid, lam, pe, order, chunk: int, c0: float):
    """∂I_d/∂Λ and ∂I_d/∂Pe by reverse mode, vmapped over the points."""
    def single(lam_, pe_):
        return segjax.intensity(lam_, pe_, c0=c0, grid=grid, warn=False)

    grad = jax.jit(jax.vmap(jax.grad(single, argnums=(0, 1))))
    d_lam, d_pe = np.full(lam.size, np.nan), np.full(lam.size, np.nan)
    for part, padded in tqdm(list(chunks(order, chunk)), desc="gradients", leave=False):
        g_lam, g_pe = grad(jnp.asarray(lam[padded]), jnp.asarray(pe[padded]))
        d_lam[part] = np.asarray(g_lam, float)[:part.size]
        d_pe[part] = np.asarray(g_pe, float)[:part.size]
    return d_lam, d_pe


def finite_difference(grid, lam, pe, order, chunk, c0):
    """Central differences of I_d in Λ and Pe with relative step ``FD_STEP``."""
    h = FD_STEP
    up = intensities(grid, lam * (1 + h), pe, order, chunk, "fd Λ+", c0)
    down = intensities(grid, lam * (1 - h), pe, order, chunk, "fd Λ−", c0)
    d_lam = (up - down) / (2 * h * lam)
    up = intensities(grid, lam, pe * (1 + h), order, chunk, "fd Pe+", c0)
    down = intensities(grid, lam, pe * (1 - h), order, chunk, "fd Pe−", c0)
    d_pe = (up - down) / (2 * h * pe)
    return d_lam, d_pe


def gradient_mismatch(ad, fd, value_scale):
    """|AD − FD| relative to max(|FD|, 1e-6 · scale); NaN where either is not finite."""
    scale = np.maximum(np.abs(fd), 1e-6 * value_scale)
    return np.abs(ad - fd) / scale


def run_atlas(num_lam, num_pe, fine_factor, chunk_default, chunk_fine, tolerance,
              base=None, c0=C0):
    lam_axis = np.geomspace(*LAM_RANGE, num_lam)
    pe_axis = np.geomspace(*PE_RANGE, num_pe)
    lam_grid, pe_grid = np.meshgrid(lam_axis, pe_axis, indexing="ij")
    lam, pe = lam_grid.ravel(), pe_grid.ravel()
    order = np.argsort(lam * pe, kind="stable")
    default = Grid() if base is None else base
    fine = dataclasses.replace(default, num_x=fine_factor * default.num_x,
                               num_z=fine_factor * default.num_z)
    timings = {}

    def timed(name, function, *args):
        start = time.perf_counter()
        result = function(*args)
        timings[name] = time.perf_counter() - start
        return result

    d = timed("default grid, field", solve_points, default, lam, pe, order, chunk_default,
              "default grid", c0)
    f = timed("fine grid, field", solve_points, fine, lam, pe, order, chunk_fine, "fine grid",
              c0)
    coarse = timed("half grid, I_d", intensities, default.coarsened(), lam, pe, order,
                   chunk_default, "half grid", c0)
    single = timed("float32, I_d", intensities, dataclasses.replace(default, dtype="float32"),
                   lam, pe, order, chunk_default, "float32", c0)
    g_lam, g_pe = timed("gradients", gradients, default, lam, pe, order, chunk_default, c0)
    fd_lam, fd_pe = timed("finite differences", finite_difference, default, lam, pe, order,
                          chunk_default, c0)
    delta = np.abs(d["intensity"] - f["intensity"])
    points = dict(
        lam=lam, pe=pe, default=d, fine=f, delta=delta,
        estimate=3.0 * np.abs(d["intensity"] - coarse),  # the error the warning quotes
        # which points the warning reports (segjax._solve.warned: the same rule)
        warned=warned(np.abs(d["intensity"] - coarse), d["resolved"], d["cell_peclet"],
                      tolerance),
        float32=np.abs(single - d["intensity"]),
        grad_lam=g_lam, grad_pe=g_pe,
        grad_finite=np.isfinite(g_lam) & np.isfinite(g_pe),
        mismatch_lam=gradient_mismatch(g_lam, fd_lam, 1.0 / lam),
        mismatch_pe=gradient_mismatch(g_pe, fd_pe, 1.0 / pe),
        # Non-finite I_d counts as a large error: a NaN must never pass as resolved.
        unflagged=(~(delta <= tolerance)) & d["resolved"],
        shape=(num_lam, num_pe), lam_axis=lam_axis, pe_axis=pe_axis,
        grids=(default, fine), timings=timings, tolerance=tolerance, c0=c0,
    )
    return points


# -- report ------------------------------------------------------------------------------------
def fmt(value, digits=2):
    if value is None or not np.isfinite(value):
        return "nan"
    return f"{value:.{digits}e}"


def point_row(p, i):
    d, f = p["default"], p["fine"]
    return (f"| {p['lam'][i]:.3g} | {p['pe'][i]:.3g} | {p['lam'][i] * p['pe'][i]:.3g} | "
            f"{d['intensity'][i]:.6f} | {f['intensity'][i]:.6f} | {fmt(p['delta'][i])} | "
            f"{fmt(p['estimate'][i])} | {d['resolved'][i]} | {int(d['fallback'][i])} | "
            f"{d['cell_peclet'][i]:.3g} | {d['converged'][i]} | "
            f"{d['field_min'][i]:.3g} / {d['field_max'][i]:.3g} | "
            f"{fmt(max(d['mass_error'][i], f['mass_error'][i]), 1)} | "
            f"{d['finite'][i] and f['finite'][i]} | {p['grad_finite'][i]} | "
            f"{fmt(max(p['mismatch_lam'][i], p['mismatch_pe'][i]), 1)} | "
            f"{fmt(p['float32'][i], 1)} |")


HEADER = ("| Λ | Pe | Λ·Pe | I_d default | I_d fine | abs. ΔI_d | est. (half grid) | resolved | "
          "fallback | cell Pe | Newton conv. | field min / max (default) | mass error (max of "
          "both) | finite | grad finite | grad vs FD (rel.) | abs. ΔI_d float32 |\n"
          + "|---" * 17 + "|")


def markdown(p, mode, elapsed, worst):
    d, f = p["default"], p["fine"]
    default, fine = p["grids"]
    tol = p["tolerance"]
    n = p["lam"].size
    finite = d["finite"] & f["finite"]
    bound = np.maximum(d["bound_violation"], f["bound_violation"])
    mass = np.maximum(d["mass_error"], f["mass_error"])
    large = ~(p["delta"] <= tol)
    fd_bad = ~(np.maximum(p["mismatch_lam"], p["mismatch_pe"]) <= 1e-2)
    band = (p["lam"] * p["pe"] >= 2.0) & (p["lam"] * p["pe"] <= 40.0)
    lines = [f"# Stability atlas ({mode} mode)", "",
             f"Solver sources fingerprint `{FINGERPRINT}`; segjax {segjax.__version__}, "
             f"jax {jax.__version__}; {p['shape'][0]} × {p['shape'][1]} points, Λ ∈ "
             f"[{LAM_RANGE[0]:g}, {LAM_RANGE[1]:g}], Pe ∈ [{PE_RANGE[0]:g}, {PE_RANGE[1]:g}] "
             f"(log-spaced), c0 = {p['c0']:g}. Script wall time {elapsed / 60:.1f} min.", "",
             f"- default grid: `{default}`",
             f"- fine grid: `{fine}`",
             "- timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in p["timings"].items()), "",
             "## Counts", "",
             "| check | points failing | worst value |", "|---|---|---|",
             f"| non-finite deposit / field / I_d (either grid) | {int(np.sum(~finite))} | |",
             f"| field outside [0, 1] by > 1e-9 (either grid) | {int(np.sum(bound > 1e-9))} | "
             f"{fmt(np.nanmax(bound))} |",
             f"| solver's own bound_violation > 1e-9 (default grid) | "
             f"{int(np.sum(d['status_bound'] > 1e-9))} | {fmt(np.nanmax(d['status_bound']))} |",
             f"| mass balance error > 1e-10 (either grid) | {int(np.sum(~(mass <= 1e-10)))} | "
             f"{fmt(np.nanmax(mass))} |",
             f"| non-finite gradient (default grid) | {int(np.sum(~p['grad_finite']))} | |",
             f"| gradient differs from central differences by > 1 % | {int(np.sum(fd_bad))} | "
             f"{fmt(np.nanmax(np.maximum(p['mismatch_lam'], p['mismatch_pe'])))} |",
             f"| abs. ΔI_d default vs fine > {tol:g} | {int(np.sum(large))} | "
             f"{fmt(np.nanmax(p['delta']))} |",
             f"| … of which flagged (status.resolved false) | "
             f"{int(np.sum(large & ~d['resolved']))} | |",
             f"| … of which **unflagged** (resolved true: silent wrong number) | "
             f"{int(np.sum(p['unflagged']))} | "
             f"{fmt(np.nanmax(np.where(p['unflagged'], p['delta'], np.nan))) if np.any(p['unflagged']) else ''} |",  # noqa: E501
             "| flagged large error that the warning does not report (`segjax._solve.warned`) "
             f"| {int(np.sum(large & ~d['resolved'] & ~p['warned']))} | |",
             f"| flagged but abs. ΔI_d ≤ {tol:g} (false alarms) | "
             f"{int(np.sum(~large & ~d['resolved']))} | |",
             f"| Newton not converged (default grid) | {int(np.sum(~d['converged']))} | |",
             f"| abs. ΔI_d > {tol:g} inside the physical band 2 ≤ Λ·Pe ≤ 40 | "
             f"{int(np.sum(large & band))} of {int(np.sum(band))} | "
             f"{fmt(np.nanmax(np.where(band, p['delta'], np.nan))) if np.any(band) else ''} |",
             f"| abs. I_d(float32) − I_d(float64) > 1e-6 (default grid) | "
             f"{int(np.sum(~(p['float32'] <= 1e-6)))} | {fmt(np.nanmax(p['float32']))} |",
             f"| total points | {n} | |", ""]
    sections = [
        ("Unflagged large errors (every one)", np.flatnonzero(p["unflagged"]), None),
        ("Flagged errors above the tolerance that the warning of `segjax.solve` does not "
         "report (every one)",
         np.flatnonzero(large & ~d["resolved"] & ~p["warned"]), None),
        ("Errors above the tolerance inside the physical band 2 ≤ Λ·Pe ≤ 40 (every one)",
         np.flatnonzero(large & band), None),
        ("Non-finite values or gradients (every one)",
         np.flatnonzero(~finite | ~p["grad_finite"]), None),
        (f"Largest abs. ΔI_d (worst {worst})", np.argsort(-np.nan_to_num(p["delta"], nan=np.inf)),
         worst),
        (f"Largest bound violation (worst {worst})", np.argsort(-np.nan_to_num(bound, nan=np.inf)),
         worst),
        (f"Largest mass-balance error (worst {worst})",
         np.argsort(-np.nan_to_num(mass, nan=np.inf)), worst),
        (f"Largest gradient mismatch against central differences (worst {worst})",
         np.argsort(-np.nan_to_num(np.maximum(p["mismatch_lam"], p["mismatch_pe"]),
                                   nan=np.inf)), worst),
        (f"Largest float32 error (worst {worst})",
         np.argsort(-np.nan_to_num(p["float32"], nan=np.inf)), worst),
    ]
    for title, index, limit in sections:
        lines += [f"## {title}", ""]
        if index.size == 0:
            lines += ["None.", ""]
            continue
        if limit is None and index.size > 60:
            lines.append(f"{index.size} points; the first 60 by abs. ΔI_d:")
            index = index[np.argsort(-np.nan_to_num(p["delta"][index], nan=np.inf))]
            limit = 60
        lines += [HEADER] + [point_row(p, i) for i in index[:limit]] + [""]
    return "\n".join(lines)


def save_points(p, path: Path):
    """Every per-point array (flat, in the order of ``lam``/``pe``) as a NumPy archive."""
    arrays = {k: v for k, v in p.items() if isinstance(v, np.ndarray)}
    for grid in ("default", "fine"):
        arrays.update({f"{grid}_{k}": v for k, v in p[grid].items()})
    with Staged(overwrite=True) as stage:  # atomic (refuse_existing checked before work)
        with open(stage.path(path), "wb") as file:
            np.savez_compressed(file, **arrays)
        stage.commit()


def plot(p, path: Path):
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    d, f = p["default"], p["fine"]
    shape = p["shape"]
    lx, ly = np.log10(p["lam_axis"]), np.log10(p["pe_axis"])
    tiny = 1e-17

    def log_map(values):
        return np.log10(np.maximum(np.nan_to_num(values, nan=1.0), tiny)).reshape(shape)

    bound = np.maximum(d["bound_violation"], f["bound_violation"])
    mass = np.maximum(d["mass_error"], f["mass_error"])
    finite = (d["finite"] & f["finite"]).astype(int) + 2 * p["grad_finite"].astype(int)
    flags = np.where(d["resolved"], 0, 1) + np.where(~(p["delta"] <= p["tolerance"]), 2, 0)
    panels = [
        ("I_d on the fine grid (contour 1/e)", np.nan_to_num(f["intensity"]).reshape(shape),
         "viridis", (0, 1)),
        ("log10 abs. ΔI_d (default vs fine)", log_map(p["delta"]), "magma", (-12, 0)),
        ("log10 half-grid estimate 3 abs. I − I_coarse", log_map(p["estimate"]), "magma",
         (-12, 0)),
        ("flags: 0 ok, 1 flagged, 2 UNFLAGGED error, 3 flagged error", flags.reshape(shape),
         ListedColormap(["#d9f0d3", "#fee08b", "#d73027", "#fc8d59"]), (-0.5, 3.5)),
        ("log10 bound violation of the field", log_map(bound), "inferno", (-17, 0)),
        ("log10 mass-balance error", log_map(mass), "inferno", (-17, -2)),
        ("finite: 0 none, 1 values only, 2 grads only, 3 both", finite.reshape(shape),
         ListedColormap(["#000000", "#fc8d59", "#91bfdb", "#d9f0d3"]), (-0.5, 3.5)),
        ("log10 rel. |AD − FD| gradient (max of Λ, Pe)",
         log_map(np.maximum(p["mismatch_lam"], p["mismatch_pe"])), "magma", (-10, 1)),
        ("log10 abs. I_d float32 − float64 (default grid)", log_map(p["float32"]), "magma",
         (-12, 0)),
        ("fallback steps (default grid)", d["fallback"].reshape(shape), "cividis", None),
        ("log10 cell Péclet number (default grid)", log_map(d["cell_peclet"]), "coolwarm",
         (-3, 5)),
        ("log10 Newton increment (default grid)", log_map(d["newton_increment"]), "magma",
         (-17, 0)),
    ]
    figure, axes = plt.subplots(3, 4, figsize=(20, 14))
    for ax, (title, values, cmap, limits) in zip(axes.ravel(), panels, strict=True):
        kwargs = {} if limits is None else dict(vmin=limits[0], vmax=limits[1])
        mesh = ax.pcolormesh(lx, ly, values.T, shading="nearest", cmap=cmap, **kwargs)
        figure.colorbar(mesh, ax=ax, shrink=0.85)
        if title.startswith("I_d"):
            ax.contour(lx, ly, values.T, levels=[np.exp(-1)], colors="w", linewidths=1)
        unflagged = p["unflagged"].reshape(shape)
        if np.any(unflagged):
            i, j = np.nonzero(unflagged)
            ax.plot(lx[i], ly[j], "x", color="cyan", ms=4)
        for product in (10, 40, 1e3):  # lines of constant Λ·Pe (physical range ≈ 10–40)
            ax.plot(lx, np.log10(product) - lx, "w--" if product < 100 else "w:", lw=0.7)
        ax.set_xlim(lx[0], lx[-1])
        ax.set_ylim(ly[0], ly[-1])
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("log10 Λ")
        ax.set_ylabel("log10 Pe")
    figure.suptitle("Stability atlas: default grid vs fine grid (× = unflagged error above "
                    f"{p['tolerance']:g}; dashed Λ·Pe = 10, 40; dotted Λ·Pe = 1e3)")
    figure.tight_layout(rect=(0, 0, 1, 0.97))
    save_figure(figure, path, overwrite=True, dpi=80)
    plt.close(figure)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="12 × 12 points (~1 min)")
    parser.add_argument("--size", type=int, default=None, help="points per axis (default 40)")
    parser.add_argument("--fine-factor", type=int, default=4,
                        help="fine grid = default grid sizes times this (default 4)")
    parser.add_argument("--tolerance", type=float, default=1e-3,
                        help="I_d error above which a point must be flagged (default 1e-3)")
    parser.add_argument("--worst", type=int, default=15, help="rows per worst-points table")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    parser.add_argument("--out-dir", type=Path, default=RESULTS, help="output folder")
    parser.add_argument("--c0", type=float, default=C0,
                        help=f"feed fraction of small particles in (0, 1) (default {C0}); "
                             "other feeds write stability_atlas[_<variant>]_c<c0>[_quick].*")
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="default",
                        help="the grid checked (default: Grid()); other variants write "
                             "stability_atlas_<variant>[_quick].*")
    args = parser.parse_args(argv)
    size = args.size if args.size is not None else (12 if args.quick else 40)
    if size < 2:
        parser.error(f"--size must be at least 2; got {size}")
    if args.fine_factor < 2:
        parser.error(f"--fine-factor must be at least 2; got {args.fine_factor}")
    if not 0.0 < args.c0 < 1.0:
        parser.error(f"--c0 must lie in (0, 1); got {args.c0}")
    suffix = (("" if args.variant == "default" else f"_{args.variant}")
              + ("" if args.c0 == C0 else f"_c{args.c0:g}") + ("_quick" if args.quick else ""))
    outputs = [args.out_dir / f"stability_atlas{suffix}.{ext}" for ext in ("png", "md", "npz")]
    refuse_existing(parser, outputs, args.overwrite)
    args.out_dir.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    n = size * size
    chunk_default = min(n, 400)
    chunk_fine = min(n, max(8, 1600 // args.fine_factor**2))
    points = run_atlas(size, size, args.fine_factor, chunk_default, chunk_fine, args.tolerance,
                       base=VARIANTS[args.variant], c0=args.c0)
    elapsed = time.perf_counter() - start
    text = markdown(points, "quick" if args.quick else "full", elapsed, args.worst)
    plot(points, outputs[0])
    write_text(outputs[1], text, overwrite=True)
    save_points(points, outputs[2])
    print(text.split("## Unflagged")[0])
    print(f"wrote {', '.join(map(str, outputs))} in {elapsed / 60:.1f} min")


if __name__ == "__main__":
    main()
