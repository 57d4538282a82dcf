"""Does ``SolveStatus.resolved`` bound the deposit's L1 error? The resolved points of a plane.

``segjax.refined_deposit`` keeps a deposit without an estimate where its grid's status says
resolved (at a deposit tolerance ≥ 2e-3). This checks that on the (Λ, Pe) plane of
``benchmarks/plane.py`` (Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], ``--size`` per axis, log-spaced;
feed ``--c0``, 0.5 unless given): every point the default grid calls resolved is solved on
4096 × 512 (front stations, moving z nodes; its own uncertainty, the L1 distance to
2048 × 256, is printed), and the default grid's L1 error ∫₀¹ |c − c_ref| dx is tabulated.

    python benchmarks/status_deposit.py --size 40 --out benchmarks/results/status_deposit_40.md
    python benchmarks/status_deposit.py --size 40 --c0 0.9 \
        --out benchmarks/results/status_deposit_40_c0.9.md
"""

from __future__ import annotations

import time

import jax
import numpy as np
from _deposits import deposits
from _fingerprint import solver_fingerprint
from _output import emit
from _plane import feed_option, plane_arguments

import segjax
from segjax._refine import default_ladder
from segjax._refined_deposit import DEPOSIT_STATUS_TOLERANCE, deposit_distances

jax.config.update("jax_enable_x64", True)


def main():
    args, lam, pe = plane_arguments(__doc__, 40, feed_option)
    c0 = args.c0
    start = time.perf_counter()
    solved = segjax.solve(lam, pe, c0=c0, warn=False)
    resolved = np.asarray(solved.status.resolved)
    lam, pe = lam[resolved], pe[resolved]
    dx = list(np.broadcast_to(np.asarray(solved.x), np.shape(solved.deposit))[resolved])
    dc = list(np.asarray(solved.deposit)[resolved])
    top = default_ladder()[-1]
    rx, rc = deposits(lam, pe, top, batch=32, c0=c0)
    hx, hc = deposits(lam, pe, top.coarsened(), batch=32, c0=c0)
    seconds = time.perf_counter() - start
    error = deposit_distances(dx, dc, rx, rc)
    uncertainty = deposit_distances(rx, rc, hx, hc)
    worst = int(np.argmax(error))
    quantiles = np.quantile(error, [0.5, 0.9, 0.99])
    lines = [f"# The default grid's resolved deposits, {args.size} × {args.size} (Λ, Pe) plane, "
             f"c0 = {c0:g}", "",
             f"`python benchmarks/status_deposit.py --size {args.size} --c0 {c0:g}`. "
             "Solver fingerprint "
             f"{solver_fingerprint()}; {seconds:.0f} s (2-core CPU, compilation included). "
             f"Reference: {top.num_x} × {top.num_z}, front stations, moving z nodes; its "
             f"uncertainty (L1 distance to {top.num_x // 2} × {top.num_z // 2}): worst "
             f"{uncertainty.max():.1e}, median {np.median(uncertainty):.1e}.", "",
             "| resolved points | L1 error: median | 90 % | 99 % | worst | at (Λ, Pe) "
             f"| above {DEPOSIT_STATUS_TOLERANCE:g} |", "|---|---|---|---|---|---|---|",
             f"| {int(resolved.sum())} of {resolved.size} | {quantiles[0]:.1e} | "
             f"{quantiles[1]:.1e} | {quantiles[2]:.1e} | {error[worst]:.1e} | "
             f"({lam[worst]:.3g}, {pe[worst]:.3g}) | "
             f"{int(np.sum(error > DEPOSIT_STATUS_TOLERANCE))} |"]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
