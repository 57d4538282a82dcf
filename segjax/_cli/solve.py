"""``segjax solve``: one condition, in physical units or as (Λ, Pe); Λ, Pe, S, δ, D and I_d.

    segjax solve --d-s 1 --d-l 2 --v-r 1.8 --L 0.5          # mm, mm, mm/s, m
    segjax solve --d-s 1mm --d-l 2mm --q 8.2e-4 --L 50cm --png field.png
    segjax solve --lam 0.83 --pe 19.4 --json

The chain is the library's: q = v_r L cos α (or ṁ L cos α / (ρ f T W)), ``segjax.kinematics``
(|S|, δ, D), ``segjax.dimensionless`` (Λ, Pe) and ``segjax.solve`` (deposit, I_d).
"""

from __future__ import annotations

import dataclasses
import json

from .._intensity import final_state
from .._json import json_safe
from .._kinematics import DEFAULT_HEAP_ANGLE_DEG
from .._units import number, quantity
from .common import (
    EXIT_OK,
    CommandError,
    UsageError,
    add_constants_option,
    add_grid_options,
    add_refine_options,
    check_output,
    constants_from,
    grid_from,
    grid_options_given,
    ladder_note,
    note,
    refine_tolerance,
)


def add_condition_options(parser):
    group = parser.add_argument_group("condition (physical units; a value may carry its own)")
    group.add_argument("--d-s", type=quantity("length", "mm"), metavar="MM",
                       help="small-particle diameter, mm")
    group.add_argument("--d-l", type=quantity("length", "mm"), metavar="MM",
                       help="large-particle diameter, mm")
    flow = group.add_mutually_exclusive_group()
    flow.add_argument("--q", type=quantity("flow rate", "m^2/s"), metavar="M2/S",
                      help="2D flow rate q, m²/s")
    flow.add_argument("--v-r", type=quantity("velocity", "mm/s"), metavar="MM/S",
                      help="rise velocity of the heap v_r, mm/s (q = v_r L cos α)")
    flow.add_argument("--m-dot", type=quantity("mass rate", "g/s"), metavar="G/S",
                      help="mass feed rate, g/s (needs --solid-fraction, --gap, --width)")
    group.add_argument("--L", type=quantity("length", "m"), metavar="M",
                       help="flowing-layer length (bin width), m")
    group.add_argument("--alpha", type=quantity("angle", "deg", positive=False), default=None,
                       metavar="DEG", help="heap angle α, degrees (default 24)")
    group.add_argument("--rho", type=quantity("density", "kg/m^3"), default=None,
                       metavar="KG/M3", help="particle density for --m-dot, kg/m³ (2500)")
    group.add_argument("--solid-fraction", type=quantity("fraction", "", positive=False),
                       metavar="F",
                       help="solid volume fraction of the bed for --m-dot (e.g. 0.6 or 60%%)")
    group.add_argument("--gap", type=quantity("length", "mm"), metavar="MM",
                       help="gap thickness T of the bin for --m-dot, mm")
    group.add_argument("--width", type=quantity("length", "m"), metavar="M",
                       help="bin width W for --m-dot, m")


def _flow_rate(args):
    """q in m²/s from whichever of --q, --v-r, --m-dot was given."""
    import segjax

    unused = [name for name, value in (("--rho", args.rho), ("--solid-fraction",
                                                                args.solid_fraction),
                                       ("--gap", args.gap), ("--width", args.width))
              if value is not None]
    if unused and (args.q is not None or args.v_r is not None):
        raise UsageError(f"{', '.join(unused)} convert a mass feed --m-dot into a fill rate; "
                         f"with {'--q' if args.q is not None else '--v-r'} they do nothing: "
                         "leave them out")
    if args.q is not None:
        return args.q
    if args.v_r is not None:
        return float(segjax.flow_rate_from_rise_velocity(args.v_r, args.L, args.alpha))
    missing = [name for name, value in (("--solid-fraction", args.solid_fraction),
                                        ("--gap", args.gap), ("--width", args.width))
               if value is None]
    if missing:
        raise UsageError(f"--m-dot needs {', '.join(missing)}")
    return float(segjax.flow_rate_from_mass_feed(
        args.m_dot, args.L, rho=2500.0 if args.rho is None else args.rho, f=args.solid_fraction,
        T=args.gap, W=args.width, alpha_deg=args.alpha))


def _warn_if_implausible(v_r, L):
    """A warning where the rise velocity (from --v-r, --q or --m-dot) or --L lies ten times
    beyond the validated range: most often a unit slip (--rho 2.5 meant as g/cm³ gave
    v_r = 6.7 m/s, and --v-r 1e30 a layer 2.7e11 mm deep, without a word)."""
    import warnings

    from .._kinematics import PLAUSIBLE_LAYER_LENGTH, PLAUSIBLE_RISE_VELOCITY

    for value, (low, high), what, unit in (
            (v_r, PLAUSIBLE_RISE_VELOCITY, "the rise velocity v_r = q / (L cos α)", 1e3),
            (L, PLAUSIBLE_LAYER_LENGTH, "--L", 1.0)):
        if not low <= value <= high:
            shown = "mm/s" if unit == 1e3 else "m"
            warnings.warn(f"{what} = {value * unit:g} {shown} is outside "
                          f"{low * unit:g}–{high * unit:g} {shown}, ten times beyond the range "
                          "the scaling laws were validated on: a unit slip? (--v-r in mm/s, "
                          "--q in m²/s, --m-dot in g/s, --rho in kg/m³, --L in m)", stacklevel=2)


def add_solve_parser(commands):
    solve = commands.add_parser(
        "solve", help="one condition: Λ, Pe, S, δ, D and I_d (optionally the field as PNG)",
        description="Solve one condition, given in physical units (--d-s, --d-l, one of --q, "
                    "--v-r, --m-dot, and --L) or directly as --lam and --pe.",
        epilog="Examples: segjax solve --d-s 1 --d-l 2 --v-r 1.8 --L 0.5; "
               "segjax solve --lam 1 --pe 300 --refine (finer grids until the estimated I_d "
               "error is within 1e-3)")
    add_condition_options(solve)
    direct = solve.add_argument_group("dimensionless condition")
    direct.add_argument("--lam", type=number, metavar="X",
                        help="segregation number Λ (negative: the large-particle equation)")
    direct.add_argument("--pe", type=number, metavar="X", help="Péclet number Pe")
    solve.add_argument("--c0", type=number, default=0.5,
                       help="feed concentration, in (0, 1), of the species solved for: the "
                            "small particles, or the large ones where --lam is negative "
                            "(default 0.5)")
    add_constants_option(solve)
    add_grid_options(solve)
    add_refine_options(solve)
    solve.add_argument("--richardson", action="store_true",
                       help="I_d extrapolated from the grid and its half grid "
                            "(Grid.richardson_half(): x and z halved for Crank-Nicolson, x "
                            "only for backward Euler); --png still draws the grid's own field")
    solve.add_argument("--table", action="store_true",
                       help="read I_d off the shipped table of converged solves instead of "
                            "solving (segjax.tabulated_intensity; Λ 1e-2 … 1e2, Pe 1 … 1e3, c0 "
                            "0.1 … 0.9: within 1e-3 of converged I_d there); no field, no "
                            "grid options")
    solve.add_argument("--png", metavar="FILE", help="write the field and the deposit as PNG")
    solve.add_argument("--overwrite", action="store_true", help="replace an existing --png")
    solve.add_argument("--json", action="store_true", help="print JSON (SI units) instead")
    solve.set_defaults(handler=run_solve)


def run_solve(args):
    import numpy as np

    import segjax
    from segjax._solve import check_solvable, computed_dtype

    grid = grid_from(args)
    tolerance = refine_tolerance(args)
    png = None if args.png is None else check_output(  # before any work: the path written
        args.png, args.overwrite, formats=(".png",), default_suffix=".png", option="--png")
    if args.richardson and args.refine:
        raise UsageError("--richardson and --refine do not go together (the refinement "
                         "chooses its own grids and estimates)")
    if args.table:
        given = [flag for flag, on in (("--refine", args.refine), ("--richardson",
                                       args.richardson), ("--png", args.png is not None),
                                       ("a grid option", grid_options_given(args))) if on]
        if given:
            raise UsageError(f"--table reads I_d off the table: {', '.join(given)} "
                             f"{'has' if len(given) == 1 else 'have'} nothing to act on (no "
                             "solve, no field)")
    if (line := ladder_note(args, grid)) is not None:
        note(line)
    direct = args.lam is not None or args.pe is not None
    physical = any(getattr(args, name) is not None
                   for name in ("d_s", "d_l", "q", "v_r", "m_dot", "L"))
    if direct and physical:
        raise UsageError("give either --lam/--pe or a physical condition, not both")
    if direct:
        if args.lam is None or args.pe is None:
            raise UsageError("--lam and --pe go together")
        if args.constants is not None:
            raise UsageError("--constants has no effect with --lam/--pe")
        inert = [flag for flag, value in (("--alpha", args.alpha), ("--rho", args.rho),
                                          ("--solid-fraction", args.solid_fraction),
                                          ("--gap", args.gap), ("--width", args.width))
                 if value is not None]
        if inert:  # they turn a physical condition into q: with Λ and Pe they did nothing
            raise UsageError(f"{', '.join(inert)} {'has' if len(inert) == 1 else 'have'} no "
                             "effect with --lam/--pe")
        result = {"lam": args.lam, "pe": args.pe}
        lam, pe = args.lam, args.pe
    else:
        missing = [flag for flag, value in (("--d-s", args.d_s), ("--d-l", args.d_l),
                                            ("--L", args.L)) if value is None]
        if args.q is None and args.v_r is None and args.m_dot is None:
            missing.append("one of --q, --v-r, --m-dot")
        if missing:
            raise UsageError(f"missing {', '.join(missing)} (or give --lam and --pe)")
        constants = constants_from(args.constants)
        if args.alpha is None:
            args.alpha = DEFAULT_HEAP_ANGLE_DEG
        q = _flow_rate(args)
        S, delta, D = (float(v) for v in segjax.kinematics(args.d_s, args.d_l, q, constants))
        lam, pe = (float(v) for v in segjax.dimensionless(args.d_s, args.d_l, q, args.L,
                                                          constants))
        if not (all(np.isfinite(v) for v in (S, lam)) and all(np.isfinite(v) and v > 0
                                                              for v in (delta, D, pe))):
            raise CommandError(
                f"the condition d_s = {args.d_s:g} m, d_l = {args.d_l:g} m, q = {q:g} m²/s, "
                f"L = {args.L:g} m is beyond what the scaling laws can evaluate in floating "
                f"point (|S| = {S:g} m, δ = {delta:g} m, D = {D:g} m²/s, Λ = {lam:g}, Pe = "
                f"{pe:g}); they were validated for d 0.5–4 mm, 1/3 < R < 3, v_r 0.1–100 mm/s, "
                "L 0.1–30 m")
        try:  # named by the condition given, not by a Λ or Pe the user never typed
            check_solvable(lam, pe, grid)
        except ValueError as error:
            raise CommandError(
                f"the condition d_s = {args.d_s:g} m, d_l = {args.d_l:g} m, q = {q:g} m²/s, "
                f"L = {args.L:g} m gives {error} (check --v-r, --q, --m-dot, --L and "
                "--constants)") from None
        v_r = float(segjax.rise_velocity_from_flow_rate(q, args.L, args.alpha))
        _warn_if_implausible(v_r, args.L)
        result = {"d_s": args.d_s, "d_l": args.d_l, "q": q, "L": args.L, "alpha_deg":
                  args.alpha, "v_r": v_r, "S": S, "delta": delta, "D": D, "lam": lam, "pe": pe}
    if args.table:
        return _table_result(args, result, lam, pe)
    refined = None
    if args.refine:
        # A picture shows the deposit: its grid is chosen for the deposit's L1 error as well.
        refine = segjax.refined_intensity if png is None else segjax.refined_deposit
        refined = refine(lam, pe, c0=args.c0, tolerance=tolerance, grid=grid)
        grid_used = refined.grids[int(refined.level)]
        status = refined.status
        value, resolved = float(refined.intensity), bool(refined.resolved)
        solution = None if png is None else segjax.solve(
            lam, pe, c0=args.c0, grid=grid_used, return_field=True, warn=False)
    else:
        grid_used = grid
        # With --richardson the extrapolated solve below warns, with the merged status.
        solution = segjax.solve(lam, pe, c0=args.c0, grid=grid, return_field=png is not None,
                                warn=not args.richardson)
        status = solution.status
        value, resolved = float(solution.intensity), bool(np.asarray(status.resolved))
        if args.richardson:
            half, order = grid.richardson_half()
            extrapolated, status = segjax.intensity(lam, pe, c0=args.c0, grid=grid,
                                                    richardson=True, return_status=True)
            result["richardson"] = {"plain_intensity": value, "order": order,
                                    "half_grid": f"{half.num_x} x {half.num_z}"}
            value, resolved = float(extrapolated), bool(np.asarray(status.resolved))
    result.update(
        # a negative --lam solves the large-particle equation: c and c0 are the large ones'
        species="large" if lam < 0 else "small",
        c0=args.c0, intensity=value, resolved=resolved,
        grid={"num_x": grid_used.num_x, "num_z": grid_used.num_z,
              "grading": grid_used.grading, "z_grading": grid_used.z_grading,
              "scheme": grid_used.scheme, "flux": grid_used.flux,
              "status_is_conservative": grid_used.status_is_conservative(),
              # the dtype the value was computed in: the grid's that gave it (a refined
              # value comes from the ladder's float64 grids, whatever --dtype asked)
              "dtype": computed_dtype(grid_used)},
        status={"cell_peclet": float(status.cell_peclet),
                "fallback_steps": int(status.fallback_steps),
                "bound_violation": float(status.bound_violation),
                "bound_limit": float(status.bound_limit),
                "deposit_jump": float(status.deposit_jump),
                "deposit_jump_limit": float(status.deposit_jump_limit),
                "converged": bool(status.converged),
                "first_order": bool(np.asarray(status.first_order))},
    )
    if refined is not None:
        error = float(refined.error)
        result["refinement"] = {
            "tolerance": tolerance, "first_grid": f"{grid.num_x} x {grid.num_z}",
            # null where the first grid resolved the condition (no estimate made)
            "error_estimate": error if np.isfinite(error) else None,
            # how the value was accepted: its estimate within the tolerance, else the status
            # of its grid (trusted at tolerances >= 1e-3); null where neither accepted it
            "resolved_by": (None if not resolved else "estimate" if error <= tolerance
                            else "status")}
        if png is not None:
            deposit_error = float(refined.deposit_error)
            result["refinement"].update(
                deposit_tolerance=refined.deposit_tolerance,
                deposit_error_estimate=deposit_error if np.isfinite(deposit_error) else None)
    if png is not None:
        _write_field_png(png, solution, result, overwrite=args.overwrite)
        result["png"] = str(png)
    if args.json:
        print(json.dumps(json_safe(result), indent=2))
    else:
        print(_format_solve(result))
    return EXIT_OK


def _table_result(args, result, lam, pe) -> int:
    """``segjax solve --table``: I_d off the tabulated intensity, printed like a solve."""
    import segjax
    from segjax._table import table_model

    species = "large" if lam < 0 else "small"
    try:
        value = float(segjax.tabulated_intensity(abs(lam), pe, c0=args.c0, species=species))
    except ValueError as error:
        small_c0 = 1.0 - args.c0 if species == "large" else args.c0
        raise CommandError(f"--table: (Λ, Pe, c0) = ({abs(lam):g}, {pe:g}, {small_c0:g}) is "
                           f"outside the table ({error}); leave out --table to solve it"
                           ) from None
    result.update(species=species, c0=args.c0, intensity=value, resolved=True,
                  model=dataclasses.asdict(table_model()))
    if args.json:
        print(json.dumps(json_safe(result), indent=2))
    else:
        print(_format_solve(result))
    return EXIT_OK


def _format_solve(r) -> str:
    def row(name, value, meaning=""):
        return f"{name:<5} = {value:<18} {meaning}".rstrip()

    lines = []
    if "d_s" in r:
        lines += [
            row("d_s", f"{r['d_s'] * 1e3:.4g} mm", "small-particle diameter"),
            row("d_l", f"{r['d_l'] * 1e3:.4g} mm", f"large-particle diameter "
                f"(R = {r['d_l'] / r['d_s']:.4g})"),
            row("q", f"{r['q']:.4g} m²/s", "2D flow rate"),
            row("v_r", f"{r['v_r'] * 1e3:.4g} mm/s", f"rise velocity (α = {r['alpha_deg']:g}°)"),
            row("L", f"{r['L']:.4g} m", "flowing-layer length"),
            row("|S|", f"{r['S'] * 1e3:.4g} mm", "percolation length (eq. 8)"),
            row("δ", f"{r['delta'] * 1e3:.4g} mm", "flowing-layer depth (eq. 9)"),
            row("D", f"{r['D'] * 1e6:.4g} mm²/s", "diffusion coefficient (eq. 10)"),
        ]
    else:
        lines.append("|S|, δ, D: not defined (Λ and Pe given directly)")
    value = r["intensity"]
    state = final_state(value)
    verdict = (f"{state} (threshold 1/e)" if state != "undetermined" else
               "undetermined: I_d is NaN or outside [0, 1] (see the warning)")
    lines += [
        row("Λ", f"{r['lam']:.6g}", "segregation number |S| L / δ²"),
        row("Pe", f"{r['pe']:.6g}", "Péclet number 2 q δ / (D L)"),
        # six decimals, or four significant digits where that would print 0.000000
        row("I_d", f"{value:.4e}" if 0 < abs(value) < 1e-4 else f"{value:.6f}",
            "intensity of segregation, c0 = "
            f"{r['c0']:.10g}{' (large particles)' if r.get('species') == 'large' else ''}: "
            f"{verdict}"),
    ]
    if "model" in r:
        lines.append(row("model", "table", "I_d off the tabulated intensity (converged "
                         f"solves, within 1e-3; table {r['model']['fingerprint']})"))
    else:
        lines.append(row("grid", f"{r['grid']['num_x']} × {r['grid']['num_z']}",
                         r["grid"]["dtype"] + _grid_verdict(r)))
    if "richardson" in r:
        x = r["richardson"]
        lines.append(f"I_d extrapolated (order {x['order']}) from the grid and its half grid "
                     f"{x['half_grid'].replace(' x ', ' × ')}; the grid alone gives "
                     f"{x['plain_intensity']:.6f}")
    if "png" in r:
        lines.append(f"field and deposit written to {r['png']}")
    return "\n".join(lines)


def _grid_verdict(r) -> str:
    """What the grid row adds to the dtype: how the value was accepted, or why not."""
    refinement = r.get("refinement")
    if refinement is None:
        return "" if r["resolved"] else (", NOT resolved: "
                                         + _why_unresolved(r["status"], r["grid"])
                                         + _other_routes(r))
    error = refinement["error_estimate"]
    if error is None:
        return f", resolved on the first grid (within {refinement['tolerance']:g})"
    where = ("" if f"{r['grid']['num_x']} x {r['grid']['num_z']}" == refinement["first_grid"]
             else f", refined from {refinement['first_grid'].replace(' x ', ' × ')}")
    if not r["resolved"]:
        verdict = "NOT within, the finest grid of the ladder"
    elif refinement["resolved_by"] == "status":  # the estimate is above: the status vouched
        verdict = "accepted by the status of the grid (resolved), although above"
    else:
        verdict = "within"
    deposit = refinement.get("deposit_error_estimate")
    deposit = ("" if deposit is None else f" (deposit: {deposit:.1e} in L1, tolerance "
               f"{refinement['deposit_tolerance']:g})")
    return (f"{where}; estimated I_d error {error:.1e}{deposit}: {verdict} the tolerance "
            f"{refinement['tolerance']:g}")


def _other_routes(r) -> str:
    """What else reaches the tolerance for an unresolved solve: --refine always, and --table
    where only I_d is asked for (no --png) and the condition lies in the table's domain."""
    from segjax._table import TABLE_TOLERANCE, solve_in_table_domain

    table = "png" not in r and bool(solve_in_table_domain(r["lam"], r["pe"], r["c0"]))
    return ("; --refine re-solves on finer grids to --tolerance"
            + ("; for I_d alone, --table reads it off the table of converged solves (within "
               f"{TABLE_TOLERANCE:g} here)" if table else ""))


def _why_unresolved(status, grid) -> str:
    reasons = []
    if status["cell_peclet"] > 2:
        reasons.append(f"cell Péclet {status['cell_peclet']:.3g} > 2 (num_z too small)")
    if status["fallback_steps"]:
        reasons.append(f"{status['fallback_steps']} backward-Euler fallback steps (num_x too "
                       "small for the front)")
    if status["bound_violation"] > status["bound_limit"]:
        reasons.append(f"the field leaves [0, 1] by {status['bound_violation']:.2g} > "
                       f"{status['bound_limit']:.2g} (keep the safeguard on, or a finer grid)")
    if status["deposit_jump"] > status["deposit_jump_limit"]:
        reasons.append(f"the deposit jumps by {status['deposit_jump']:.3g} > "
                       f"{status['deposit_jump_limit']:.3g} between x stations (num_x too small "
                       "for the front)")
    if not status["converged"]:
        reasons.append("Newton did not converge")
    if status.get("first_order"):
        return "; ".join(reasons + [
            "every x step is backward Euler (first order in x: never called resolved; its x "
            "error ~ C Δx is one the other checks cannot see): --richardson extrapolates it "
            "in x, or use Crank–Nicolson (the default scheme)"])
    if grid["status_is_conservative"]:
        return "; ".join(reasons) + (
            "; on front stations with moving z nodes as fine as --stiff the flag is "
            "conservative where Λ·Pe ≳ 100: the error there was measured within ~1e-3 up to "
            "Λ·Pe = 1e6 (larger --num-x, --num-z refine it)")
    if grid["grading"] == "front" and grid["z_grading"] == "interface":
        return "; ".join(reasons) + (
            "; front stations with moving z nodes coarser than --stiff (1024 × 128) were "
            "measured up to ~1e-2 off where Λ·Pe ≳ 100 (--stiff: within ~1e-3)")
    return "; ".join(reasons) + ("; a finer grid resolves it (--stiff where Λ·Pe ≳ 100, "
                                 "--accurate, --num-x, --num-z)")


def _write_field_png(path, solution, result, *, overwrite=False):
    """Field c(x, z) and deposit c(x, −1), the layout of the paper's Fig. 7 (c–f)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .._atomic import save_figure
    from .._drawing import field_mesh

    x_mesh, z_mesh, field = field_mesh(solution)
    c = "c_l" if result.get("species") == "large" else "c_s"  # whose field this is
    x = np.asarray(solution.x)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True,
                                         constrained_layout=True)
    mesh = top.pcolormesh(x_mesh, z_mesh, field, shading="gouraud", cmap="coolwarm_r", vmin=0,
                          vmax=1)
    figure.colorbar(mesh, ax=(top, bottom), label=f"${c}$ ({result.get('species', 'small')} "
                    "particles)", shrink=0.5, anchor=(0.0, 1.0))
    top.set_ylabel(r"$z/\delta$")
    top.set_title(f"Λ = {result['lam']:.4g}, Pe = {result['pe']:.4g}, "
                  f"I_d = {float(solution.intensity):.4f}")  # the drawn field's own
    bottom.plot(x, np.asarray(solution.deposit))
    bottom.set_ylim(-0.02, 1.02)
    bottom.set_xlabel("$x/L$")
    bottom.set_ylabel(f"${c}(x, z=-\\delta)$")
    try:
        save_figure(figure, path, overwrite=overwrite, dpi=120)
    finally:
        plt.close(figure)
