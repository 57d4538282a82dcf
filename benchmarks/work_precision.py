"""Work-precision diagram of the steady heap solver: error in I_d and in the deposit against
wall time per solve, one line per discretisation variant.

The problem (docs/model.md): ∂x(u c) + ∂z [w c − Λ h c (1 − c) − (1/Pe) ∂z c] = 0 on the flowing
layer x ∈ [0, 1], z ∈ [−1, 0], c(0, z) = c0 = 0.5; outputs the deposit c(x, −1) and
Danckwerts' intensity I_d = ∫ (c(x, −1) − c̄)² dx / (c̄ (1 − c̄)), all dimensionless.

For each case (Λ, Pe):

- a reference: Crank–Nicolson (the default scheme) on three nested grids (num_x, num_z),
  (2 num_x, 2 num_z), (4 num_x, 4 num_z); the observed order p = log2(ΔI_coarse / ΔI_fine)
  and the Richardson estimate of the finest solve's error |I₃ − I₂| / (2^p − 1) say how many
  digits the reference has (the unscaled |I₃ − I₂| where the differences are not
  monotone). The finest solve is the reference value;
- every variant (scheme, safeguard, x grading, dtype, Newton iterations, num_x/num_z aspect)
  on a ladder of grids: |I_d − I_ref|, max_n |c(x_n, −1) − c_ref(x_n, −1)| and the L1 distance
  ∫ |c(x, −1) − c_ref(x, −1)| dx (trapezoidal, what a fit of the deposit feels) over the
  variant's own stations x_n (the reference deposit is interpolated there, linearly in √x,
  because the deposit departs from c0 like √x at the feed), and the wall time of one solve
  (``segjax.solve``, minimum of repeats, compiled beforehand) and of one solve amortized in
  a batch of B different (Λ, Pe), log-uniform within a factor 1.25 of the case.

Outputs in ``benchmarks/results/``: ``work_precision[_quick].png`` (rows: cases; columns: I_d
error and deposit error against single and batched time) and ``work_precision[_quick].md``
(reference digits, summary with the Pareto front and the errors of the default grid and of
``Grid.stiff()``, float32
against float64 on the same grids, every measured point). Existing files are kept unless
``--overwrite`` is given.

    python benchmarks/work_precision.py --quick        # ~1–2 min on 2 cores
    python benchmarks/work_precision.py                # full sweep, ~10–15 min
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np
from _fingerprint import SOLVER_FILES, solver_fingerprint
from _output import refuse_existing
from tqdm import tqdm

import segjax
from segjax import Grid
from segjax._atomic import save_figure, write_text

CASES = ((0.1, 10.0), (0.83, 19.4), (1.0, 1.0), (3.0, 50.0), (10.0, 100.0), (30.0, 1000.0))
"""(Λ, Pe) from mild to stiff; Λ·Pe from 1 to 3e4 (the paper's physical range is ≈ 10–40)."""

C0 = 0.5
RESULTS = Path(__file__).resolve().parent / "results"


@dataclasses.dataclass(frozen=True)
class Variant:
    """One line of the diagram: Grid fields that differ from ``Grid()``, and num_x/num_z."""

    label: str
    changes: tuple = ()
    aspect: int = 2

    def grid(self, num_z: int) -> Grid:
        fields = dict(BASE_FIELDS, **dict(self.changes))
        return dataclasses.replace(Grid(), num_x=self.aspect * num_z, num_z=num_z, **fields)

    def matches(self, grid: Grid) -> bool:
        return grid == self.grid(grid.num_z) and grid.num_x == self.aspect * grid.num_z


BASE_FIELDS = dict(scheme="crank_nicolson", flux="capped", safeguard=True,
                   grading="quadratic", dtype="float64", z_grading="uniform")
"""Fields every variant sets explicitly; the others (Newton iterations unless changed,
start-up steps) are those of ``Grid()``."""

VARIANTS = {v.label: v for v in (
    Variant("CN+safeguard"),
    Variant("CN, no safeguard", (("safeguard", False),)),
    Variant("BE", (("scheme", "backward_euler"),)),
    Variant("CN+safeguard, cosine", (("grading", "cosine"),)),
    Variant("CN+safeguard, uniform", (("grading", "uniform"),)),
    Variant("CN+safeguard, float32", (("dtype", "float32"),)),
    Variant("BE, float32", (("scheme", "backward_euler"), ("dtype", "float32"))),
    Variant("CN+safeguard, aspect 8", aspect=8),
    Variant("CN+safeguard, 2 Newton", (("newton_iterations", 2),)),
    Variant("CN+safeguard, 5 Newton", (("newton_iterations", 5),)),
    Variant("fitted flux, TR-BDF2", (("flux", "fitted"), ("scheme", "tr_bdf2"))),
    Variant("front stations", (("grading", "front"),)),
    Variant("front + moving z", (("grading", "front"), ("z_grading", "interface"))),
    Variant("front + moving z, aspect 8", (("grading", "front"), ("z_grading", "interface")),
            aspect=8),
)}
PRESET = Grid.stiff()
"""A second grid summarised beside the default (its 128 rung of "front + moving z, aspect 8")."""

SETTINGS = {
    # ladder: num_z per variant; reference: (num_x, num_z) of the coarsest of three levels.
    "quick": dict(
        ladder={"CN+safeguard": (24, 48), "CN, no safeguard": (24, 48), "BE": (24, 48),
                "CN+safeguard, cosine": (24, 48), "CN+safeguard, uniform": (24, 48),
                "CN+safeguard, float32": (24, 48), "fitted flux, TR-BDF2": (24, 48),
                "front + moving z": (24, 48)},
        reference=(512, 64), batch=32, cells_cap=32 * 96 * 48, min_time=0.05, repeats=5,
    ),
    "full": dict(
        ladder={"CN+safeguard": (12, 24, 48, 96, 192, 384),
                "CN, no safeguard": (24, 48, 96, 192),
                "BE": (24, 48, 96, 192, 384),
                "CN+safeguard, cosine": (24, 48, 96, 192),
                "CN+safeguard, uniform": (24, 48, 96, 192),
                "CN+safeguard, float32": (24, 48, 96, 192),
                "BE, float32": (48, 96),
                "CN+safeguard, aspect 8": (24, 48, 96),
                "CN+safeguard, 2 Newton": (48, 96),
                "CN+safeguard, 5 Newton": (48, 96),
                "fitted flux, TR-BDF2": (24, 48, 96, 192),
                "front stations": (24, 48, 96, 192),
                "front + moving z": (24, 48, 96, 192),
                "front + moving z, aspect 8": (16, 32, 64, 128)},
        reference=(2048, 256), batch=256, cells_cap=256 * 96 * 48, min_time=0.3, repeats=7,
    ),
}


FINGERPRINT = solver_fingerprint()
"""Taken at import, with the solver modules, in case the sources change during a run."""


def grid_name(grid: Grid) -> str:
    return f"{grid.num_x}×{grid.num_z}"


# -- the reference -----------------------------------------------------------------------------
def richardson(coarse: float, middle: float, fine: float):
    """Observed order and error estimate of ``fine`` from three solves on grids halved twice.

    p = log2((I₁ − I₂)/(I₂ − I₃)); the error of I₃ is ≈ (I₃ − I₂)/(2^p − 1). Where the
    differences change sign or do not shrink (not yet asymptotic), no order is claimed and the
    error is bounded by the larger of the two differences.
    """
    d1, d2 = coarse - middle, middle - fine
    floor = 1e-14  # float64 rounding of an O(1) quantity summed over ~1e4 stations
    if abs(d2) < floor:
        return float("nan"), max(abs(d2), floor)
    if d1 * d2 > 0 and abs(d2) < abs(d1):
        order = float(np.log2(d1 / d2))
        return order, max(abs(d2) / (2.0**order - 1.0), floor)
    return float("nan"), max(abs(d1), abs(d2))


def compute_reference(base: tuple[int, int]):
    """Solve every case on three nested grids; return per-case reference data."""
    lam = np.array([c[0] for c in CASES])
    pe = np.array([c[1] for c in CASES])
    levels = []
    for k in tqdm(range(3), desc="reference levels", leave=False):
        grid = dataclasses.replace(Grid(), num_x=base[0] * 2**k, num_z=base[1] * 2**k,
                                   **BASE_FIELDS)
        start = time.perf_counter()
        solution = segjax.solve(lam, pe, c0=C0, grid=grid, warn=False)
        jax.block_until_ready(solution)
        levels.append((grid, solution, time.perf_counter() - start))
    references = []
    for i in range(len(CASES)):
        values = [float(s.intensity[i]) for _, s, _ in levels]
        order, error = richardson(*values)
        # Quadratic grading with doubled num_x nests the stations: x_j of level k is x_{2j} of
        # level k + 1, so the deposits compare without interpolation on the coarsest stations.
        deposits = [np.asarray(s.deposit[i])[:: 2**k] for k, (_, s, _) in
                    enumerate(levels)]
        order_dep, error_dep = richardson_max(*deposits)
        coarse_x = np.asarray(levels[0][1].x, float)
        _, error_l1 = richardson_max(*deposits,
                                     norm=lambda gap, x=coarse_x: trapezoid(gap, x))
        finest_grid, finest, _ = levels[-1]
        references.append(dict(
            lam=CASES[i][0], pe=CASES[i][1], levels=values, order=order, error=error,
            order_deposit=order_dep, error_deposit=error_dep, error_deposit_l1=error_l1,
            intensity=values[-1], x=np.asarray(finest.x, float),
            deposit=np.asarray(finest.deposit[i], float),
            fallback=[int(s.status.fallback_steps[i]) for _, s, _ in levels],
            grids=[grid_name(g) for g, _, _ in levels],
        ))
    seconds = [t for _, _, t in levels]
    return references, seconds


def trapezoid(gap, x):
    """∫ |gap| dx by the trapezoidal rule on the stations ``x``."""
    gap = np.abs(gap)
    return float(np.sum(0.5 * (gap[1:] + gap[:-1]) * np.diff(x)))


def richardson_max(coarse, middle, fine, norm=lambda gap: float(np.max(np.abs(gap)))):
    """As :func:`richardson`, for the differences of deposits on common stations, measured in
    ``norm`` (the max norm unless given)."""
    d1 = norm(coarse - middle)
    d2 = norm(middle - fine)
    if d2 < 1e-14:
        return float("nan"), max(d2, 1e-14)
    if d2 < d1:
        order = float(np.log2(d1 / d2))
        return order, d2 / (2.0**order - 1.0)
    return float("nan"), max(d1, d2)


def interpolate_reference(reference, x):
    """Reference deposit at stations ``x``, interpolated linearly in √x."""
    return np.interp(np.sqrt(np.asarray(x, float)), np.sqrt(reference["x"]),
                     reference["deposit"])


def l1_distance(x, deposit, reference):
    """∫ |c(x, −1) − c_ref(x, −1)| dx by the trapezoidal rule on the stations ``x`` (what a fit
    of the deposit feels)."""
    return trapezoid(deposit - interpolate_reference(reference, x), x)


# -- timing ------------------------------------------------------------------------------------
def best_time(call, min_time: float, repeats: int) -> float:
    """Minimum wall time of ``call()`` over at least ``repeats`` runs or ``min_time`` seconds."""
    times = []
    total = 0.0
    while len(times) < repeats or (total < min_time and len(times) < 50):
        start = time.perf_counter()
        call()
        elapsed = time.perf_counter() - start
        times.append(elapsed)
        total += elapsed
    return min(times)


def batch_around(case, size, seed):
    rng = np.random.default_rng(seed)
    factor = np.log(1.25)
    lam = case[0] * np.exp(rng.uniform(-factor, factor, size))
    pe = case[1] * np.exp(rng.uniform(-factor, factor, size))
    return lam, pe


def batch_size(grid: Grid, settings) -> int:
    """B = the setting's batch, reduced (powers of 2, ≥ 8) to keep B · num_x · num_z bounded."""
    size = settings["batch"]
    while size > 8 and size * grid.num_x * grid.num_z > settings["cells_cap"]:
        size //= 2
    return size


def measure_grid(variant: str, grid: Grid, references, settings, is_default: bool):
    """Errors, status and timings of one grid on every case."""
    rows = []
    run = lambda lam, pe: jax.block_until_ready(  # noqa: E731
        segjax.solve(lam, pe, c0=C0, grid=grid, warn=False))
    run(*CASES[0])  # compile the single-solve path
    size = batch_size(grid, settings)
    batches = [batch_around(case, size, seed) for seed, case in enumerate(CASES)]
    run(*batches[0])  # compile the batched path
    traces = segjax._solve.TRACE_COUNT["solve"]
    for case, reference, batch in zip(CASES, references, batches, strict=True):
        solution = run(*case)
        x = np.asarray(solution.x, float)
        deposit = np.asarray(solution.deposit, float)
        intensity = float(solution.intensity)
        weights = np.asarray(solution.weights, float)
        status = solution.status
        single = best_time(lambda case=case: run(*case), settings["min_time"],
                           settings["repeats"])
        batched = best_time(lambda batch=batch: run(*batch), 0.0, 1) / size
        rows.append(dict(
            variant=variant, grid=grid, default=is_default, lam=case[0], pe=case[1],
            intensity=intensity,
            error=abs(intensity - reference["intensity"]),
            deposit_error=float(np.max(np.abs(deposit - interpolate_reference(reference, x)))),
            deposit_l1=l1_distance(x, deposit, reference),
            mass_error=abs(float(np.sum(weights * deposit)) - C0),
            fallback=int(status.fallback_steps), resolved=bool(status.resolved),
            bound_violation=float(status.bound_violation),
            cell_peclet=float(status.cell_peclet),
            single=single, batched=batched, batch=size, x=x, deposit=deposit,
        ))
    if segjax._solve.TRACE_COUNT["solve"] != traces:
        print(f"warning: {variant} {grid_name(grid)} recompiled during timing", file=sys.stderr)
    return rows


# -- analysis ----------------------------------------------------------------------------------
def pareto_front(rows, error_key="error", time_key="single"):
    """Rows not dominated in (time, error): no other row is both faster and more accurate."""
    usable = [r for r in rows if np.isfinite(r[error_key])]
    usable.sort(key=lambda r: (r[time_key], r[error_key]))
    front, best = [], np.inf
    for row in usable:
        if row[error_key] < best:
            front.append(row)
            best = row[error_key]
    return front


def float32_pairs(rows):
    """(float32 row, float64 row) on the same grid apart from the dtype, for every case."""
    index = {(r["grid"], r["lam"], r["pe"]): r for r in rows if r["grid"].dtype == "float64"}
    pairs = []
    for row in rows:
        if row["grid"].dtype != "float32":
            continue
        twin = index.get((dataclasses.replace(row["grid"], dtype="float64"), row["lam"],
                          row["pe"]))
        if twin is not None:
            pairs.append((row, twin))
    return pairs


def fmt(value, digits=2):
    if value is None or not np.isfinite(value):
        return "nan"
    return f"{value:.{digits}e}"


def markdown(rows, references, reference_seconds, settings, mode, elapsed):
    lines = [f"# Work-precision of the heap solver ({mode} mode)", ""]
    lines += [
        f"Solver sources fingerprint `{FINGERPRINT}` (sha256 of "
        f"{', '.join(SOLVER_FILES)}); segjax {segjax.__version__}, jax {jax.__version__}, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
        f"at start {os.getloadavg()[0]:.2f} (the machine is shared: timings are the minimum of "
        f"repeats and still noisy). Script wall time {elapsed / 60:.1f} min.",
        "",
        f"Default grid `segjax.Grid()` = {Grid()}.",
        "",
        "## Reference solutions",
        "",
        "Crank–Nicolson + safeguard, quadratic grading, float64, three nested grids; order p and "
        "error from Richardson extrapolation (see the module docstring). 'digits' = "
        "−log10(estimated absolute error of the finest solve).",
        "",
        "| Λ | Pe | grids | I_d (3 levels) | fallback steps | p (I_d) | est. error I_d | digits "
        "| p (deposit) | est. error deposit (max) | est. error deposit (L1) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ref in references:
        digits = -np.log10(ref["error"])
        lines.append(
            f"| {ref['lam']:g} | {ref['pe']:g} | {' / '.join(ref['grids'])} | "
            f"{' / '.join(f'{v:.10f}' for v in ref['levels'])} | "
            f"{' / '.join(str(f) for f in ref['fallback'])} | "
            f"{ref['order']:.2f} | {fmt(ref['error'])} | {digits:.1f} | "
            f"{ref['order_deposit']:.2f} | {fmt(ref['error_deposit'])} | "
            f"{fmt(ref['error_deposit_l1'])} |"
        )
    lines += ["", f"Reference levels took {', '.join(f'{s:.1f}' for s in reference_seconds)} s "
              "(compilation included).", ""]

    lines += ["## Summary", ""]
    for title, chosen in (("The default grid (`segjax.Grid()`)", Grid()),
                          (f"The preset `segjax.Grid.stiff()` ({grid_name(PRESET)})", PRESET)):
        chosen_rows = [r for r in rows if r["grid"] == chosen]
        if not chosen_rows:
            continue
        lines += [f"{title} against the reference (deposit: max and L1 = ∫ |Δc| dx):", "",
                  "| Λ | Pe | I_d | error I_d | error deposit (max) | error deposit (L1) "
                  "| mass error | fallback | resolved | ms/solve single | ms/solve batched (B) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in chosen_rows:
            lines.append(
                f"| {r['lam']:g} | {r['pe']:g} | {r['intensity']:.6f} | {fmt(r['error'])} | "
                f"{fmt(r['deposit_error'])} | {fmt(r['deposit_l1'])} | {fmt(r['mass_error'])} "
                f"| {r['fallback']} | {r['resolved']} | {1e3 * r['single']:.2f} | "
                f"{1e3 * r['batched']:.3f} ({r['batch']}) |")
        lines.append("")
    lines += ["Pareto front in (time of one single solve, error in I_d), per case; and the "
              "cheapest point that reaches |ΔI_d| ≤ 1e-3:", "",
              "| Λ | Pe | Pareto front (variant grid: error @ ms) | cheapest with error ≤ 1e-3 |",
              "|---|---|---|---|"]
    counts: dict[str, int] = {}
    for case in CASES:
        case_rows = [r for r in rows if (r["lam"], r["pe"]) == case]
        front = pareto_front(case_rows)
        for r in front:
            counts[r["variant"]] = counts.get(r["variant"], 0) + 1
        good = [r for r in case_rows if r["error"] <= 1e-3]
        cheapest = min(good, key=lambda r: r["single"]) if good else None
        lines.append(
            f"| {case[0]:g} | {case[1]:g} | "
            + "; ".join(f"{r['variant']} {grid_name(r['grid'])}: {fmt(r['error'], 1)} @ "
                        f"{1e3 * r['single']:.2f}" for r in front)
            + " | "
            + (f"{cheapest['variant']} {grid_name(cheapest['grid'])} "
               f"({fmt(cheapest['error'], 1)} @ {1e3 * cheapest['single']:.2f} ms)"
               if cheapest else "none measured") + " |")
    lines += ["", "Points on the Pareto fronts, by variant (all cases): "
              + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
              + ".", ""]

    pairs = float32_pairs(rows)
    if pairs:
        lines += ["## float32 against float64 on the same grid", "",
                  "| variant | grid | Λ | Pe | I_d (float64) | abs. ΔI_d | rel. ΔI_d | "
                  "max Δ deposit | float32 error vs ref | float64 error vs ref |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r32, r64 in pairs:
            delta = abs(r32["intensity"] - r64["intensity"])
            lines.append(
                f"| {r32['variant']} | {grid_name(r32['grid'])} | {r32['lam']:g} | "
                f"{r32['pe']:g} | {r64['intensity']:.6f} | {fmt(delta)} | "
                f"{fmt(delta / abs(r64['intensity']))} | "
                f"{fmt(float(np.max(np.abs(r32['deposit'] - r64['deposit']))))} | "
                f"{fmt(r32['error'])} | {fmt(r64['error'])} |")
        lines.append("")

    lines += ["## Every measured point", "",
              "| Λ | Pe | variant | grid | I_d | error I_d | error deposit (max) | "
              "error deposit (L1) | mass error | fallback | resolved | bound violation | cell Pe "
              "| ms single | ms batched (B) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (CASES.index((r["lam"], r["pe"])), r["variant"],
                                          r["grid"].num_z)):
        lines.append(
            f"| {r['lam']:g} | {r['pe']:g} | {r['variant']}{' (default)' if r['default'] else ''}"
            f" | {grid_name(r['grid'])} | {r['intensity']:.6f} | {fmt(r['error'])} | "
            f"{fmt(r['deposit_error'])} | {fmt(r['deposit_l1'])} | {fmt(r['mass_error'])} | "
            f"{r['fallback']} | {r['resolved']} | {fmt(r['bound_violation'], 1)} | "
            f"{r['cell_peclet']:.3g} | "
            f"{1e3 * r['single']:.3f} | "
            f"{1e3 * r['batched']:.4f} ({r['batch']}) |")
    lines.append("")
    return "\n".join(lines)


def plot(rows, references, path: Path):
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt

    variants = list(dict.fromkeys(r["variant"] for r in rows))
    palette = plt.cm.tab20(np.arange(len(variants)) % 20)  # one colour per variant
    colours = dict(zip(variants, palette, strict=True))
    columns = (("error", "single", "I_d error, single solve"),
               ("error", "batched", "I_d error, batched (per solve)"),
               ("deposit_error", "single", "deposit max error, single"),
               ("deposit_l1", "single", "deposit L1 error ∫|Δc|dx, single"))
    figure, axes = plt.subplots(len(CASES), 4, figsize=(19, 3.6 * len(CASES)), squeeze=False)
    for i, (case, ref) in enumerate(zip(CASES, references, strict=True)):
        case_rows = [r for r in rows if (r["lam"], r["pe"]) == case]
        for j, (error_key, time_key, title) in enumerate(columns):
            ax = axes[i, j]
            floor = {"error": ref["error"], "deposit_error": ref["error_deposit"],
                     "deposit_l1": ref["error_deposit_l1"]}[error_key]
            for variant in variants:
                line = sorted((r for r in case_rows if r["variant"] == variant),
                              key=lambda r: r["grid"].num_x * r["grid"].num_z)
                if not line:
                    continue
                t = np.array([1e3 * r[time_key] for r in line])
                e = np.array([max(r[error_key], 0.3 * floor) for r in line])
                style = "--" if "float32" in variant else "-"
                ax.plot(t, e, style, marker="o", ms=3, color=colours[variant], label=variant)
                for r, tt, ee in zip(line, t, e, strict=True):
                    if r["default"]:
                        ax.plot(tt, ee, "*", ms=13, color="k", zorder=5)
            front = pareto_front(case_rows, error_key, time_key)
            ax.plot([1e3 * r[time_key] for r in front],
                    [max(r[error_key], 0.3 * floor) for r in front], ":", color="k", lw=1)
            ax.axhline(floor, color="grey", lw=0.8, ls="-.")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("wall time per solve (ms)")
            ax.set_title(f"Λ={case[0]:g}, Pe={case[1]:g}: {title}", fontsize=9)
            ax.grid(True, which="major", alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    figure.suptitle("Work-precision (★ = segjax.Grid(), dotted = Pareto front, dash-dot = "
                    "reference error estimate)", fontsize=11)
    figure.tight_layout(rect=(0, 0, 1, 0.985))
    save_figure(figure, path, overwrite=True, dpi=90)
    plt.close(figure)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sweep (~1–2 min)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    parser.add_argument("--out-dir", type=Path, default=RESULTS, help="output folder")
    args = parser.parse_args(argv)
    mode = "quick" if args.quick else "full"
    settings = SETTINGS[mode]
    suffix = "_quick" if args.quick else ""
    outputs = [args.out_dir / f"work_precision{suffix}.{ext}" for ext in ("png", "md")]
    refuse_existing(parser, outputs, args.overwrite)
    args.out_dir.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    references, reference_seconds = compute_reference(settings["reference"])
    default = Grid()
    jobs = [(variant, VARIANTS[variant].grid(num_z)) for variant, ladder in
            settings["ladder"].items() for num_z in ladder]
    if not any(grid == default for _, grid in jobs):
        label = next((v.label for v in VARIANTS.values() if v.matches(default)), "Grid()")
        jobs.append((label, default))
    rows = []
    for variant, grid in tqdm(jobs, desc="grids"):
        rows += measure_grid(variant, grid, references, settings, is_default=(grid == default))
        # Each grid is measured once: drop its programs (each holds ~220 memory mappings, and
        # at Linux's default limit of 65 530 per process a compilation crashes; this
        # sweep's own count was not measured).
        jax.clear_caches()
    elapsed = time.perf_counter() - start

    text = markdown(rows, references, reference_seconds, settings, mode, elapsed)
    plot(rows, references, outputs[0])
    write_text(outputs[1], text, overwrite=True)
    summary = text.split("## Summary")[1].split("## float32")[0]
    print(summary)
    print(f"wrote {outputs[0]} and {outputs[1]} in {elapsed / 60:.1f} min")


if __name__ == "__main__":
    main()
