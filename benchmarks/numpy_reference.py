"""The solver's scheme written in plain NumPy/SciPy: a Python loop over x, vectorised over z.

This is what a user without JAX would write for the steady heap problem (docs/model.md)

    ∂x(u c) + ∂z F = 0,    F = w c − Λ h c (1 − c) − (1/Pe) ∂z c,

x ∈ [0, 1] (feed → end wall), z ∈ [−1, 0] (bed → free surface), c(0, z) = c0, zero segregation
+ diffusion flux at z = 0 and z = −1, outflow w c through z = −1 (the deposit), with

    u = (1 − x) U(z),  U = A k e^{kz},  w = A (e^{kz} − 1),  h = (1 − x) H(z),  H = A k² e^{kz},
    k = 2.3,  A = 1 / (2 (1 − e^{−k})).

It is the same discretisation as ``segjax._numerics`` (written again from that description, not
imported), so the two must agree to rounding; the benchmark times both.

- Unknown v = c − c0 on the vertex-centred nodes z_i = −1 + i Δz, i = 0 … N_z.
- Interior face flux, with v_f = (v_i + v_{i+1})/2 and c_f = c0 + v_f:
  F_f = w_f v_f − Λ h_f c_f (1 − c_f) − (1/Pe + ε_f)(v_{i+1} − v_i)/Δz,
  ε_f = max(0, (|w_f| + |Λ| h_f) Δz/2 − 1/Pe); bottom face w(−1) v_0, top face 0.
- θ-step from x to x' on the stations x = ξ²: M' v' − M v + Δx [θ G(v') + (1 − θ) G(v)] = 0,
  M = (1 − x) ∫U over each dual cell, G = F_up − F_down; θ = 1/2 (Crank–Nicolson), θ = 1 for
  the start-up steps and for backward Euler.
- A fixed number of Newton iterations per step from the linear extrapolation of the last two
  columns, the tridiagonal Jacobian solved by ``scipy.linalg.solve_banded``, intermediate
  iterates clipped to c ∈ [0, 1] (the last one not, so that the step conserves mass).
- Safeguard: a CN step whose column leaves [0, 1] by more than 1e-10, whose last Newton
  increment exceeds 1e-6, or which is not finite, is redone with backward Euler and
  2 · iterations + 2 Newton iterations from the old column.
- I_d = Σ ω (c_b − c̄)² / (c̄ (1 − c̄)), ω the weights Δx (1 − θ), Δx θ of each step on its two
  stations (trapezoid rule for CN), c_b = c(x, −1), c̄ = Σ ω c_b.

All quantities are dimensionless (x in units of L, z of δ, velocities of 2q/δ and 2q/L).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_banded

SHEAR_DECAY = 2.3
AMPLITUDE = 1.0 / (2.0 * (1.0 - np.exp(-SHEAR_DECAY)))
BOUND_TOL = 1e-10
NEWTON_TOL = 1e-6


class ReferenceSolution(NamedTuple):
    """Result of :func:`solve_reference` (NumPy arrays, float64).

    Attributes:
        x: stations, shape (num_x + 1,).
        weights: quadrature weights of the stations (Σ = 1).
        deposit: c(x_n, −1).
        intensity: Danckwerts' I_d.
        fallback_steps: CN steps redone with backward Euler.
        bound_violation: max distance of c outside [0, 1] over the field.
        newton_increment: largest last Newton increment of any accepted step.
    """

    x: np.ndarray
    weights: np.ndarray
    deposit: np.ndarray
    intensity: float
    fallback_steps: int
    bound_violation: float
    newton_increment: float


def stations(num_x, grading="quadratic"):
    """x stations and 1 − x (the latter without cancellation near x = 1)."""
    xi = np.linspace(0.0, 1.0, num_x + 1)
    if grading == "quadratic":
        return xi**2, (1.0 - xi) * (1.0 + xi)
    if grading == "cosine":
        return 1.0 - np.cos(0.5 * np.pi * xi), np.cos(0.5 * np.pi * xi)
    if grading == "uniform":
        return xi, 1.0 - xi
    raise ValueError(f"grading must be 'quadratic', 'cosine' or 'uniform'; got {grading!r}")


class _Geometry(NamedTuple):
    dz: float
    volume: np.ndarray  # ∫ U dz over each dual cell, (N_z + 1,)
    w_faces: np.ndarray  # (N_z,)
    shear_faces: np.ndarray  # H at the faces, (N_z,)
    w_bottom: float


def _geometry(num_z):
    dz = 1.0 / num_z
    faces = -1.0 + dz * (np.arange(num_z) + 0.5)
    w_edges = AMPLITUDE * np.expm1(SHEAR_DECAY * np.concatenate([[-1.0], faces, [0.0]]))
    return _Geometry(
        dz=dz,
        volume=np.diff(w_edges),  # ∫ U dz = Δw exactly: discrete continuity
        w_faces=w_edges[1:-1],
        shear_faces=AMPLITUDE * SHEAR_DECAY**2 * np.exp(SHEAR_DECAY * faces),
        w_bottom=float(w_edges[0]),
    )


def _divergence(v, phi, lam, inv_pe, c0, geo: _Geometry):
    """G_i = F_{i+1/2} − F_{i−1/2} per dual cell and its Jacobian as (upper, diag, lower)."""
    v_face = 0.5 * (v[:-1] + v[1:])
    lam_h = lam * phi * geo.shear_faces
    speed = geo.w_faces - lam_h * (1.0 - 2.0 * (c0 + v_face))
    bound = np.abs(geo.w_faces) + np.abs(lam_h)
    diffusivity = inv_pe + np.maximum(0.5 * bound * geo.dz - inv_pe, 0.0)
    # c(1 − c) − c0(1 − c0) written in v, so that c0 never enters as a large term.
    mobility = c0 * (1.0 - c0) + v_face * (1.0 - 2.0 * c0 - v_face)
    flux = (geo.w_faces * v_face - lam_h * mobility
            - diffusivity * (v[1:] - v[:-1]) / geo.dz)
    d_left = 0.5 * speed + diffusivity / geo.dz
    d_right = 0.5 * speed - diffusivity / geo.dz

    n = v.shape[0]
    value = np.zeros(n)
    value[:-1] += flux
    value[1:] -= flux
    value[0] -= geo.w_bottom * v[0]
    diagonal = np.zeros(n)
    diagonal[:-1] += d_left
    diagonal[1:] -= d_right
    diagonal[0] -= geo.w_bottom
    # solve_banded's (1, 1) layout: row 0 the super-diagonal, row 2 the sub-diagonal.
    banded = np.zeros((3, n))
    banded[0, 1:] = d_right
    banded[1] = diagonal
    banded[2, :-1] = -d_left
    return value, banded


def _step(v, guess, phi_now, phi_next, dx, theta, lam, inv_pe, c0, geo, iterations):
    """One θ-step; returns the new column and the last Newton increment (max-norm)."""
    g_now, _ = _divergence(v, phi_now, lam, inv_pe, c0, geo)
    explicit = -phi_now * geo.volume * v + dx * (1.0 - theta) * g_now
    mass_next = phi_next * geo.volume
    v_next = guess.copy()
    increment = 0.0
    for iteration in range(iterations):
        value, banded = _divergence(v_next, phi_next, lam, inv_pe, c0, geo)
        residual = mass_next * v_next + explicit + dx * theta * value
        banded *= dx * theta
        banded[1] += mass_next
        delta = solve_banded((1, 1), banded, -residual, overwrite_ab=True, overwrite_b=True,
                             check_finite=False)
        increment = float(np.max(np.abs(delta)))
        v_next = v_next + delta
        if iteration < iterations - 1:
            # Intermediate iterates are projected into [0, 1] (a front jumping a cell would
            # send Newton astray); the last one is not, because an exact Newton update keeps
            # the column's mass balance (Σ residual is linear in v) and a clip would not.
            v_next = np.clip(v_next, -c0, 1.0 - c0)
    return v_next, increment


def _violation(v, c0):
    c = c0 + v
    return max(float(np.max(-c)), float(np.max(c - 1.0)), 0.0)


def solve_reference(lam, pe, *, c0=0.5, num_x=96, num_z=48, newton_iterations=3,
                    scheme="crank_nicolson", safeguard=True, startup_steps=2,
                    grading="quadratic") -> ReferenceSolution:
    """March one (Λ, Pe, c0) from the feed to the end wall; arguments as in ``segjax.Grid``.

    Args:
        lam: segregation number Λ (signed: negative solves the large-particle equation).
        pe: Péclet number Pe > 0.
        c0: feed concentration in (0, 1).
        num_x, num_z, newton_iterations, scheme, safeguard, startup_steps, grading: the grid.
    """
    if not pe > 0 or not 0 < c0 < 1:
        raise ValueError(f"need pe > 0 and 0 < c0 < 1; got pe={pe!r}, c0={c0!r}")
    lam, inv_pe, c0 = float(lam), 1.0 / float(pe), float(c0)
    geo = _geometry(num_z)
    x, phi = stations(num_x, grading)
    dx = np.diff(x)
    base_theta = 0.5 if scheme == "crank_nicolson" else 1.0

    v = np.zeros(num_z + 1)
    v_previous = v
    dx_previous = dx[0]
    bottom = np.zeros(num_x + 1)
    weights = np.zeros(num_x + 1)
    fallback, violation, newton = 0, 0.0, 0.0
    for n in range(num_x):
        startup = n < startup_steps
        theta = 1.0 if startup else base_theta
        guess = np.clip(v + dx[n] / dx_previous * (v - v_previous), -c0, 1.0 - c0)
        args = (phi[n], phi[n + 1], dx[n])
        v_next, increment = _step(v, guess, *args, theta, lam, inv_pe, c0, geo,
                                  newton_iterations)
        if base_theta < 1.0 and safeguard and not startup and (
                _violation(v_next, c0) > BOUND_TOL or increment > NEWTON_TOL
                or not np.all(np.isfinite(v_next))):
            theta = 1.0
            v_next, increment = _step(v, v, *args, theta, lam, inv_pe, c0, geo,
                                      2 * newton_iterations + 2)
            fallback += 1
        weights[n] += dx[n] * (1.0 - theta)
        weights[n + 1] += dx[n] * theta
        bottom[n + 1] = v_next[0]
        violation = max(violation, _violation(v_next, c0))
        newton = max(newton, increment)
        v_previous, v, dx_previous = v, v_next, dx[n]

    mean = float(np.sum(weights * bottom))
    variance = float(np.sum(weights * (bottom - mean) ** 2))
    intensity = variance / ((c0 + mean) * (1.0 - c0 - mean))
    return ReferenceSolution(x=x, weights=weights, deposit=c0 + bottom, intensity=intensity,
                             fallback_steps=fallback, bound_violation=violation,
                             newton_increment=newton)


def solve_reference_on(lam, pe, grid, *, c0=0.5) -> ReferenceSolution:
    """:func:`solve_reference` with the sizes and options of a ``segjax.Grid``."""
    if grid.dtype != "float64":
        raise ValueError(f"the reference is float64 only; got grid.dtype={grid.dtype!r}")
    return solve_reference(lam, pe, c0=c0, num_x=grid.num_x, num_z=grid.num_z,
                           newton_iterations=grid.newton_iterations, scheme=grid.scheme,
                           safeguard=grid.safeguard, startup_steps=grid.startup_steps,
                           grading=grid.grading)
