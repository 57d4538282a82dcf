"""The paper's figures 7–11 and the (Λ, Pe) map, drawn from the library's forward model.

Every function returns a :class:`matplotlib.figure.Figure` (no pyplot state is touched) and
takes ``quick=True`` for a coarse version that runs in seconds (small grid, few samples),
or ``resolution`` for the number of samples per map axis. Dimensional inputs are SI; plots
show v_r in mm/s. The heap angle α enters through q = v_r L cos α (eq. 4); its default is
``segjax._kinematics.DEFAULT_HEAP_ANGLE_DEG`` = 24°, the inclination of the paper's DEM wall.
Contours are refined by root finds on the solver (``segjax._contour``), not read off the map.
:func:`explore` gives live sliders over one heap in a notebook (``segjax._explore``).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from ._contour import intensity_contour
from ._controls import axis_label
from ._drawing import cell_edges, field_mesh
from ._explore import Explorer, in_kernel
from ._grid import Grid
from ._intensity import MIXED_THRESHOLD
from ._kinematics import DEFAULT_HEAP_ANGLE_DEG, dimensionless
from ._phase import DEFAULT_CHUNK_SIZE, phase_map
from ._solve import solve
from ._validate import check_bool, check_number, check_positive, check_range, concrete

__all__ = ["QUICK_GRID", "V_R_RANGE", "Explorer", "cell_edges", "explore", "figure7", "figure8",
           "figure9", "figure10a", "figure10b", "figure11", "figure_lambda_pe"]

QUICK_GRID = Grid(num_x=48, num_z=24)
"""The grid of ``quick=True`` figures (I_d to a few 1e-3 on the physical range)."""

V_R_RANGE = (1e-5, 1e-1)
"""Rise velocities of the (v_r, ·) maps, m/s (0.01–100 mm/s)."""

MM = 1e3  # m → mm, for the v_r axes
V_R_LABEL = "rise velocity $v_r$ (mm/s)"
I_D_LABEL = "intensity of segregation $I_d$ (–)"


def _settings(quick, resolution, grid, full_samples, quick_samples):
    """(grid, samples per axis, chunk size) of a figure."""
    check_bool("quick", quick)
    samples = resolution or (quick_samples if quick else full_samples)
    if not isinstance(samples, int) or samples < 3:
        raise ValueError(f"resolution must be an integer >= 3; got {resolution!r}")
    grid = grid or (QUICK_GRID if quick else Grid())
    # Small chunks in quick mode: the maps fill whole chunks and compile stays cheap.
    return grid, samples, 64 if quick else DEFAULT_CHUNK_SIZE


def _regions(ax, mixed, segregated):
    """Name the two regions at the given axes-fraction positions."""
    box = dict(boxstyle="round", facecolor="white", alpha=0.8, edgecolor="none")
    ax.text(*mixed, "mixed", transform=ax.transAxes, ha="center", va="center", bbox=box)
    ax.text(*segregated, "segregated", transform=ax.transAxes, ha="center", va="center",
            bbox=box)


def _profiles(lam, pe, grid):
    """Full solutions at each (Λ, Pe), solved one at a time: Figs. 7 and 9 then share one
    compiled solve whatever their number of cases."""
    return [solve(float(a), float(b), grid=grid, return_field=True, warn=False)
            for a, b in zip(np.ravel(lam), np.ravel(pe), strict=True)]


def _mm(d):
    return f"{d * MM:g} mm"


def _plot_contour(ax, contour, **style):
    keep = contour.converged
    return ax.plot(contour.x[keep] * (MM if contour.x_name == "v_r" else 1.0), contour.y[keep],
                   **style)[0]


def figure7(*, quick=False, resolution=None, grid=None, constants=None) -> Figure:
    """Fig. 7: concentration c_s(x, z) in the flowing layer and the deposit c_s(x, −δ).

    Cases (d_s, d_l, L, q): (1 mm, 1.5 mm, 0.50 m, 1.2e−3 m²/s) and (1 mm, 2 mm, 0.50 m,
    8.2e−4 m²/s); q is given, so α does not enter. ``resolution`` is num_z (num_x = 2 num_z).
    """
    if resolution is not None:
        if not isinstance(resolution, int) or resolution < 3:
            raise ValueError(f"resolution must be an integer >= 3; got {resolution!r}")
        grid = Grid(num_x=2 * resolution, num_z=resolution)
    check_bool("quick", quick)
    grid = grid or (QUICK_GRID if quick else Grid())
    cases = [(1e-3, 1.5e-3, 0.50, 1.2e-3), (1e-3, 2e-3, 0.50, 8.2e-4)]
    d_s, d_l, L, q = (np.array(column) for column in zip(*cases, strict=True))
    lam, pe = dimensionless(d_s, d_l, q, L, constants=constants)
    solutions = _profiles(lam, pe, grid)
    fig = Figure(figsize=(10, 6), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, height_ratios=(2, 1))
    for k, (d_s, d_l, L, q) in enumerate(cases):
        top, bottom = axes[0, k], axes[1, k]
        # each heap's own stations, and nodes (per station where they move with the layer)
        x_mesh, z_mesh, field = field_mesh(solutions[k])
        x = np.asarray(solutions[k].x)
        mesh = top.pcolormesh(x_mesh, z_mesh, field, vmin=0.0, vmax=1.0, cmap="coolwarm",
                              shading="gouraud")
        top.set_title(f"$d_s$ = {_mm(d_s)}, $d_l$ = {_mm(d_l)}, $L$ = {L:.2f} m\n"
                      f"$q$ = {q:.2g} m$^2$/s: "
                      fr"$\Lambda$ = {float(lam[k]):.3g}, Pe = {float(pe[k]):.3g}",
                      fontsize="medium")
        top.set_ylabel(r"depth $z/\delta$ (–)")
        bottom.plot(x, np.asarray(solutions[k].deposit), color="tab:red",
                    label=f"theory, $I_d$ = {float(solutions[k].intensity):.3f}")
        bottom.set_ylim(0.0, 1.0)
        bottom.set_xlabel("streamwise position $x/L$ (–)")
        bottom.set_ylabel("$c_s$ at $z = -\\delta$ (–)")
        bottom.legend(loc="upper right")
    fig.colorbar(mesh, ax=axes[0, :], label="small-particle concentration $c_s$ (–)")
    return fig


def figure8(*, L=0.5, quick=False, resolution=None, grid=None, alpha_deg=DEFAULT_HEAP_ANGLE_DEG,
            constants=None, progress=False) -> Figure:
    """Fig. 8: I_d vs the rise velocity v_r for four mixtures, L = 0.5 m (m, m/s)."""
    grid, samples, chunk = _settings(quick, resolution, grid, 60, 16)
    mixtures = [(1e-3, 3e-3), (1e-3, 2e-3), (1e-3, 1.5e-3), (1.5e-3, 2e-3)]
    v_r = np.geomspace(3e-5, 3e-2, samples)
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    for d_s, d_l in mixtures:
        m = phase_map("v_r", v_r, "d_l", [d_l], d_s=d_s, L=L, alpha_deg=alpha_deg,
                      constants=constants, grid=grid, chunk_size=chunk, progress=progress)
        line = ax.plot(v_r * MM, m.intensity[0],
                       label=f"$d_s$ = {_mm(d_s)}, $d_l$ = {_mm(d_l)} ($R$ = {d_l / d_s:.3g})")[0]
        loose = ~m.resolved[0]
        if loose.any():
            ax.scatter(v_r[loose] * MM, m.intensity[0][loose], s=12, facecolors="none",
                       edgecolors=line.get_color())
    ax.axhline(MIXED_THRESHOLD, color="0.5", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_xlabel(V_R_LABEL)
    ax.set_ylabel(I_D_LABEL)
    ax.set_ylim(0.0, 1.0)
    ax.set_title(f"$L$ = {L:g} m, α = {alpha_deg:g}° (open circles: grid not resolved)",
                 fontsize="medium")
    ax.legend(loc="lower left", fontsize="small")
    _regions(ax, (0.85, 0.2), (0.85, 0.85))
    return fig


def _vr_map(y_name, y_values, *, grid, samples, chunk, progress, **fixed):
    v_r = np.geomspace(*V_R_RANGE, samples)
    return phase_map("v_r", v_r, y_name, y_values, grid=grid, chunk_size=chunk,
                     progress=progress, **fixed)


def figure9(*, d_s=1e-3, d_l=2e-3, levels=(0.75, 0.7, 0.6, MIXED_THRESHOLD, 0.2, 0.1, 0.05),
            quick=False, resolution=None, grid=None, alpha_deg=DEFAULT_HEAP_ANGLE_DEG,
            constants=None, progress=False) -> Figure:
    """Fig. 9: contours of I_d in (v_r, L) for d_s = 1 mm, d_l = 2 mm, and a deposit
    profile c_s(x, −δ) on each contour at L ≈ 1 m."""
    levels = np.atleast_1d(concrete(levels, "levels"))
    if levels.ndim != 1 or levels.size == 0:
        raise ValueError(f"levels must be one or more I_d levels in (0, 1); got "
                         f"{levels.tolist()!r}")
    check_range("levels", levels, low=0.0, high=1.0)
    grid, samples, chunk = _settings(quick, resolution, grid, 40, 10)
    lengths = np.geomspace(0.1, 30.0, samples)
    m = _vr_map("L", lengths, grid=grid, samples=samples * 3 // 2, chunk=chunk,
                progress=progress, d_s=d_s, d_l=d_l, alpha_deg=alpha_deg, constants=constants)
    contours = intensity_contour(m, list(levels))
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    ax, profiles = fig.subplots(1, 2, width_ratios=(3, 2))
    row = int(np.argmin(np.abs(np.log(lengths))))
    picks = []
    for contour in contours:
        line = _plot_contour(ax, contour, marker=".", label=f"$I_d$ = {contour.level:.3g}")
        at = np.nonzero(contour.converged & (contour.y == lengths[row]))[0]
        if at.size:
            picks.append((contour.level, contour.x[at[0]], line.get_color()))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(V_R_LABEL)
    ax.set_ylabel(axis_label("L"))
    ax.set_xlim(V_R_RANGE[0] * MM, V_R_RANGE[1] * MM)
    ax.set_title(f"$d_s$ = {_mm(d_s)}, $d_l$ = {_mm(d_l)}, α = {alpha_deg:g}°",
                 fontsize="medium")
    ax.legend(loc="lower right", fontsize="small")
    _regions(ax, (0.85, 0.88), (0.15, 0.88))
    if picks:
        L = float(lengths[row])
        q = np.array([v for _, v, _ in picks]) * L * math.cos(math.radians(alpha_deg))
        lam, pe = dimensionless(d_s, d_l, q, L, constants=constants)
        for (level, v, color), solution in zip(picks, _profiles(lam, pe, grid), strict=True):
            profiles.plot(np.asarray(solution.x), np.asarray(solution.deposit), color=color,
                          label=f"$I_d$ = {level:.3g}: $v_r$ = {v * MM:.3g} mm/s")
    profiles.set_xlabel("streamwise position $x/L$ (–)")
    profiles.set_ylabel("deposit $c_s$ at $z = -\\delta$ (–)")
    profiles.set_ylim(0.0, 1.0)
    profiles.set_title(f"deposits on each contour, $L$ = {lengths[row]:.3g} m",
                       fontsize="medium")
    profiles.legend(fontsize="x-small")
    return fig


def figure10a(*, mixtures=((1e-3, 1.3e-3), (1e-3, 1.5e-3), (1e-3, 2e-3), (1e-3, 3e-3),
                           (0.5e-3, 1e-3), (2e-3, 4e-3)),
              level=MIXED_THRESHOLD, quick=False, resolution=None, grid=None,
              alpha_deg=DEFAULT_HEAP_ANGLE_DEG, constants=None, progress=False) -> Figure:
    """Fig. 10a: the contour I_d = 1/e in (v_r, L) for six mixtures (d_s, d_l), m."""
    pairs = np.asarray(concrete(mixtures, "mixtures"))
    if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.shape[0] == 0:
        raise ValueError("mixtures must be one or more pairs (d_s, d_l) in metres (one contour "
                         f"each); got {mixtures!r}")
    check_positive("mixtures", pairs, unit="(particle diameters, m)")
    grid, samples, chunk = _settings(quick, resolution, grid, 24, 8)
    lengths = np.geomspace(0.1, 30.0, samples)
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    for d_s, d_l in mixtures:
        m = _vr_map("L", lengths, grid=grid, samples=samples * 2, chunk=chunk,
                    progress=progress, d_s=d_s, d_l=d_l, alpha_deg=alpha_deg,
                    constants=constants)
        _plot_contour(ax, intensity_contour(m, level), marker=".",
                      label=f"$d_s$ = {_mm(d_s)}, $d_l$ = {_mm(d_l)}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(V_R_RANGE[0] * MM, V_R_RANGE[1] * MM)
    ax.set_xlabel(V_R_LABEL)
    ax.set_ylabel(axis_label("L"))
    ax.set_title(f"$I_d$ = {level:.3g}, α = {alpha_deg:g}°", fontsize="medium")
    ax.legend(loc="lower right", fontsize="small")
    _regions(ax, (0.85, 0.88), (0.15, 0.88))
    return fig


def _vr_size_ratio_figure(lengths, level, *, d_s, quick, resolution, grid, alpha_deg, constants,
                          progress, full_samples, quick_samples, name="lengths"):
    check_positive(name, lengths, unit="(bin lengths L, m)")
    lengths = np.atleast_1d(concrete(lengths, name))
    if lengths.ndim != 1 or lengths.size == 0:
        raise ValueError(f"{name} must be one or more bin lengths L in metres (one contour "
                         f"each); got {lengths.tolist()!r}")
    grid, samples, chunk = _settings(quick, resolution, grid, full_samples, quick_samples)
    ratios = np.linspace(1.05, 3.0, samples)
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    for L in lengths:
        m = _vr_map("R", ratios, grid=grid, samples=samples * 2, chunk=chunk, progress=progress,
                    d_s=d_s, L=L, alpha_deg=alpha_deg, constants=constants)
        _plot_contour(ax, intensity_contour(m, level), marker=".", label=f"$L$ = {L:g} m")
    ax.set_xscale("log")
    ax.set_xlim(V_R_RANGE[0] * MM, V_R_RANGE[1] * MM)
    ax.set_ylim(1.0, 3.0)
    ax.set_xlabel(V_R_LABEL)
    ax.set_ylabel(axis_label("R"))
    ax.set_title(f"$I_d$ = {level:.3g}, $d_s$ = {_mm(d_s)}, α = {alpha_deg:g}°",
                 fontsize="medium")
    ax.legend(loc="lower left", fontsize="small")
    _regions(ax, (0.8, 0.15), (0.2, 0.85))
    return fig


def figure10b(*, d_s=1e-3, lengths=(0.3, 1.0, 3.0, 10.0, 30.0), level=MIXED_THRESHOLD,
              quick=False, resolution=None, grid=None, alpha_deg=DEFAULT_HEAP_ANGLE_DEG,
              constants=None, progress=False) -> Figure:
    """Fig. 10b: the contour I_d = 1/e in (v_r, R), d_s = 1 mm, L = 0.3 … 30 m (SI)."""
    return _vr_size_ratio_figure(lengths, level, d_s=d_s, quick=quick, resolution=resolution,
                                 grid=grid, alpha_deg=alpha_deg, constants=constants,
                                 progress=progress, full_samples=24, quick_samples=8)


def figure11(*, d_s=1e-3, L=1.0, level=0.2, quick=False, resolution=None, grid=None,
             alpha_deg=DEFAULT_HEAP_ANGLE_DEG, constants=None, progress=False) -> Figure:
    """Fig. 11: the contour I_d = 0.2 in (v_r, R), d_s = 1 mm, L = 1 m (the experimental
    points of the paper are not reproduced: no data ship with the library)."""
    check_number("L", L, low=0.0, unit="(bin length, m)")
    return _vr_size_ratio_figure(L, level, d_s=d_s, quick=quick, resolution=resolution,
                                 grid=grid, alpha_deg=alpha_deg, constants=constants,
                                 progress=progress, full_samples=32, quick_samples=10, name="L")


def figure_lambda_pe(*, lam_range=(1e-2, 1e2), pe_range=(1.0, 1e3), quick=False,
                     resolution=None, grid=None, progress=False, refine=None,
                     tolerance=1e-3, table=True) -> Figure:
    """I_d over (Λ, Pe), with the contour I_d = 1/e, the unresolved region hatched, and the
    band Λ·Pe = 2–30 where glass beads with 1 < R < 3 lie (``docs/model.md``).

    With ``table`` (the default) I_d inside Λ ∈ [1e-2, 1e2], Pe ∈ [1, 1e3] is read off the
    tabulated intensity (:func:`segjax.tabulated_intensity`: within 1e-3 of converged I_d
    there) and only points beyond it are solved on ``grid``: the default ranges draw in
    about a second with no hatched region. With ``refine`` (default: unless ``quick``) the
    solved points that ``grid`` does not resolve are re-solved on finer grids (512 × 64,
    ``Grid.stiff()``, 2048 × 256, 4096 × 512) until their estimated I_d error is within
    ``tolerance`` (``segjax.phase_map(..., refine=True)``); only points that reach it on no
    grid are hatched. With ``table=False`` at the full resolution (40 × 40) the refined
    figure took 112 s on the 2-core CPU in a fresh process and 38 s on a second call (the
    difference is compiling the ladder's grids), against seconds unrefined."""
    # 40 × 40 in full: about half of the points are refined, at ≈ 60 ms each (measured).
    grid, samples, chunk = _settings(quick, resolution, grid, 40, 12)
    refine = not quick if refine is None else refine
    check_bool("table", table)
    for name, pair in (("lam_range", lam_range), ("pe_range", pe_range)):
        try:
            low, high = (float(value) for value in pair)
        except (TypeError, ValueError):
            low = high = math.nan
        if not 0 < low < high < math.inf:
            raise ValueError(f"{name} must be two numbers 0 < low < high (a log axis); got "
                             f"{pair!r}")
    lam = np.geomspace(*lam_range, samples)
    pe = np.geomspace(*pe_range, samples)
    m = phase_map("lam", lam, "pe", pe, grid=grid, chunk_size=chunk, progress=progress,
                  refine=refine, tolerance=tolerance, table=table)
    fig = Figure(figsize=(6.5, 5), layout="constrained")
    ax = fig.subplots()
    mesh = ax.pcolormesh(lam, pe, m.intensity, vmin=0.0, vmax=1.0, cmap="viridis",
                         shading="gouraud")
    fig.colorbar(mesh, ax=ax, label=I_D_LABEL)
    if not m.resolved.all():
        ax.contourf(lam, pe, (~m.resolved).astype(float), levels=[0.5, 1.5], colors="none",
                    hatches=["//"])
    _plot_contour(ax, intensity_contour(m, MIXED_THRESHOLD), color="white", lw=2,
                  label="$I_d$ = 1/e")
    for product in (2.0, 30.0):
        ax.plot(lam, product / lam, color="0.8", ls="--", lw=1)
        ax.text(product / 2.0, 2.0, fr"$\Lambda\,$Pe = {product:g}", fontsize="small",
                ha="center", bbox=dict(boxstyle="round", facecolor="white", alpha=0.6,
                                       edgecolor="none"))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(*lam_range)
    ax.set_ylim(*pe_range)
    ax.set_xlabel(axis_label("lam"))
    ax.set_ylabel(axis_label("pe"))
    parts = []
    if table:
        read = int(np.sum(m.status.tabulated))
        parts.append("off the table of converged $I_d$ (within 1e-3)" if read == m.intensity.size
                     else f"{read} of {m.intensity.size} points off the table of converged $I_d$")
    solved = ~np.asarray(m.status.tabulated, bool)
    if refine and solved.any():
        parts.append(f"refined to {tolerance:g} where {grid.num_x} × {grid.num_z} is not "
                     f"resolved ({int(np.sum(m.level > 0))} of {int(solved.sum())} solved "
                     "points)")
    if not m.resolved.all():
        parts.append("hatched: " + ("tolerance not reached" if refine else "grid not resolved"))
    title = "; ".join(parts) or f"{grid.num_x} × {grid.num_z}, every point resolved"
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="lower left", fontsize="small")
    _regions(ax, (0.15, 0.3), (0.8, 0.85))
    return fig


# -- live exploration ---------------------------------------------------------------------
def explore(*, d_s=1e-3, d_l=2e-3, v_r=2e-3, L=0.5, lam=None, pe=None, grid=None,
            alpha_deg=DEFAULT_HEAP_ANGLE_DEG, constants=None, static=None) -> Explorer:
    """Sliders for one heap: the field c(x, z), the deposit and I_d, redrawn live.

    With ``lam`` and ``pe`` given, the sliders are Λ and Pe; otherwise they are d_s, d_l
    (mm), v_r (mm/s) and L (m) over the validated range, and (Λ, Pe) follow from the scaling
    laws (q = v_r L cos α, eqs. 4, 8–10).

    Args:
        d_s, d_l: initial diameters, m.
        v_r: initial rise velocity, m/s.
        L: initial flowing-layer length, m.
        lam, pe: explore (Λ, Pe) directly instead, from these initial values.
        grid: the discretisation (default: :data:`QUICK_GRID`, 48 × 24, which redraws in
            milliseconds; I_d to a few 1e-3).
        alpha_deg: heap angle α, degrees.
        constants: scaling constants (the paper's by default).
        static: True for no widgets (just the figure of the initial values); default: widgets
            when ipywidgets is installed and a Jupyter kernel runs.

    Returns:
        :class:`Explorer`: display it (the last line of a cell) to get the sliders, or
        the static figure as a PNG.

    Example:
        Outside a notebook the explorer is static; :meth:`Explorer.set` moves it:

        >>> from segjax.plotting import explore
        >>> heap = explore(v_r=2e-3, static=True)
        >>> round(heap.intensity, 2)
        0.46
        >>> heap.set(v_r=20e-3).intensity < 0.2            # faster filling: better mixed
        True
    """
    if (lam is None) != (pe is None):
        raise ValueError("give both lam and pe (to explore Λ, Pe), or neither")
    grid = QUICK_GRID if grid is None else grid
    if static is not None:
        check_bool("static", static)
    if static is None:
        try:
            import ipywidgets  # noqa: F401
        except ImportError:
            static = True
        else:
            static = not in_kernel()
    if lam is not None:
        return Explorer("dimensionless", {"lam": lam, "pe": pe}, grid=grid,
                        alpha_deg=alpha_deg, constants=constants, static=static)
    return Explorer("controls", {"d_s": d_s, "d_l": d_l, "v_r": v_r, "L": L}, grid=grid,
                    alpha_deg=alpha_deg, constants=constants, static=static)
