"""Logit unknowns and a mass inside the cell: can 48 uniform z nodes place a thin layer?

An experiment, not a feature. On 48 uniform z nodes the solver's I_d, with x converged, is
within 1e−3 at about 68 % of the 12 × 12 (Λ, Pe) plane whatever its face flux: a layer thinner
than a cell, ~1/(Λ Pe h), is held by the nodes as if it sat at a cell boundary. This script
marches a column written in the logit φ = ln(c/(1 − c)), in which the zero-flux state
φ = −Λ Pe ∫ h dz + const is linear in z, and tries cell masses that place the layer inside
the cell. It is a self-contained prototype (not the library's march): vertex-centred cells on
uniform nodes, backward Euler on quadratic stations x = ξ², x converged by extrapolation
2 I_N − I_{N/2}, a damped Newton iteration per step (line search on the residual, up to
``--newton`` iterations).

Unknowns φ_i keep c = σ(φ_i) in (0, 1) by construction; a step whose equations have no root
there (or whose root the damped iteration does not reach) ends with a Newton iteration that
has not converged (the table's "Newton not converged" column), and then mass is lost.

Cell masses (u integrated exactly over each half cell, times the half cell's mean of c):

- ``node``: c_i on the whole cell (lumped; what the library does);
- ``logit``: c logit-linear between the nodes, φ at a face (φ_i + φ_{i+1})/2, the half
  cell's mean of σ from softplus differences (exact for the zero-flux state, sub-cell
  position of the layer included; the mass of cell i depends on its neighbours);
- ``eq``: the zero-flux profile through the node itself, φ_i ± P/2 at the faces
  (P = Λ Pe h̄ Δz per interval): a function of φ_i alone, so the step stays monotone; the
  feed column is given the node logits whose cells hold c0.

Face fluxes (w the normal velocity, h̄ the interval's mean shear, a = c_r (1 − c_l),
b = c_l (1 − c_r), B(P) = P/(e^P − 1)):

- ``capped``: the library's capped central flux (numerical diffusion where the cell Péclet
  number exceeds 2);
- ``midpoint``: w σ(φ_f) − σ(φ_f) σ(−φ_f) [Λ h̄ + (1/Pe)(φ_r − φ_l)/Δz], φ_f the face logit;
- ``logmean``: −(1/Pe)(c_r − c_l)/Δz − Λ h̄ (a − b)/(ln a − ln b) + w σ(φ_f);
- ``sg``: −(1/(Pe Δz)) [B(−P) a − B(P) b] + w σ(φ_f): a Scharfetter–Gummel flux in a and b,
  zero on the zero-flux state at any P, bilinear and monotone in (c_l, c_r), the upwind
  segregation flux −Λ h̄ c_r (1 − c_l) as P → ∞, central as P → 0;
- ``sg_upwind``: the same with the normal advection upwind, w c_r.

A variant ``mass:flux+mass:flux`` redoes a step whose Newton iteration failed with the second
pair, as the library's safeguard redoes one with backward Euler on the capped flux (here the
lumped mass and the capped flux, whose step is monotone); the redone column keeps its own mass
into the next step, so the deposit still balances the feed.

    python benchmarks/logit_march.py [--num-z 48] [--num-x 384 768]
        [--variants node:capped logit:logmean+node:capped ...] [--newton 40]
        [--out FILE [--overwrite]]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _output import add_out_options, emit, refuse_existing_out

from segjax._flow import normal_velocity, streamwise_profile

jax.config.update("jax_enable_x64", True)

PHI_MAX = 600.0  # |φ| bound of the iterates (σ' = e^−600 is still a normal float)
STEP_MAX = 50.0  # largest change of a logit in one Newton iteration
REFERENCE = Path(__file__).parent / "results" / "plane_reference_12.npz"
VARIANTS = ["node:capped", "node:sg", "node:sg_upwind", "logit:midpoint", "logit:logmean",
            "logit:sg", "eq:sg_upwind", "logit:logmean+node:capped", "logit:midpoint+node:capped"]


@jax.custom_jvp
def sig(t):
    """σ(t), with the derivative σ(t) σ(−t) (not 0 where σ(t) rounds to 1)."""
    return jax.nn.sigmoid(t)


@sig.defjvp
def _sig_jvp(primals, tangents):
    (t,), (dt,) = primals, tangents
    return jax.nn.sigmoid(t), jax.nn.sigmoid(t) * jax.nn.sigmoid(-t) * dt


def mean_sigma(a, b):
    """Mean of σ over φ linear from a to b, accurate near c = 0 and near c = 1."""
    upper = (a + b) > 0
    value = _mean_sigma_low(jnp.where(upper, -a, a), jnp.where(upper, -b, b))
    return jnp.where(upper, 1.0 - value, value)


def _mean_sigma_low(a, b):
    d = b - a
    small = jnp.abs(d) < 1e-3
    exact = (jnp.logaddexp(0.0, b) - jnp.logaddexp(0.0, a)) / jnp.where(small, 1.0, d)
    mid = 0.5 * (a + b)
    s = sig(mid)
    series = s + s * jax.nn.sigmoid(-mid) * (1 - 2 * s) * d * d / 24.0
    return jnp.where(small, series, exact)


def bernoulli(p):
    """B(P) = P/(e^P − 1), for any P."""
    small = jnp.abs(p) < 1e-8
    ps = jnp.where(small, 1.0, p)
    pos = ps > 0
    value_pos = ps * jnp.exp(-jnp.where(pos, ps, 0.0)) / (-jnp.expm1(-jnp.where(pos, ps, 1.0)))
    value_neg = ps / jnp.expm1(jnp.where(pos, -1.0, ps))
    return jnp.where(small, 1.0 - 0.5 * p, jnp.where(pos, value_pos, value_neg))


def make_solver(num_z, mass, flux, newton, fallback=None):
    """A batched solve (Λ, Pe, c0, stations) → (I_d, Newton failed, mass error, steps redone).

    ``fallback``: a (mass, flux) pair that redoes a step whose Newton iteration failed (the
    redone step's old column keeps the mass it was computed with, and the next step starts
    from the redone column's mass, so the deposit still balances the feed)."""
    z = np.linspace(-1.0, 0.0, num_z + 1)
    dz = 1.0 / num_z
    zf = 0.5 * (z[:-1] + z[1:])
    u_low = np.zeros(num_z + 1)
    u_up = np.zeros(num_z + 1)
    # the library's flow field: ∫ u dz over a half cell is the rise of w across it
    # (continuity), ∫ H dz = U, so h̄ = ΔU/Δz
    u_low[1:] = normal_velocity(z[1:]) - normal_velocity(zf)
    u_up[:-1] = normal_velocity(zf) - normal_velocity(z[:-1])
    w_f = jnp.asarray(normal_velocity(zf))
    h_bar = jnp.asarray(np.diff(streamwise_profile(z)) / dz)
    w_bed = float(normal_velocity(-1.0))
    u_low, u_up = jnp.asarray(u_low), jnp.asarray(u_up)

    def drop(one_minus_x, lam, inv_pe):  # P per interval
        return lam * one_minus_x * h_bar * dz / inv_pe

    def cell_mass(phi, one_minus_x, lam, inv_pe, mass=mass):  # per unit (1 − x)
        if mass == "eq":
            p = drop(one_minus_x, lam, inv_pe)
            low = u_low[1:] * mean_sigma(phi[1:], phi[1:] + 0.5 * p)
            up = u_up[:-1] * mean_sigma(phi[:-1] - 0.5 * p, phi[:-1])
        else:
            phi = jnp.clip(phi, -36.0, 36.0)  # beyond, c rounds to 0 or 1
            if mass == "node":
                return (u_low + u_up) * sig(phi)
            face = 0.5 * (phi[:-1] + phi[1:])
            low = u_low[1:] * mean_sigma(phi[1:], face)
            up = u_up[:-1] * mean_sigma(phi[:-1], face)
        zero = jnp.zeros(1)
        return jnp.concatenate([zero, low]) + jnp.concatenate([up, zero])

    def divergence(phi, one_minus_x, lam, inv_pe, flux=flux):
        c = sig(phi)
        lam_h = lam * one_minus_x * h_bar
        left, right = phi[:-1], phi[1:]
        face = sig(0.5 * (left + right))
        if flux == "capped":
            cl, cr = c[:-1], c[1:]
            extra = jnp.maximum(0.0, (jnp.abs(w_f) + jnp.abs(lam_h)) * dz / 2 - inv_pe)
            f = (w_f * 0.5 * (cl + cr) - lam_h * (0.5 * (cl + cr) - cl * cr)
                 - (inv_pe + extra) * (cr - cl) / dz)
        elif flux == "midpoint":
            mobility = face * jax.nn.sigmoid(-0.5 * (left + right))
            f = w_f * face - mobility * (lam_h + inv_pe * (right - left) / dz)
        elif flux == "logmean":
            both_high = (left + right) > 0
            jump = jnp.where(both_high, sig(-left) - sig(-right), sig(right) - sig(left))
            d = right - left
            small = jnp.abs(d) < 1e-4
            geometric = jnp.exp(0.5 * (jax.nn.log_sigmoid(right) + jax.nn.log_sigmoid(-left)
                                       + jax.nn.log_sigmoid(left) + jax.nn.log_sigmoid(-right)))
            mobility = jnp.where(small, geometric * (1 + d * d / 24.0),
                                 jump / jnp.where(small, 1.0, d))
            f = w_f * face - mobility * lam_h - inv_pe * jump / dz
        else:  # sg, sg_upwind
            a = sig(right) * sig(-left)
            b = sig(left) * sig(-right)
            p = drop(one_minus_x, lam, inv_pe)
            advected = c[1:] if flux == "sg_upwind" else face
            f = w_f * advected - (inv_pe / dz) * (bernoulli(-p) * a - bernoulli(p) * b)
        return jnp.concatenate([f, jnp.zeros(1)]) - jnp.concatenate([w_bed * c[:1], f])

    def tridiagonal_jacobian(f, phi):
        index = jnp.arange(phi.shape[0])
        lower = diag = upper = jnp.zeros_like(phi)
        for r in range(3):  # three probes give the three bands
            _, column = jax.jvp(f, (phi,), ((index % 3 == r).astype(phi.dtype),))
            diag = jnp.where(index % 3 == r, column, diag)
            lower = jnp.where(((index - 1) % 3 == r) & (index > 0), column, lower)
            upper = jnp.where(((index + 1) % 3 == r) & (index < phi.shape[0] - 1), column,
                              upper)
        return lower, diag, upper

    def step(phi, redone, x_old, x_new, lam, inv_pe):
        m_old = (1 - x_old) * cell_mass(phi, 1 - x_old, lam, inv_pe)
        if fallback is not None:
            m_old = jnp.where(redone, (1 - x_old) * cell_mass(phi, 1 - x_old, lam, inv_pe,
                                                              fallback[0]), m_old)
        p, failed = newton_solve(phi, m_old, x_old, x_new, lam, inv_pe, mass, flux)
        if fallback is None:
            return p, failed, False
        q, failed_again = newton_solve(phi, m_old, x_old, x_new, lam, inv_pe, *fallback)
        return jnp.where(failed, q, p), failed & failed_again, failed

    def newton_solve(phi, m_old, x_old, x_new, lam, inv_pe, mass, flux):
        def residual(p):
            return ((1 - x_new) * cell_mass(p, 1 - x_new, lam, inv_pe, mass) - m_old
                    + (x_new - x_old) * divergence(p, 1 - x_new, lam, inv_pe, flux))

        def iterate(carry):
            p, count, change = carry
            r = residual(p)
            lower, diag, upper = tridiagonal_jacobian(residual, p)
            d = jax.lax.linalg.tridiagonal_solve(lower[None], diag[None], upper[None],
                                                 -r[None, :, None])[0, :, 0]
            d = jnp.clip(jnp.where(jnp.isfinite(d), d, 0.0), -STEP_MAX, STEP_MAX)
            r0 = jnp.sum(r * r)

            def shorter(c):
                alpha, k, _ = c
                q = jnp.clip(p + 0.5 * alpha * d, -PHI_MAX, PHI_MAX)
                return 0.5 * alpha, k + 1, jnp.sum(residual(q) ** 2)

            def too_long(c):
                alpha, k, rn = c
                return (k < 10) & (rn > (1 - 1e-4 * alpha) * r0)

            first = jnp.sum(residual(jnp.clip(p + d, -PHI_MAX, PHI_MAX)) ** 2)
            alpha, _, rn = jax.lax.while_loop(too_long, shorter, (1.0, 0, first))
            new = jnp.clip(p + alpha * d, -PHI_MAX, PHI_MAX)
            change = jnp.max(jnp.abs(sig(new) - sig(p)))
            return new, count + 1, jnp.where(rn < 1e-29, 0.0, change)

        def going(carry):
            return (carry[1] < newton) & (carry[2] > 1e-13)

        # start where c is not rounded to 0 or 1: a saturated node's logit is not determined
        # by its equations and may have drifted far
        start = jnp.clip(phi, -36.0, 36.0)
        p, _, change = jax.lax.while_loop(going, iterate, (start, 0, 1.0))
        return p, change > 1e-10

    def solve(lam, pe, c0, x):
        inv_pe = 1.0 / pe
        phi = jnp.full(num_z + 1, jnp.log(c0 / (1 - c0)))
        if mass == "eq":  # node logits whose cells hold the feed's c0
            target = (u_low + u_up) * c0

            def newton_feed(p, _):
                value, slope = jax.jvp(lambda q: cell_mass(q, 1.0, lam, inv_pe) - target,
                                       (p,), (jnp.ones_like(p),))
                return jnp.clip(p - jnp.clip(value / slope, -4.0, 4.0), -PHI_MAX, PHI_MAX), None

            phi, _ = jax.lax.scan(newton_feed, phi, None, length=60)

        def advance(carry, stations):
            phi, redone, failed, count = carry
            p, failed_now, redone = step(phi, redone, *stations, lam, inv_pe)
            return (p, redone, failed | failed_now, count + redone), sig(p[0])

        (_, _, failed, count), deposit = jax.lax.scan(advance, (phi, False, False, 0),
                                                      (x[:-1], x[1:]))
        dx = jnp.diff(x)
        intensity = jnp.sum(dx * (deposit - c0) ** 2) / (c0 * (1 - c0))
        return intensity, failed, jnp.sum(dx * deposit) - c0, count

    return jax.jit(jax.vmap(solve, in_axes=(0, 0, None, None)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-z", type=int, default=48)
    parser.add_argument("--num-x", type=int, nargs=2, default=[384, 768],
                        help="two station counts N/2 and N; extrapolated 2 I_N − I_{N/2}")
    parser.add_argument("--variants", nargs="+", default=VARIANTS,
                        help="mass:flux, or mass:flux+mass:flux (a failed step redone"
                        " with the second)")
    parser.add_argument("--newton", type=int, default=40, help="Newton iterations per step")
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    stored = np.load(REFERENCE)
    lam, pe = stored["lam"], stored["pe"]
    reference, uncertainty = stored["intensity"], stored["uncertainty"]
    half, full = args.num_x
    lines = [
        f"Logit unknowns on {args.num_z} uniform z nodes, backward Euler on {half} and {full}"
        f" quadratic stations extrapolated, the {int(np.sqrt(lam.size))}² (Λ, Pe) plane"
        f" (Λ {lam.min():g}–{lam.max():g}, Pe {pe.min():g}–{pe.max():g}, c0 = 0.5) against"
        f" its stored reference (fingerprint {stored['fingerprint']}). Command:"
        f" `python benchmarks/logit_march.py {' '.join(sys.argv[1:])}`.",
        "",
        "| mass | flux | redone with | steps redone |"
        " within 1e−3 | worst / median ΔI_d | Newton not converged (points) |"
        " within 1e−3 where every step converged | largest mass error |"
        " s (both solves, compilation included) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for variant in args.variants:
        primary, _, redo = variant.partition("+")
        mass, flux = primary.split(":")
        fallback = tuple(redo.split(":")) if redo else None
        solve = make_solver(args.num_z, mass, flux, args.newton, fallback)
        start = time.perf_counter()
        results = [jax.block_until_ready(solve(
            jnp.asarray(lam), jnp.asarray(pe), 0.5, jnp.asarray(np.linspace(0.0, 1.0, n + 1) ** 2)))
            for n in (half, full)]
        seconds = time.perf_counter() - start
        (i_half, fail_half, _, _), (i_full, fail_full, mass_error, redone) = (
            [np.asarray(v) for v in r] for r in results)
        extrapolated = 2 * i_full - i_half
        error = np.abs(extrapolated - reference)
        within = error <= 1e-3 + uncertainty
        failed = fail_half | fail_full
        rooted = ~failed
        lines.append(
            f"| {mass} | {flux} | {redo.replace(':', ', ') or '–'} | {int(redone.sum())} |"
            f" {100 * within.mean():.1f} % | {np.nanmax(error):.1e} /"
            f" {np.nanmedian(error):.1e} | {int(failed.sum())} |"
            f" {int((within & rooted).sum())} of {int(rooted.sum())} |"
            f" {np.nanmax(np.abs(mass_error)):.1e} | {seconds:.0f} |")
        print(lines[-1], flush=True)
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
