"""Does ``SolveStatus.resolved`` vouch for ∂I_d/∂Λ and ∂I_d/∂Pe? The resolved points of a plane.

``segjax.refined_intensity(..., derivative_tolerance=r)`` keeps a point's derivatives without
an estimate where its grid's status says resolved (at r ≥ 2 %,
``segjax._refined_derivatives.DERIVATIVE_STATUS_TOLERANCE``). This checks that on the
(Λ, Pe) plane of ``benchmarks/plane.py`` (Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], ``--size`` per
axis, log-spaced; feed ``--c0``, 0.5 unless given): at every point the default grid calls
resolved, its forward-mode derivatives are compared with those of ``Grid.accurate()``
(1024 × 384, quadratic stations)
extrapolated against its half grid, D_ref = D_h + (D_h − D_2h)/3 (second order where the
grid resolves the layer, which a point the coarser default grid resolves is; the
uncertainty |D_h − D_2h|/3 is printed). A derivative counts as accepted under the rule of the
refinement: relative error ≤ 2 %, or |p| |ΔD| ≤ 1e-4 (``LOG_DERIVATIVE_FLOOR``, for
derivatives near zero where I_d saturates). The same reference gives I_d itself, checked
against ``STATUS_TOLERANCE`` (1e-3 absolute), the error the status vouches for.

    python benchmarks/status_derivatives.py --size 40 \
        --out benchmarks/results/status_derivatives_40.md
    python benchmarks/status_derivatives.py --size 40 --c0 0.2 \
        --out benchmarks/results/status_derivatives_40_c0.2.md
"""

from __future__ import annotations

import time

import jax
import numpy as np
from _fingerprint import solver_fingerprint
from _output import emit
from _plane import feed_option, plane_arguments

from segjax import Grid
from segjax._refine import STATUS_TOLERANCE
from segjax._refined_derivatives import (
    DERIVATIVE_STATUS_TOLERANCE,
    LOG_DERIVATIVE_FLOOR,
    derivatives_on,
    status_vouches_for_derivatives,
)

jax.config.update("jax_enable_x64", True)


def main():
    args, lam, pe = plane_arguments(__doc__, 40, feed_option)
    c0 = args.c0
    start = time.perf_counter()
    _, status, _, _ = derivatives_on(Grid(), lam, pe, c0)
    resolved = np.asarray(status.resolved)
    lam, pe = lam[resolved], pe[resolved]
    value, _, d_lam, d_pe = derivatives_on(Grid(), lam, pe, c0)
    fine = Grid.accurate()
    fine_value, fine_status, fine_lam, fine_pe = derivatives_on(fine, lam, pe, c0)
    half_value, _, half_lam, half_pe = derivatives_on(fine.coarsened(), lam, pe, c0)
    seconds = time.perf_counter() - start
    reference = fine_value + (fine_value - half_value) / 3.0
    error = np.abs(value - reference)
    worst = int(np.argmax(error))
    q = np.quantile(error, [0.5, 0.99])
    value_row = (f"| I_d (absolute) | {q[0]:.1e} | {q[1]:.1e} | {error[worst]:.1e} at "
                 f"({lam[worst]:.3g}, {pe[worst]:.3g}) | – | "
                 f"{int(np.sum(error > STATUS_TOLERANCE))} | "
                 f"{np.max(np.abs(fine_value - half_value)) / 3.0:.1e} (absolute) |")
    rows = []
    for name, value, fine_d, half_d, p in (("∂I_d/∂Λ", d_lam, fine_lam, half_lam, lam),
                                            ("∂I_d/∂Pe", d_pe, fine_pe, half_pe, pe)):
        reference = fine_d + (fine_d - half_d) / 3.0
        uncertainty = np.abs(fine_d - half_d) / 3.0
        with np.errstate(invalid="ignore", divide="ignore"):
            relative = np.abs(value - reference) / np.abs(reference)
            ref_relative = uncertainty / np.abs(reference)
        floor = np.abs(value - reference) * np.abs(p) <= LOG_DERIVATIVE_FLOOR
        off = (relative > DERIVATIVE_STATUS_TOLERANCE) & ~floor
        worst = int(np.nanargmax(np.where(floor, 0.0, relative)))
        q = np.nanquantile(relative, [0.5, 0.99])
        rows.append(
            f"| {name} | {q[0]:.1e} | {q[1]:.1e} | {relative[worst]:.1e} at "
            f"({lam[worst]:.3g}, {pe[worst]:.3g}) | {int(np.sum(relative > 0.02))} | "
            f"{int(off.sum())} | {np.nanmax(ref_relative):.1e} |")
    lines = [f"# The default grid's resolved derivatives, {args.size} × {args.size} (Λ, Pe) "
             f"plane, c0 = {c0:g}", "",
             f"`python benchmarks/status_derivatives.py --size {args.size} --c0 {c0:g}`. "
             "Solver fingerprint "
             f"{solver_fingerprint()}; {seconds:.0f} s (2-core CPU, compilation included). "
             f"{int(resolved.sum())} of {resolved.size} points resolved on the default grid "
             f"(96 × 48); reference: forward-mode derivatives on {fine.num_x} × {fine.num_z} "
             "extrapolated against its half grid (all of them resolved there: "
             f"{bool(np.all(fine_status.resolved))}). Relative error |D − D_ref| / |D_ref|; "
             f"'beyond the rule': above {DERIVATIVE_STATUS_TOLERANCE:.0%} and "
             f"|p| |ΔD| > {LOG_DERIVATIVE_FLOOR:g}; for I_d, above {STATUS_TOLERANCE:g}. "
             "At this feed the status stands in for derivative estimates "
             f"(`status_vouches_for_derivatives`): "
             f"{'yes' if status_vouches_for_derivatives(lam, c0).all() else 'no'}.", "",
             "| derivative | median | 99 % | worst (outside the floor) | above 2 % "
             "| beyond the rule | reference uncertainty, worst relative |",
             "|---|---|---|---|---|---|---|", value_row, *rows]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
