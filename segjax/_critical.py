"""The critical fill rate: where I_d crosses a level, and how well the constants fix it.

The critical rise velocity v_r* solves I_d(v_r*) = level at fixed (d_s, d_l, L): mixed above
it, segregated below. Newton in s = ln v_r with dI_d/ds from forward-mode differentiation of
the march (``jax.jvp``), safeguarded by bisection on a sign-changing bracket. Given a
covariance Σ of the five scaling constants θ, the implicit-function theorem gives

    d ln v_r*/dθ = −(∂I_d/∂θ) / (∂I_d/∂ ln v_r)     at I_d = level,

both derivatives by forward mode (along ln v_r and along each θ_j: the function compiled for
Newton serves the sensitivities too, where a reverse pass would need a second compilation
and the tape of the march), and the delta method gives σ²(ln v_r*) = gᵀ Σ g. For a mass
feed, ṁ = ρ f T W v_r (eq. 4), so ln ṁ* has the same σ.
"""

from __future__ import annotations

import functools
import inspect
import math
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._constants import CONSTANT_NAMES, GRAVITY, PAPER_CONSTANTS, ScalingConstants, check_constants
from ._grid import Grid
from ._intensity import MIXED_THRESHOLD
from ._kinematics import DEFAULT_HEAP_ANGLE_DEG, dimensionless, flow_rate_from_rise_velocity
from ._solve import check_feed, check_solvable
from ._solve import intensity as solve_intensity
from ._table import TabulatedModel, in_table_domain, model_or_grid, read_intensity
from ._validate import (
    check_number,
    check_positive,
    check_positive_int,
    check_range,
    point_shape,
)

COVARIANCE_SPACES = ("constants", "log")


class CriticalRate(NamedTuple):
    """The fill rate at which I_d crosses a level, with its uncertainty.

    Attributes:
        value: v_r* (m/s) or ṁ* (kg/s), broadcast over the inputs; NaN where I_d − level
            keeps its sign over the bracket (e.g. R → 1 is mixed at every rate).
        std: delta-method standard deviation of the rate (same unit), or None.
        lower, upper: the 1σ band value · exp(∓σ(ln value)), or None.
        log_sensitivity: d ln(value)/dθ for θ = (C_S, C_δ, β_δ, C_D, β_D), shape (…, 5),
            or None (computed when a covariance is given).
        intensity: I_d at ``value`` (equals the level to the tolerance).
        resolved: solver status at ``value``.
        converged: |I_d − level| ≤ tolerance was reached.
    """

    value: np.ndarray
    std: np.ndarray | None
    lower: np.ndarray | None
    upper: np.ndarray | None
    log_sensitivity: np.ndarray | None
    intensity: np.ndarray
    resolved: np.ndarray
    converged: np.ndarray


def _intensity_of_log_rate(log_v, d_s, d_l, L, alpha_deg, constants, g, c0, grid):
    """I_d at ln v_r and whether it is resolved (on the table: inside its domain)."""
    q = flow_rate_from_rise_velocity(jnp.exp(log_v), L, alpha_deg)
    lam, pe = dimensionless(d_s, d_l, q, L, constants, g)
    if isinstance(grid, TabulatedModel):
        value = read_intensity(lam, pe, c0)
        return value, jnp.isfinite(value)
    value, status = solve_intensity(lam, pe, c0=c0, grid=grid, return_status=True, warn=False)
    return value, status.resolved


@functools.partial(jax.jit, static_argnames=("grid",))
def _directional(log_v, d_s, d_l, L, alpha_deg, constants, g, c0, tangent_log_v,
                 tangent_constants, *, grid):
    """I_d, its derivative along (δ ln v_r, δθ) by forward mode, and the resolved flag.

    With δθ = 0 and δ ln v_r = 1 this is the Newton slope ∂I_d/∂ ln v_r; with δ ln v_r = 0
    and δθ = e_j it is ∂I_d/∂θ_j. One compiled function serves both, and forward mode keeps
    no tape of the march (memory stays that of the lean path).
    """
    (value, resolved), (derivative, _) = jax.jvp(
        lambda s, theta: _intensity_of_log_rate(s, d_s, d_l, L, alpha_deg, theta, g, c0, grid),
        (log_v, constants), (tangent_log_v, tangent_constants))
    return value, derivative, resolved


def _check_covariance(covariance, space):
    if space not in COVARIANCE_SPACES:
        raise ValueError(f"covariance_space must be one of {COVARIANCE_SPACES}; got {space!r}")
    cov = np.asarray(covariance, dtype=float)
    if cov.shape != (5, 5) or not np.all(np.isfinite(cov)):
        raise ValueError(f"covariance must be a finite 5 × 5 array; got shape {cov.shape}")
    scale = max(float(np.max(np.abs(cov))), np.finfo(float).tiny)
    if np.max(np.abs(cov - cov.T)) > 1e-10 * scale:
        raise ValueError("covariance must be symmetric")
    if np.min(np.linalg.eigvalsh(0.5 * (cov + cov.T))) < -1e-10 * scale:
        raise ValueError("covariance must be positive semi-definite")
    return cov


def critical_rise_velocity(d_s, d_l, L, level=MIXED_THRESHOLD, *, alpha_deg=DEFAULT_HEAP_ANGLE_DEG,
                           constants: ScalingConstants | None = None, g=GRAVITY, c0=0.5,
                           grid: Grid | None = None, bracket=(1e-6, 1.0), tolerance=1e-9,
                           max_iterations=50, covariance=None,
                           covariance_space="constants") -> CriticalRate:
    """Rise velocity v_r* at which I_d crosses ``level``: mixed above it, segregated below.

    Solves I_d(d_s, d_l, L, q = v_r L cos α) = level for v_r (I_d falls as v_r rises: faster
    filling leaves less time to segregate), by safeguarded Newton in ln v_r on the
    differentiable solver.

    Args:
        d_s, d_l: particle diameters, m (arrays broadcast together with L and level).
        L: flowing-layer length, m.
        level: the I_d level, in (0, 1); default 1/e (mixed ↔ segregated).
        alpha_deg: heap angle α, degrees (default 24°).
        constants: scaling constants (the paper's by default); g: gravity, m/s².
        c0: feed concentration of small particles.
        grid: the discretisation (``segjax.Grid()`` by default), or ``"table"``: I_d read
            off the tabulated intensity (:func:`segjax.tabulated_intensity`, within 1e-3 of
            converged I_d at any Pe of its domain, where the default grid is not resolved
            beyond the paper's band). The root is then searched only over the part of
            ``bracket`` whose (Λ, Pe, c0) lie in the table's domain (to within 1/4096 of the
            bracket's log width), and ``resolved`` is True wherever the table answered.
        bracket: (low, high) rise velocities searched, m/s.
        tolerance: required |I_d − level|.
        max_iterations: bound on Newton/bisection iterations.
        covariance: optional 5 × 5 covariance of the constants in ``CONSTANT_NAMES`` order.
        covariance_space: ``"constants"`` (Σ of θ = (C_S, C_δ, β_δ, C_D, β_D) themselves) or
            ``"log"`` (Σ of ln θ, i.e. of relative errors).

    Returns:
        :class:`CriticalRate` in m/s.

    Example:
        The 1 mm / 2 mm heap with L = 0.5 m is mixed (I_d < 1/e) when filled faster than
        about 3 mm/s:

        >>> import segjax
        >>> grid = segjax.Grid(num_x=48, num_z=24)
        >>> critical = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, grid=grid)
        >>> print(f"v_r* = {float(critical.value) * 1e3:.1f} mm/s")
        v_r* = 3.1 mm/s
        >>> abs(float(critical.intensity) - segjax.MIXED_THRESHOLD) < 1e-8
        True
    """
    point_shape(d_s=d_s, d_l=d_l, L=L, level=level, alpha_deg=alpha_deg)
    check_positive("d_s", d_s, "m")
    check_positive("d_l", d_l, "m")
    check_positive("L", L, "m")
    check_range("level", level, low=0.0, high=1.0)
    check_number("c0", c0, low=0.0, high=1.0)
    check_number("tolerance", tolerance, low=0.0, high=1.0)
    check_constants(constants)
    check_positive_int("max_iterations", max_iterations)
    low, high = _check_bracket(bracket, "m/s")
    cov = None if covariance is None else _check_covariance(covariance, covariance_space)
    grid = Grid() if grid is None else model_or_grid(grid)
    if not isinstance(grid, (Grid, TabulatedModel)):
        raise ValueError(f"grid must be a segjax.Grid or 'table'; got {grid!r}")
    tabulated = isinstance(grid, TabulatedModel)
    if not tabulated:
        check_feed(c0, grid)
    constants = PAPER_CONSTANTS if constants is None else constants
    # alpha_deg, g and c0 may vary per condition too: the working shape holds them all
    shape = np.broadcast_shapes(*(np.shape(a) for a in (d_s, d_l, L, level, alpha_deg, g, c0)))
    d_s, d_l, L, level, alpha_deg, g, c0 = (np.broadcast_to(np.asarray(a, float), shape).ravel()
                                            for a in (d_s, d_l, L, level, alpha_deg, g, c0))
    if np.any(d_l == d_s):
        raise ValueError("critical_rise_velocity needs d_l > d_s: with R = d_l/d_s = 1 the "
                         "grains do not segregate (|S| = C_S d_s ln R = 0, so I_d = 0 at every "
                         "v_r) and no rise velocity gives I_d = level")
    # Concrete checks and the R > 3 warning happen here, once, outside the compiled loop; a
    # bracket end the march cannot solve is named, not reported as "no crossing".
    for end in () if tabulated else (low, high):
        ends = dimensionless(d_s, d_l, flow_rate_from_rise_velocity(end, L, alpha_deg), L,
                             constants, g)
        try:
            check_solvable(*ends, grid)
        except ValueError as error:
            raise ValueError(f"bracket: at v_r = {end:g} m/s the conditions give {error}; "
                             "narrow the bracket") from None
    theta = ScalingConstants(*(jnp.asarray(c, dtype=float) for c in constants))
    args = tuple(jnp.asarray(a) for a in (d_s, d_l, L)) + (
        jnp.asarray(alpha_deg, dtype=float), theta, jnp.asarray(g, dtype=float),
        jnp.asarray(c0, dtype=float))

    no_tangent = ScalingConstants(*(jnp.zeros_like(c) for c in theta))

    def evaluate(s, tangent_log_v=1.0, tangent_constants=no_tangent):
        value, derivative, ok = _directional(
            jnp.asarray(s), *args, jnp.full(s.shape, tangent_log_v), tangent_constants,
            grid=grid)
        return np.asarray(value) - level, np.asarray(derivative), np.asarray(ok)

    if tabulated:
        a, b = _table_bracket(low, high, d_s, d_l, L, alpha_deg, constants, g, c0)
    else:
        a = np.full(d_s.shape, math.log(low))
        b = np.full(d_s.shape, math.log(high))
    fa, _, _ = evaluate(a)
    fb, _, _ = evaluate(b)
    bracketed = np.isfinite(fa) & np.isfinite(fb) & ((fa > 0) != (fb > 0))
    if not np.all(bracketed):
        where = ("the part of the bracket inside the table's domain" if tabulated else
                 "the bracket")
        warnings.warn(f"I_d does not cross level within {where} {bracket} m/s at "
                      f"{int(np.sum(~bracketed))} of {bracketed.size} condition(s): v_r* is NaN "
                      "there (widen bracket=, or check that the level lies between I_d at "
                      "its ends" + ("; grid=segjax.Grid() solves beyond the table" if tabulated
                                    else "") + ")", RuntimeWarning, stacklevel=2)
    s = 0.5 * (a + b)
    root = np.full(d_s.shape, np.nan)  # the last point evaluated, where f was found
    f = np.full(d_s.shape, np.nan)
    resolved = np.zeros(d_s.shape, bool)
    active = bracketed.copy()
    for _ in range(max_iterations):
        if not active.any():
            break
        f_new, slope, ok = evaluate(s)
        root = np.where(active, s, root)
        f = np.where(active, f_new, f)
        resolved = np.where(active, ok, resolved)
        active &= np.abs(f_new) > tolerance
        same = (f_new > 0) == (fa > 0)
        a, fa = np.where(active & same, s, a), np.where(active & same, f_new, fa)
        b = np.where(active & ~same, s, b)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = s - f_new / slope
        inside = np.isfinite(newton) & (newton > np.minimum(a, b)) & (newton < np.maximum(a, b))
        s = np.where(active, np.where(inside, newton, 0.5 * (a + b)), s)
    s = np.where(bracketed, root, s)
    converged = bracketed & (np.abs(f) <= tolerance)
    value = np.where(bracketed, np.exp(s), np.nan)
    if np.any(bracketed & ~converged):
        worst = float(np.nanmax(np.where(bracketed & ~converged, np.abs(f), np.nan)))
        warnings.warn(f"the root search stopped after max_iterations={max_iterations} at "
                      f"{int(np.sum(bracketed & ~converged))} of {bracketed.size} condition(s) "
                      f"with |I_d − level| up to {worst:.3g} > tolerance={tolerance:g}: v_r* "
                      "there is the last iterate, not the root (converged is False); raise "
                      "max_iterations", RuntimeWarning, stacklevel=2)

    std = lower = upper = sensitivity = None
    if cov is not None:
        _, d_log_v, _ = evaluate(s)
        d_theta = np.stack([evaluate(s, 0.0, no_tangent._replace(**{name: jnp.ones_like(c)}))[1]
                            for name, c in zip(CONSTANT_NAMES, theta, strict=True)], axis=-1)
        sensitivity = -d_theta / d_log_v[:, None]
        if covariance_space == "log":
            sensitivity_space = sensitivity * np.asarray(theta.as_array())[None, :]
        else:
            sensitivity_space = sensitivity
        sigma = np.sqrt(np.einsum("bi,ij,bj->b", sensitivity_space, cov, sensitivity_space))
        sigma = np.where(bracketed, sigma, np.nan)
        std, lower, upper = value * sigma, value * np.exp(-sigma), value * np.exp(sigma)
        std, lower, upper = (band.reshape(shape) for band in (std, lower, upper))
        sensitivity = np.where(bracketed[:, None], sensitivity, np.nan).reshape(shape + (5,))
    return CriticalRate(value=value.reshape(shape), std=std, lower=lower, upper=upper,
                        log_sensitivity=sensitivity, intensity=(f + level).reshape(shape),
                        resolved=resolved.reshape(shape), converged=converged.reshape(shape))


TABLE_BRACKET_SAMPLES = 4097
"""Rise velocities, log-spaced over the bracket, at which the table's domain is located."""


def _table_bracket(low, high, d_s, d_l, L, alpha_deg, constants, g, c0):
    """(ln a, ln b) per condition: the first and last of ``TABLE_BRACKET_SAMPLES`` log-spaced
    rise velocities in [low, high] whose (Λ, Pe, c0) lie in the table's domain (Λ and Pe are
    powers of v_r, so those points form one interval); NaN where none does."""
    v_r = np.geomspace(low, high, TABLE_BRACKET_SAMPLES)
    q = flow_rate_from_rise_velocity(v_r[None, :], L[:, None], alpha_deg[:, None])
    per_condition = ScalingConstants(*(np.asarray(c, float)[..., None] if np.ndim(c) else c
                                       for c in constants))  # one set per condition, or all
    lam, pe = dimensionless(d_s[:, None], d_l[:, None], q, L[:, None], per_condition,
                            g[:, None])
    inside = in_table_domain(np.asarray(lam), np.asarray(pe), c0[:, None])
    any_inside = inside.any(axis=1)
    first = np.argmax(inside, axis=1)
    last = TABLE_BRACKET_SAMPLES - 1 - np.argmax(inside[:, ::-1], axis=1)
    log_v = np.log(v_r)
    return (np.where(any_inside, log_v[first], np.nan),
            np.where(any_inside, log_v[last], np.nan))


def critical_mass_feed(d_s, d_l, L, level=MIXED_THRESHOLD, *, rho, f, T, W,
                       alpha_deg=DEFAULT_HEAP_ANGLE_DEG, bracket=None, **options) -> CriticalRate:
    """Mass feed ṁ* (kg/s) at which I_d crosses ``level``; ṁ = ρ f T W v_r (eq. 4).

    Args:
        d_s, d_l, L, level, alpha_deg: as in :func:`critical_rise_velocity`.
        rho: particle density, kg/m³; f: solid volume fraction of the heap, in (0, 1];
        T: gap thickness of the bin, m; W: bin width, m.
        bracket: (low, high) mass feeds searched, kg/s (default: ρ f T W × (1e-6, 1) m/s).
        **options: the other keywords of :func:`critical_rise_velocity` (constants, grid,
            tolerance, covariance, covariance_space, …).

    Returns:
        :class:`CriticalRate` in kg/s.
    """
    check_positive("rho", rho, "kg/m^3")
    check_range("f", f, low=0.0, high=1.0, high_open=False)
    check_positive("T", T, "m")
    check_positive("W", W, "m")
    for name, value in (("rho", rho), ("f", f), ("T", T), ("W", W)):
        if np.ndim(value) != 0:
            raise ValueError(f"{name} must be one number (the bin's, for every condition); got "
                             f"{value!r}")
    accepted = set(inspect.signature(critical_rise_velocity).parameters) - {
        "d_s", "d_l", "L", "level", "alpha_deg", "bracket"}
    unknown = sorted(set(options) - accepted)
    if unknown:
        raise TypeError(f"critical_mass_feed() got an unexpected keyword argument "
                        f"{unknown[0]!r} (it takes those of critical_rise_velocity: "
                        f"{', '.join(sorted(accepted))})")
    scale = float(rho) * float(f) * float(T) * float(W)  # kg/s per (m/s) of rise velocity
    if bracket is not None:
        low, high = _check_bracket(bracket, "kg/s")
        options["bracket"] = (low / scale, high / scale)
    try:
        rate = critical_rise_velocity(d_s, d_l, L, level, alpha_deg=alpha_deg, **options)
    except ValueError as error:
        if bracket is None or not str(error).startswith("bracket:"):
            raise
        raise ValueError(f"bracket {tuple(bracket)!r} kg/s is the rise velocities "
                         f"({low / scale:g}, {high / scale:g}) m/s (ṁ = ρ f T W v_r, "
                         f"ρ f T W = {scale:g} kg/m); {error}") from None

    def scaled(a):
        return None if a is None else a * scale

    return rate._replace(value=scaled(rate.value), std=scaled(rate.std),
                         lower=scaled(rate.lower), upper=scaled(rate.upper))


def _check_bracket(bracket, unit):
    try:
        low, high = (float(v) for v in bracket)
    except (TypeError, ValueError) as error:
        raise ValueError(f"bracket must be a pair (low, high) in {unit}; got {bracket!r}") \
            from error
    if not (0 < low < high and math.isfinite(high)):
        raise ValueError(f"bracket must satisfy 0 < low < high (finite) in {unit}; "
                         f"got {bracket!r}")
    return low, high
