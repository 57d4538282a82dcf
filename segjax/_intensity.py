"""Deposit → Danckwerts' intensity of segregation (eq. 12) and the mass balance.

    I_d = ∫₀¹ (c(x, −1) − c̄)² dx / (c̄ (1 − c̄)),    c̄ = ∫₀¹ c(x, −1) dx

I_d = 0 is a fully mixed deposit, I_d = 1 a fully segregated one. All small grains fed in are
deposited, so c̄ = c0: the solver's quadrature weights make that hold to rounding.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ._validate import concrete

MIXED_THRESHOLD = 1.0 / math.e
"""I_d = 1/e ≈ 0.3679, the paper's boundary between mixed (below) and segregated (above)
final states, and the default level of contours and critical rates."""

IMPOSSIBLE_INTENSITY_MARGIN = 1e-6
"""How far I_d may lie outside [0, 1] before it counts as impossible (a deposit in [0, 1] has
0 ≤ I_d ≤ 1; a safeguarded solve keeps its bounds to ±1e-9)."""


def possible_intensity(value) -> np.ndarray:
    """Where I_d (a NumPy array or number) is finite and in [0, 1] within
    ``IMPOSSIBLE_INTENSITY_MARGIN``: False only where a march's columns left their bounds."""
    value = np.asarray(value, dtype=float)
    margin = IMPOSSIBLE_INTENSITY_MARGIN
    with np.errstate(invalid="ignore"):
        return np.isfinite(value) & (value >= -margin) & (value <= 1.0 + margin)


def final_state(value) -> str:
    """The verdict on one deposit of intensity ``value``: ``"segregated"`` above
    ``MIXED_THRESHOLD``, ``"mixed"`` at or below it, and ``"undetermined"`` where I_d is NaN or
    outside [0, 1] (:func:`possible_intensity`), which says nothing of the heap."""
    if not possible_intensity(value):
        return "undetermined"
    return "segregated" if float(value) > MIXED_THRESHOLD else "mixed"


def quadrature_weights(dx, theta):
    """Weights of the x stations that integrate what the θ-march deposits.

    Step n (length Δx_n, implicitness θ_n) gives Δx_n (1 − θ_n) to station n and Δx_n θ_n to
    station n + 1: the trapezoid rule for Crank–Nicolson (θ = 1/2), right-point for backward
    Euler. They sum to 1.
    """
    steps, implicitness = concrete(dx, "dx"), concrete(theta, "theta")
    if steps is not None and not np.all(steps > 0):
        raise ValueError(f"dx must hold step lengths > 0; got {steps[~(steps > 0)].ravel()[0]:g}")
    if implicitness is not None:
        outside = ~((implicitness >= 0) & (implicitness <= 1))
        if np.any(outside):
            raise ValueError("theta must be in [0, 1] (0 explicit, 1/2 Crank–Nicolson, 1 "
                             f"backward Euler); got {implicitness[outside].ravel()[0]:g}")
    dx = jnp.asarray(dx)
    zero = jnp.zeros((1,), dx.dtype)
    return jnp.concatenate([dx * (1.0 - theta), zero]) + jnp.concatenate([zero, dx * theta])


def intensity_from_moments(first_moment, second_moment, c0):
    """I_d from Σ w (c − c0) and Σ w (c − c0)²; free of cancellation when c ≈ c0."""
    mean = c0 + first_moment
    variance = second_moment - first_moment**2
    return variance / (mean * (1.0 - mean))


WEIGHT_SUM_TOLERANCE = 1e-6
"""How far Σ w may be from 1 in :func:`intensity_of_segregation` (float32 weights sum to 1
within a few 1e-7)."""

MIN_MINORITY_MEAN = 1e-150
"""The smallest mean share of either species that :func:`intensity_of_segregation` accepts:
below it the squares of the deviations underflow and I_d is 0/0 (the solver's smallest feed
in float64, ``segjax._solve.SOLVABLE_FEED``, is this value)."""

MIN_PROFILE_STEP = 1e-300
"""The smallest step between positions :func:`intensity_from_profile` accepts (below the
smallest normal float the trapezoid weights lose their digits and normalise to inf)."""

BOUND_TOLERANCE = 1e-6
"""How far a deposit value may lie outside [0, 1] (a solver's deposit keeps its bounds to
±1e-9)."""


def _check_deposit(deposit, stations):
    """A concrete deposit: one profile of ``stations`` finite concentrations in [0, 1] (within
    ``BOUND_TOLERANCE``), returned as a NumPy array; a traced one passes (None)."""
    array = concrete(deposit, "deposit")
    if array is None:
        return
    if array.shape != (stations,):
        raise ValueError(f"deposit must be one profile of {stations} values (one per station); "
                         f"got the shape {array.shape}")
    bad = ~(np.isfinite(array) & (array >= -BOUND_TOLERANCE) & (array <= 1.0 + BOUND_TOLERANCE))
    if np.any(bad):
        raise ValueError("deposit must hold concentrations: finite and in [0, 1]; got "
                         f"{array[bad].ravel()[0]:g}")
    return array


def intensity_of_segregation(deposit, weights):
    """I_d of a deposit profile sampled at stations with quadrature ``weights`` (Σ w = 1).

    ``deposit``: one profile of concentrations in [0, 1]; ``weights``: non-negative, one per
    station, summing to 1."""
    w = concrete(weights, "weights")
    if w is not None:
        if w.ndim != 1 or w.size < 2:
            raise ValueError("weights must be a 1-D array of one weight per station (at least "
                             f"2); got the shape {w.shape}")
        if not (np.all(np.isfinite(w)) and np.all(w >= 0.0)):
            raise ValueError("weights must be finite and ≥ 0; got "
                             f"{w[~(np.isfinite(w) & (w >= 0.0))].ravel()[0]:g}")
        total = float(np.sum(w))
        if abs(total - 1.0) > WEIGHT_SUM_TOLERANCE:
            raise ValueError("weights must sum to 1 (quadrature weights of x ∈ [0, 1]); got "
                             f"Σ w = {total:.8g}")
        c = _check_deposit(deposit, w.size)
        if c is not None:
            c = np.clip(c, 0.0, 1.0)
            mean, rest = float(np.sum(w * c)), float(np.sum(w * (1.0 - c)))
            if not min(mean, rest) >= MIN_MINORITY_MEAN:
                raise ValueError(
                    f"deposit holds one species only (c̄ = {mean:g}, 1 − c̄ = {rest:g}): "
                    "I_d = variance / (c̄ (1 − c̄)) needs both c̄ and 1 − c̄ at least "
                    f"{MIN_MINORITY_MEAN:g}")
    weights, deposit = jnp.asarray(weights), jnp.asarray(deposit)
    if weights.ndim != 1 or deposit.shape != weights.shape:  # shapes are known when traced too
        raise ValueError("intensity_of_segregation takes one profile: deposit and weights of "
                         f"one shape (N,); got {deposit.shape} and {weights.shape} (for a "
                         "batch, jax.vmap it or use Solution.intensity)")
    # Values within BOUND_TOLERANCE outside [0, 1] are rounding: clipped, so that I_d ≤ 1. The
    # species of the smaller mean carries the moments (c or 1 − c: the same variance), so
    # that a mean within rounding of 1 does not cancel in 1 − c̄.
    deposit = jnp.clip(deposit, 0.0, 1.0)
    share = jnp.sum(weights * deposit)
    minority = jnp.where(share <= 0.5, deposit, 1.0 - deposit)
    mean = jnp.sum(weights * minority)
    value = jnp.sum(weights * (minority - mean) ** 2) / (mean * (1.0 - mean))
    return jnp.clip(value, 0.0, 1.0)


def intensity_from_profile(x, deposit):
    """I_d of a measured profile c(x) on [0, 1], trapezoid rule on the given points.

    For data (a digitized deposit, DEM bins): x must increase and span the layer; the profile
    is renormalised by the length covered, so a profile on [a, b] ⊂ [0, 1] gives its own I_d.
    """
    points = concrete(x, "x")
    if points is not None:
        if points.ndim != 1 or points.size < 2:
            raise ValueError("x must be a 1-D array of at least 2 positions; got the shape "
                             f"{points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError(f"x must be finite; got {points[~np.isfinite(points)][0]:g}")
        steps = np.diff(points)
        if np.any(steps <= 0.0):
            i = int(np.flatnonzero(steps <= 0.0)[0])
            raise ValueError(f"x must increase strictly; got x[{i}] = {points[i]:g} then "
                             f"x[{i + 1}] = {points[i + 1]:g}")
        if np.any(steps < MIN_PROFILE_STEP):  # subnormal steps: weights of 0/0
            i = int(np.flatnonzero(steps < MIN_PROFILE_STEP)[0])
            raise ValueError(f"x must step by at least {MIN_PROFILE_STEP:g} (positions along "
                             f"the bin, 0 to 1); got x[{i}] = {points[i]:g} then x[{i + 1}] = "
                             f"{points[i + 1]:g}")
    x = jnp.asarray(x, dtype=float)
    deposit = jnp.asarray(deposit, dtype=float)
    dx = jnp.diff(x)
    weights = jnp.concatenate([dx, jnp.zeros(1)]) / 2 + jnp.concatenate([jnp.zeros(1), dx]) / 2
    return intensity_of_segregation(deposit, weights / jnp.sum(weights))

