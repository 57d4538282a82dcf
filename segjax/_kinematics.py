"""From control parameters to the kinematic parameters (S, δ, D) and to (Λ, Pe).

Control parameters (SI units): small and large particle diameters d_s, d_l (m), the 2D flow
rate q (m²/s) and the flowing-layer length L (m). With d̄ = (d_s + d_l)/2, R = d_l/d_s and
Q = q / sqrt(g d̄³) (eqs. 8–10 of the paper):

    |S| = C_S d_s ln R,    δ = C_δ d̄ Q^{β_δ},    D = C_D sqrt(g d̄³) (d̄/δ)² Q^{β_D}

and the two groups of the transport equation (eq. 5):

    Λ  = |S| L / δ²        (advection time / segregation time)
    Pe = 2 q δ / (D L)     (diffusion time / advection time)

The flow rate comes from the rise velocity of the heap, or from a mass feed (eq. 4):

    q = v_r L cos α = ṁ L cos α / (ρ f T W).

Every function here is plain ``jax.numpy``: it accepts arrays, and ``jit``, ``vmap`` and
``grad`` pass through it (also with respect to the :class:`ScalingConstants`).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ._constants import GRAVITY, ScalingConstants, check_constants
from ._validate import check_positive, check_range, concrete, point_shape

DEFAULT_HEAP_ANGLE_DEG = 24.0
"""Default heap angle α in degrees: the inclination of the DEM bottom wall, which the paper
calls similar to the dynamic angle of repose of glass beads (the experiments give none)."""

SIZE_RATIO_VALIDATED = 3.0
"""Largest R = d_l/d_s for which the percolation law (eq. 8) was validated."""


class Kinematics(NamedTuple):
    """Kinematic parameters of the flowing layer, SI units.

    Attributes:
        S: percolation length |S|, m.
        delta: flowing-layer depth δ, m.
        D: diffusion coefficient, m²/s.
    """

    S: jnp.ndarray
    delta: jnp.ndarray
    D: jnp.ndarray


PLAUSIBLE_DIAMETER = (1e-5, 0.1)
"""Diameters (m) outside which a warning asks whether the unit is right: grains from 10 µm to
10 cm (the scaling laws were measured on 1–4 mm glass beads; 1 given for 1 mm is 1 m)."""
PLAUSIBLE_RISE_VELOCITY = (1e-5, 1.0)
"""Rise velocities v_r (m/s) accepted without a warning where data or a command state them:
ten times beyond the range the scaling laws were validated on (0.1–100 mm/s) either way, so
that a value in mm/s read as m/s (or the reverse) is flagged."""
PLAUSIBLE_LAYER_LENGTH = (0.01, 300.0)
"""Layer lengths L (m) accepted without a warning: ten times beyond the validated 0.1–30 m."""


def _check_sizes(d_s, d_l):
    check_positive("d_s", d_s, "m")
    check_positive("d_l", d_l, "m")
    ds, dl = concrete(d_s), concrete(d_l)
    if ds is None or dl is None:
        return
    low, high = PLAUSIBLE_DIAMETER
    for name, d in (("d_s", ds), ("d_l", dl)):
        odd = (d < low) | (d > high)
        if np.any(odd):
            warnings.warn(f"{name} = {float(d[odd].ravel()[0]):g} m is outside {low:g}–{high:g} "
                          "m: diameters are in metres (the scaling laws were measured on 1–4 mm "
                          "glass beads)", stacklevel=3)
    ratio = np.broadcast_to(dl / ds, np.broadcast_shapes(ds.shape, dl.shape))
    if np.any(ratio < 1.0):
        raise ValueError(
            "d_l must be at least d_s (d_l is the large diameter); got d_s = "
            f"{float(np.ravel(np.broadcast_to(ds, ratio.shape))[np.argmin(ratio)]):g} m, "
            f"d_l = {float(np.ravel(np.broadcast_to(dl, ratio.shape))[np.argmin(ratio)]):g} m"
        )
    if np.any(ratio > SIZE_RATIO_VALIDATED):
        warnings.warn(
            f"size ratio R = d_l/d_s = {float(np.max(ratio)):.3g} is above "
            f"{SIZE_RATIO_VALIDATED:g}: the percolation law |S| = C_S d_s ln R (eq. 8) was "
            "validated for 1/3 < R < 3 and is extrapolated here",
            stacklevel=3,
        )


def kinematics(d_s, d_l, q, constants: ScalingConstants | None = None, g=GRAVITY) -> Kinematics:
    """Percolation length |S|, layer depth δ and diffusion coefficient D (eqs. 8–10).

    Args:
        d_s: small-particle diameter, m.
        d_l: large-particle diameter, m (≥ d_s; R = d_l/d_s = 1 gives S = 0).
        q: 2D volumetric flow rate per unit width, m²/s.
        constants: the scaling constants; the paper's by default.
        g: gravitational acceleration, m/s².

    Returns:
        :class:`Kinematics` ``(S, delta, D)`` in m, m, m²/s, broadcast over the inputs.

    Example:
        The heap of the paper's Fig. 7 (1 mm and 2 mm beads, q = 8.2e-4 m²/s): |S| ≈ 0.18 mm,
        δ ≈ 10 mm, D ≈ 1.8 mm²/s.

        >>> import segjax
        >>> S, delta, D = segjax.kinematics(1e-3, 2e-3, 8.2e-4)
        >>> print(f"{S * 1e3:.3f} mm, {delta * 1e3:.2f} mm, {D * 1e6:.2f} mm²/s")
        0.180 mm, 10.42 mm, 1.76 mm²/s
    """
    point_shape(d_s=d_s, d_l=d_l, q=q, g=g)
    _check_sizes(d_s, d_l)
    check_positive("q", q, "m^2/s")
    check_positive("g", g, "m/s^2")
    c = check_constants(constants)
    point_shape(d_s=d_s, d_l=d_l, q=q, g=g,  # array-valued constants are points too
                **{f"constants.{name}": value for name, value in zip(c._fields, c, strict=True)})
    d_s, d_l, q, g = (jnp.asarray(a, dtype=float) for a in (d_s, d_l, q, g))
    d_mean = 0.5 * (d_s + d_l)
    velocity_scale = jnp.sqrt(g * d_mean**3)  # sqrt(g d̄³), m²/s
    flow_number = q / velocity_scale  # Q, dimensionless
    # d_l < d_s arrives here only traced (checked above otherwise): NaN, not a negative |S|
    # that the solver would take for the large-particle equation.
    S = jnp.where(d_l >= d_s, c.C_S * d_s * jnp.log(d_l / d_s), jnp.nan)
    delta = c.C_delta * d_mean * flow_number**c.beta_delta
    D = c.C_D * velocity_scale * (d_mean / delta) ** 2 * flow_number**c.beta_D
    _check_representable(d_s, d_l, q, flow_number, delta, D)
    return Kinematics(S=S, delta=delta, D=D)


def _check_representable(d_s, d_l, q, flow_number, delta, D):
    """A ValueError where concrete inputs give a δ or D that overflows or underflows (q = 1e300
    gave D = inf and Pe = NaN, without a word)."""
    values = [concrete(a) for a in (d_s, d_l, q, flow_number, delta, D)]
    if any(v is None for v in values):
        return
    d_s, d_l, q, Q, delta, D = (a.ravel() for a in np.broadcast_arrays(*values))
    bad = ~(np.isfinite(delta) & np.isfinite(D) & (delta > 0) & (D > 0))
    if np.any(bad):
        i = np.flatnonzero(bad)[0]
        raise ValueError(f"the condition d_s = {d_s[i]:g} m, d_l = {d_l[i]:g} m, q = {q[i]:g} "
                         "m²/s is beyond what the scaling laws can evaluate in floating point "
                         f"(Q = q / sqrt(g d̄³) = {Q[i]:g}, δ = {delta[i]:g} m, D = {D[i]:g} "
                         "m²/s); check q (m²/s) and the diameters (m)")


def dimensionless(d_s, d_l, q, L, constants: ScalingConstants | None = None, g=GRAVITY):
    """The segregation number Λ = |S| L / δ² and the Péclet number Pe = 2 q δ / (D L).

    Args:
        d_s, d_l: particle diameters, m.
        q: 2D flow rate, m²/s.
        L: flowing-layer length (bin width), m.
        constants: the scaling constants; the paper's by default.
        g: gravitational acceleration, m/s².

    Returns:
        ``(lam, pe)``, dimensionless, broadcast over the inputs. Λ ≥ 0 (it uses |S|); the
        large-particle equation is selected in :func:`segjax.solve` by ``species``.

    Example:
        The Fig. 7 heap (L = 0.5 m), and three fill rates at once:

        >>> import numpy as np, segjax
        >>> lam, pe = segjax.dimensionless(1e-3, 2e-3, 8.2e-4, 0.5)
        >>> print(f"Λ = {lam:.3f}, Pe = {pe:.2f}")
        Λ = 0.830, Pe = 19.41
        >>> lam, pe = segjax.dimensionless(1e-3, 2e-3, np.array([4e-4, 8e-4, 1.6e-3]), 0.5)
        >>> bool(np.all(np.diff(lam) < 0) and np.all(np.diff(pe) > 0))  # faster: less Λ
        True
    """
    point_shape(d_s=d_s, d_l=d_l, q=q, L=L, g=g)
    check_positive("L", L, "m")
    S, delta, D = kinematics(d_s, d_l, q, constants, g)
    L = jnp.asarray(L, dtype=float)
    q = jnp.asarray(q, dtype=float)
    lam = S * L / delta**2
    pe = 2.0 * q * delta / (D * L)
    return lam, pe


def _cos_heap_angle(alpha_deg):
    check_range("alpha_deg", alpha_deg, low=0.0, high=90.0, low_open=False, unit="degrees")
    return jnp.cos(jnp.deg2rad(jnp.asarray(alpha_deg, dtype=float)))


def flow_rate_from_rise_velocity(v_r, L, alpha_deg=DEFAULT_HEAP_ANGLE_DEG):
    """2D flow rate q = v_r L cos α (eq. 4), m²/s.

    Args:
        v_r: rise velocity of the heap surface, m/s.
        L: flowing-layer length, m.
        alpha_deg: heap angle α, degrees (default 24°, the DEM wall angle).
    """
    point_shape(v_r=v_r, L=L, alpha_deg=alpha_deg)
    check_positive("v_r", v_r, "m/s")
    check_positive("L", L, "m")
    cos_alpha = _cos_heap_angle(alpha_deg)
    return jnp.asarray(v_r, dtype=float) * jnp.asarray(L, dtype=float) * cos_alpha


def _finite_result(formula, value, **inputs):
    """``value``, or a ValueError naming ``formula`` and the ``inputs`` (concrete) where a
    quotient of valid inputs overflowed (a length of 1e-320 m)."""
    array = concrete(value)
    if array is not None and not np.all(np.isfinite(array)):
        given = ", ".join(f"{name} = {_first_of(v, ~np.isfinite(array))}"
                          for name, v in inputs.items())
        raise ValueError(f"{formula} overflows to {float(array[~np.isfinite(array)].ravel()[0])}"
                         f" at {given}: the inputs are far outside any heap")
    return value


def _first_of(value, where) -> str:
    array = np.broadcast_to(np.asarray(concrete(value), float), where.shape)
    return f"{float(array[where].ravel()[0]):g}"


def rise_velocity_from_flow_rate(q, L, alpha_deg=DEFAULT_HEAP_ANGLE_DEG):
    """Inverse of :func:`flow_rate_from_rise_velocity`: v_r = q / (L cos α), m/s."""
    point_shape(q=q, L=L, alpha_deg=alpha_deg)
    check_positive("q", q, "m^2/s")
    check_positive("L", L, "m")
    cos_alpha = _cos_heap_angle(alpha_deg)
    return _finite_result("v_r = q / (L cos α)",
                          jnp.asarray(q, dtype=float) / (jnp.asarray(L, dtype=float) * cos_alpha),
                          q=q, L=L)


def flow_rate_from_mass_feed(m_dot, L, *, rho, f, T, W, alpha_deg=DEFAULT_HEAP_ANGLE_DEG):
    """2D flow rate from a mass feed, q = ṁ L cos α / (ρ f T W) (eq. 4), m²/s.

    The rise velocity is v_r = ṁ / (ρ f T W): the feed fills the bin's cross-section W × T
    at solid fraction f.

    Args:
        m_dot: mass feed rate ṁ, kg/s.
        L: flowing-layer length, m.
        rho: particle material density ρ, kg/m³ (glass: 2500).
        f: solid volume fraction of the bed, dimensionless, in (0, 1] (≈ 0.6).
        T: bin gap thickness, m.
        W: bin width, m.
        alpha_deg: heap angle α, degrees.
    """
    point_shape(m_dot=m_dot, L=L, rho=rho, f=f, T=T, W=W, alpha_deg=alpha_deg)
    check_positive("m_dot", m_dot, "kg/s")
    check_positive("rho", rho, "kg/m^3")
    check_range("f", f, low=0.0, high=1.0, high_open=False)
    check_positive("T", T, "m")
    check_positive("W", W, "m")
    v_r = _finite_result("v_r = ṁ / (ρ f T W)", jnp.asarray(m_dot, dtype=float) / (
        jnp.asarray(rho, dtype=float) * jnp.asarray(f, dtype=float)
        * jnp.asarray(T, dtype=float) * jnp.asarray(W, dtype=float)
    ), m_dot=m_dot, rho=rho, f=f, T=T, W=W)
    return flow_rate_from_rise_velocity(v_r, L, alpha_deg)
