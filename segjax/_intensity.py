"""Deposit → Danckwerts' intensity of segregation (eq. 12) and the mass balance.

    I_d = ∫₀¹ (c(x, −1) − c̄)² dx / (c̄ (1 − c̄)),    c̄ = ∫₀¹ c(x, −1) dx

I_d = 0 is a fully mixed deposit, I_d = 1 a fully segregated one. All small grains fed in are
deposited, so c̄ = c0: the solver's quadrature weights make that hold to rounding.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

MIXED_THRESHOLD = 1.0 / math.e
"""I_d = 1/e ≈ 0.3679, the paper's boundary between mixed (below) and segregated (above)
final states, and the default level of contours and critical rates."""


def quadrature_weights(dx, theta):
    """Weights of the x stations that integrate what the θ-march deposits.

    Step n (length Δx_n, implicitness θ_n) gives Δx_n (1 − θ_n) to station n and Δx_n θ_n to
    station n + 1: the trapezoid rule for Crank–Nicolson (θ = 1/2), right-point for backward
    Euler. They sum to 1.
    """
    zero = jnp.zeros((1,), dx.dtype)
    return jnp.concatenate([dx * (1.0 - theta), zero]) + jnp.concatenate([zero, dx * theta])


def intensity_from_moments(first_moment, second_moment, c0):
    """I_d from Σ w (c − c0) and Σ w (c − c0)²; free of cancellation when c ≈ c0."""
    mean = c0 + first_moment
    variance = second_moment - first_moment**2
    return variance / (mean * (1.0 - mean))


def intensity_of_segregation(deposit, weights):
    """I_d of a deposit profile sampled at stations with quadrature ``weights`` (Σ w = 1)."""
    mean = jnp.sum(weights * deposit)
    return jnp.sum(weights * (deposit - mean) ** 2) / (mean * (1.0 - mean))


def intensity_from_profile(x, deposit):
    """I_d of a measured profile c(x) on [0, 1], trapezoid rule on the given points.

    For data (a digitized deposit, DEM bins): x must increase and span the layer; the profile
    is renormalised by the length covered, so a profile on [a, b] ⊂ [0, 1] gives its own I_d.
    """
    x = jnp.asarray(x, dtype=float)
    deposit = jnp.asarray(deposit, dtype=float)
    dx = jnp.diff(x)
    weights = jnp.concatenate([dx, jnp.zeros(1)]) / 2 + jnp.concatenate([jnp.zeros(1), dx]) / 2
    return intensity_of_segregation(deposit, weights / jnp.sum(weights))

