"""The fitted face flux: the exact two-point flux of the segregation–diffusion part.

Between two nodes z_i and z_{i+1} = z_i + Δz, hold the segregation–diffusion flux
J_s = −Λ h c (1 − c) − (1/Pe) ∂z c constant and h at its interval mean h̄ = (1/Δz) ∫ h dz.
Then c solves a Riccati equation with constant coefficients, D = 1/Pe, λ = Λ h̄:

    D ∂z c = λ c² − λ c − J_s = λ [(c − 1/2)² − r²],    r² = 1/4 + J_s / λ.

With y = c − 1/2 and ω = λ r / D its solution is the Möbius map
y(Δz) = (y_l C − r² S) / (C − y_l S), C = cosh ωΔz, S = (λ/D) sinh(ωΔz)/ω (cos and sin where
ω² < 0). Asking it to reach c_r from c_l and clearing denominators gives one relation
between J_s and the two node values, free of any division by λ or D:

    R = J_s + D (c_r − c_l) g(ω²) + λ [(c_l + c_r)/2 − c_l c_r] = 0,
    g(ω²) = ω coth(ωΔz),   ω² = (λ²/4 + λ J_s) / D².

This is the Scharfetter–Gummel (Il'in–Allen–Southwell) construction carried over from a
linear drift to the logistic mobility c (1 − c), and it keeps the three properties that make
it the right flux here:

- exact for the zero-flux state at any cell Péclet number: J_s = 0 gives ωΔz = P/2,
  P = Λ Pe h̄ Δz, and R = 0 reads (c_l − c_r) coth(P/2) = c_l + c_r − 2 c_l c_r, which is
  logit c_r − logit c_l = −P, i.e. logit c = −Λ Pe ∫ h dz + const at the nodes;
- consistent and central where the grid resolves the layer: as ωΔz → 0, g → 1/Δz and
  J_s → −D (c_r − c_l)/Δz − λ [(c_l + c_r)/2 − c_l c_r] (second order);
- upwind where it does not: as |P| → ∞ the roots tend to J_s = −λ c_l (1 − c_l) or
  −λ c_r (1 − c_r), the Godunov flux of −λ c (1 − c); and 1/Pe stays in R at every cell
  Péclet number, so ∂/∂Pe of the solution is the physical one, never zero.

The normal advection w c is added centrally, w_f (v_l + v_r)/2 (its cell Péclet number is at
most Pe Δz / 2; an exponential fit of w would add the numerical diffusion that the capped
flux adds, which is what costs accuracy at high Pe). The face flux in the march is
F = w_f v_f + J_s, in the departure form of ``flux`` (the w c0 part cancels by continuity).

The flux is not an explicit function of (c_l, c_r): the march carries F on each face as an
unknown beside the node values, and Newton solves the cell balances and the face relations
together (``fitted_march``); the face relations are eliminated per face, which leaves a
tridiagonal system in the node increments.
"""

from __future__ import annotations

import jax.numpy as jnp

from .column import Column, Physics

MIN_ARGUMENT = -(0.95 * jnp.pi) ** 2
"""Lower clamp of (ωΔz)²: below −π² the two-point solution passes through infinity (a flux
that no bounded profile carries); the clamp keeps Newton's iterates on the bounded branch."""

_SERIES = 1e-4


def coth_fit(t):
    """G(t) = √t coth √t (t > 0), √−t cot √−t (t < 0), and G'(t); G(0) = 1, G'(0) = 1/3.

    An entire function of t = (ωΔz)², increasing; g(ω²) = G((ωΔz)²)/Δz.
    """
    positive = t > _SERIES
    negative = t < -_SERIES
    u = jnp.sqrt(jnp.where(positive, t, 1.0))
    coth = 1.0 / jnp.tanh(u)
    value_pos = u * coth
    slope_pos = (coth - u * (coth * coth - 1.0)) / (2.0 * u)
    rho = jnp.sqrt(jnp.where(negative, -t, 1.0))
    cot = jnp.cos(rho) / jnp.sin(rho)
    value_neg = rho * cot
    slope_neg = (rho * (1.0 + cot * cot) - cot) / (2.0 * rho)
    value_series = 1.0 + t / 3.0 - t * t / 45.0
    slope_series = 1.0 / 3.0 - 2.0 * t / 45.0
    value = jnp.where(positive, value_pos, jnp.where(negative, value_neg, value_series))
    slope = jnp.where(positive, slope_pos, jnp.where(negative, slope_neg, slope_series))
    return value, slope


def lam_h_intervals(phi, physics: Physics, column: Column):
    """λ = Λ h̄ = Λ (1 − x) × (mean of H over each interval) at 1 − x = ``phi``."""
    return physics.lam * (phi * column.shear_intervals)


def face_relation(v, flux, phi, physics: Physics, column: Column):
    """The face relations R(F, v_l, v_r) and their partial derivatives.

    Args:
        v: node departures, (N_z + 1,) or (N_z + 1, B).
        flux: face fluxes F (departure form), (N_z,) or (N_z, B).

    Returns:
        ``(R, ∂R/∂F, ∂R/∂v_l, ∂R/∂v_r)``, each of the shape of ``flux``.
    """
    dz = column.dz
    w = column.w_faces
    lam_h = lam_h_intervals(phi, physics, column)
    diffusivity = physics.inv_pe
    v_left, v_right = v[:-1], v[1:]
    v_face = 0.5 * (v_left + v_right)
    c0 = physics.c0
    segregation = flux - w * v_face  # J_s
    scale = (dz / diffusivity) ** 2
    argument = (0.25 * lam_h * lam_h + lam_h * segregation) * scale  # (ωΔz)²
    clamped = argument < MIN_ARGUMENT
    g, g_slope = coth_fit(jnp.maximum(argument, MIN_ARGUMENT))
    jump = v_right - v_left
    # (c_l + c_r)/2 − c_l c_r in the departure form, free of cancellation for small v
    mobility = c0 * (1.0 - c0) + (1.0 - 2.0 * c0) * v_face - v_left * v_right
    residual = segregation + diffusivity * jump * g / dz + lam_h * mobility
    # ∂R/∂J_s through g; J_s = F − w v_f
    d_segregation = jnp.where(clamped, 0.0, diffusivity * jump * g_slope * lam_h * scale / dz)
    d_flux = 1.0 + d_segregation
    d_left = (-diffusivity * g / dz + lam_h * (0.5 - c0 - v_right)
              - 0.5 * w * d_flux)
    d_right = (diffusivity * g / dz + lam_h * (0.5 - c0 - v_left)
               - 0.5 * w * d_flux)
    return residual, d_flux, d_left, d_right


def feed_flux(phi, physics: Physics, column: Column, like):
    """The fitted flux of the uniform feed column (v = 0), exactly: F = −Λ h̄ c0 (1 − c0)
    (with v_l = v_r the relation's root is r² = (c0 − 1/2)²). ``like``: an array of the
    faces' shape and dtype."""
    lam_h = lam_h_intervals(phi, physics, column)
    return jnp.zeros_like(like) - lam_h * physics.c0 * (1.0 - physics.c0)


def net_flux(v, flux, column: Column):
    """G_i = F_{i+1/2} − F_{i−1/2}, the bottom face carrying the outflow w(−1) v_0."""
    zero = jnp.zeros_like(v[:1])
    return jnp.concatenate([flux, zero]) - jnp.concatenate([column.w_bottom * v[:1], flux])
