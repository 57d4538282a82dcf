"""A fit beyond the paper's band with I_d off the table: the data of ``fit_beyond_band.py``.

The same synthetic material (C_S = 1.0, C_D = 0.02; Λ·Pe ≈ 60–500, Pe up to ≈ 800), its two
I_d sweeps made on 4096 × 512 and its δ, D and |S| values, fitted from the paper's constants,
but with the model's I_d read off :func:`segjax.tabulated_intensity` (through
:func:`segjax.dimensionless`, so that ``jax.jacfwd`` gives the residuals' Jacobian in the five
log-constants) and δ, D, |S| from :func:`segjax.kinematics`. The fit is Gauss–Newton with
Levenberg damping on θ = log(constants), as ``segjax.fit`` steps, written out here in a few
lines: it is a recipe for I_d-only data, not the library's ``fit`` (which also fits deposits,
and reports). Standard errors from (JᵀJ)⁻¹ at the optimum.

Prints, per data variant (without noise, and with noise of seed 0): wall time (first call,
compilation included), steps, χ²/dof, and each constant's relative error against the truth
(and in standard errors), beside ``fit_beyond_band.py``'s stored rows for the default grid and
``grid="refined"`` (``results/fit_beyond_band*.md``).

    python benchmarks/fit_table.py [--out results/fit_table.md]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from _output import add_out_options, emit, refuse_existing_out
from fit_beyond_band import TRUE, observation_sets

import segjax


def residual_function(sets):
    """r(θ) = (model − observed) / σ over every point of ``sets`` (I_d and kinematic sets)."""
    intensity = [s for s in sets if s.kind == "intensity"]
    kinematic = [s for s in sets if s.kind in ("delta", "D", "S")]
    if len(intensity) + len(kinematic) != len(sets):
        raise SystemExit("the table predicts I_d, δ, D and |S| only; deposits need the solver")
    rows = [np.concatenate(a) for a in zip(*(s.control_parameters() for s in intensity),
                                          strict=True)]
    feeds = np.concatenate([np.full(s.num_points, s.c0) for s in intensity])
    k_rows = [np.concatenate(a) for a in zip(*(s.control_parameters()[:3] for s in kinematic),
                                            strict=True)]
    k_kind = np.concatenate([np.full(s.num_points, ("delta", "D", "S").index(s.kind))
                             for s in kinematic])
    observed = jnp.asarray(np.concatenate([s.values for s in intensity + kinematic]))
    sigma = jnp.asarray(np.concatenate([s.sigma for s in intensity + kinematic]))

    def residuals(theta):
        constants = segjax.ScalingConstants.from_array(jnp.exp(theta))
        lam, pe = segjax.dimensionless(*rows, constants=constants)
        value = segjax.tabulated_intensity(lam, pe, c0=feeds)
        S, delta, D = segjax.kinematics(*k_rows, constants=constants)
        kin = jnp.where(k_kind == 0, delta, jnp.where(k_kind == 1, D, S))
        return (jnp.concatenate([value, kin]) - observed) / sigma

    return residuals


def gauss_newton(residuals, theta, max_steps=100, tolerance=1e-10):
    """Levenberg-damped Gauss–Newton on ½ Σ r²; a trial with a non-finite or higher misfit
    (a point leaving the table's domain gives NaN) is refused and the damping raised."""
    jacobian = jax.jit(jax.jacfwd(residuals))
    misfit = jax.jit(lambda t: 0.5 * jnp.sum(residuals(t) ** 2))
    damping, value = 1e-3, float(misfit(theta))
    for step in range(1, max_steps + 1):
        J, r = np.asarray(jacobian(theta)), np.asarray(residuals(theta))
        normal, gradient = J.T @ J, J.T @ r
        while True:
            delta = np.linalg.solve(normal + damping * np.diag(np.diag(normal)), -gradient)
            trial = float(misfit(theta + delta))
            if np.isfinite(trial) and trial <= value:
                break
            damping *= 10.0
            if damping > 1e12:
                return theta, value, step, J
        theta, decrease, value = theta + delta, value - trial, trial
        damping = max(damping / 10.0, 1e-9)
        if decrease <= tolerance * max(value, 1.0):
            break
    return theta, value, step, np.asarray(jacobian(theta))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    rows = []
    for label, seed in (("without noise", None), ("noise, seed 0", 0)):
        sets, _ = observation_sets(seed)
        residuals = residual_function(sets)
        start = time.perf_counter()
        theta0 = jnp.log(jnp.asarray(segjax.PAPER_CONSTANTS))
        theta, value, steps, J = gauss_newton(residuals, theta0)
        seconds = time.perf_counter() - start
        errors = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))  # of θ = log constants
        dof = J.shape[0] - J.shape[1]
        cells = []
        for k, name in enumerate(segjax.CONSTANT_NAMES):
            truth = np.log(getattr(TRUE, name))
            cells.append(f"{np.exp(theta[k] - truth) - 1:+.2%} "
                         f"({(theta[k] - truth) / errors[k]:+.1f} σ)")
        rows.append(f"| {label} | {seconds:.1f} | {steps} | {2 * value / dof:.2f} | "
                    + " | ".join(cells) + " |")
    header = ("# A fit beyond the paper's band with I_d off the table\n\n"
              "The data of `fit_beyond_band.py` (I_d on 4096 × 512; 12 I_d points, 18 "
              "kinematic points), fitted from the paper's constants by Gauss–Newton on "
              "`segjax.tabulated_intensity` and `segjax.kinematics`. Wall time on this machine, "
              "first call (compilation included). Each constant: relative error against the "
              "truth (error / its standard error).\n\n"
              "| data | s | steps | χ²/dof | " + " | ".join(segjax.CONSTANT_NAMES)
              + " |\n|" + "---|" * 9)
    emit(header + "\n" + "\n".join(rows) + "\n", args.out)


if __name__ == "__main__":
    main()
