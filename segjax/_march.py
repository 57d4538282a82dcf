"""The numerical method: finite volumes in z, an implicit θ-march in x, Newton per column.

Equation (dimensionless, small particles, c = c_s; MODEL.md):

    ∂x(u c) + ∂z F = 0,    F = w c − Λ h c (1 − c) − (1/Pe) ∂z c

with c(0, z) = c0, zero segregation + diffusion flux at z = 0 and z = −1, and the advective
outflow w c through z = −1 (the deposit). A negative Λ gives the large-particle equation.

Unknown. The departure v = c − c0. Continuity is exact on the grid (see ``_flow``), so the
c0 part of the advective flux cancels identically and never enters the arithmetic: small
departures (Λ → 0) keep their relative precision, also in float32.

Space (z). Vertex-centred finite volumes on nodes z_i; at each interior face

    F_f = w_f v_f − Λ h_f c_f (1 − c_f) − (1/Pe + ε_f)(v_{i+1} − v_i)/Δz,
    v_f = (v_i + v_{i+1})/2,   c_f = c0 + v_f,
    ε_f = max(0, (|w_f| + |Λ| h_f) Δz / 2 − 1/Pe).

|w| + |Λ| h bounds the characteristic speed w − Λ h (1 − 2c) for every c in [0, 1], so ε_f
is zero wherever the cell Péclet number Pe (|w| + |Λ| h) Δz is below 2 (central, second
order) and caps it at 2 where the grid cannot resolve a layer. Capped, the flux is monotone
in both neighbours for all states, and the backward-Euler step is bounded. (Taking the speed
at the face state instead fails: across a front from c = 0 to 1 the face value 1/2 has zero
segregation speed, and the field overshoots by several per cent.) The bottom face carries only
w(−1) v_0 (the boundary condition removes segregation and diffusion there); the top face none.

March (x). With m = M(x) v, M = (1 − x) ∫U (exact cell integrals), the θ-step from x to x' is

    M' v' − M v + Δx [θ G(x', v') + (1 − θ) G(x, v)] = 0,    G = F_up − F_down per cell,

θ = 1/2 (Crank–Nicolson) or 1 (backward Euler). Summed over cells it says that the deposit
flux −w(−1) v_0 = v_0/2 is integrated by the rule with weights Δx(1 − θ), Δx θ on the two
stations: ∫ deposit dx = c0 holds to rounding with those weights (the trapezoid rule for CN).
At the end wall M' = 0 and the step is a steady 1D solve, regular since h = 0 there.

Each step runs a fixed number of Newton iterations from the previous column (no while loop,
so reverse-mode gradients pass) with the exact tridiagonal Jacobian and a direct tridiagonal
solve. Why CN rings and what is done about it: where a sharp front moves, modes with
Δx·(stiffness) ≫ 1 are amplified by ≈ −1 per step; with ``safeguard`` the step is redone with
backward Euler whenever the CN column leaves [0, 1] (or Newton has not converged), which
damps them, and the switch is counted in the status.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.lax.linalg import tridiagonal_solve

from ._flow import ColumnGeometry


class Physics(NamedTuple):
    """The array leaves of one solve: Λ (signed), 1/Pe and c0, all scalars."""

    lam: jnp.ndarray
    inv_pe: jnp.ndarray
    c0: jnp.ndarray


class Column(NamedTuple):
    """The z-grid arrays of ``ColumnGeometry`` as JAX arrays of the solve's dtype."""

    dz: jnp.ndarray
    inflow_volume: jnp.ndarray
    w_faces: jnp.ndarray
    shear_faces: jnp.ndarray
    w_bottom: jnp.ndarray

    @classmethod
    def from_geometry(cls, geometry: ColumnGeometry, dtype) -> Column:
        return cls(*(jnp.asarray(getattr(geometry, name), dtype) for name in cls._fields))


def face_flux(v_left, v_right, phi, physics: Physics, column: Column):
    """Interior face fluxes F_f (v form) at 1 − x = ``phi`` and their derivatives.

    Returns ``(F, ∂F/∂v_left, ∂F/∂v_right)``, each of shape (N_z,).
    """
    v_face = 0.5 * (v_left + v_right)
    c_face = physics.c0 + v_face
    lam_h = physics.lam * (phi * column.shear_faces)
    speed = column.w_faces - lam_h * (1.0 - 2.0 * c_face)  # a_f = ∂(w c − Λ h c(1 − c))/∂c
    # |a| ≤ |w| + |Λ h| for every c in [0, 1]: with this bound the flux is monotone
    # (non-decreasing in v_left, non-increasing in v_right) for all states, not only the
    # current one, which is what makes the implicit step bounded.
    speed_bound = jnp.abs(column.w_faces) + jnp.abs(lam_h)
    diffusivity = physics.inv_pe + jnp.maximum(0.5 * speed_bound * column.dz - physics.inv_pe, 0.0)
    mobility = physics.c0 * (1.0 - physics.c0) + v_face * (1.0 - 2.0 * physics.c0 - v_face)
    gradient = (v_right - v_left) / column.dz
    flux = column.w_faces * v_face - lam_h * mobility - diffusivity * gradient
    return flux, 0.5 * speed + diffusivity / column.dz, 0.5 * speed - diffusivity / column.dz


def divergence(v, phi, physics: Physics, column: Column):
    """Net flux out of each dual cell G_i = F_{i+1/2} − F_{i−1/2} and its tridiagonal
    Jacobian ``(lower, diagonal, upper)``, each of shape (N_z + 1,)."""
    flux, d_left, d_right = face_flux(v[:-1], v[1:], phi, physics, column)
    zero = jnp.zeros((1,), v.dtype)
    value = jnp.concatenate([flux, zero]) - jnp.concatenate([(column.w_bottom * v[0])[None], flux])
    bottom = jnp.concatenate([(-column.w_bottom)[None], jnp.zeros_like(flux)])
    diagonal = jnp.concatenate([d_left, zero]) - jnp.concatenate([zero, d_right]) + bottom
    upper = jnp.concatenate([d_right, zero])
    lower = jnp.concatenate([zero, -d_left])
    return value, (lower, diagonal, upper)


def theta_step(guess, explicit, phi_next, dx, theta, physics: Physics, column: Column, iterations):
    """Solve M' v' + explicit + Δx θ G(x', v') = 0 for v' by Newton from ``guess``.

    Returns the new column and the max-norm of the last Newton increment.
    """
    mass_next = phi_next * column.inflow_volume
    v_next = guess
    increment = jnp.zeros((), guess.dtype)
    for iteration in range(iterations):
        value, (lower, diagonal, upper) = divergence(v_next, phi_next, physics, column)
        residual = mass_next * v_next + explicit + dx * theta * value
        delta = tridiagonal_solve(
            dx * theta * lower, mass_next + dx * theta * diagonal, dx * theta * upper,
            -residual[:, None],
        )[:, 0]
        v_next = v_next + delta
        if iteration < iterations - 1:
            # A bounded step's solution lies in [0, 1]: projecting intermediate iterates keeps
            # Newton from wandering off when a front jumps a cell (stiff cases). The last
            # iterate is left unprojected, because Σ_i residual_i is linear in v (interior
            # fluxes cancel), so any exact Newton update restores the column's mass balance
            # exactly; a projection would break it. Out-of-range results are left for the
            # safeguard to see.
            v_next = jnp.clip(v_next, -physics.c0, 1.0 - physics.c0)
        increment = jnp.max(jnp.abs(delta))
    return v_next, increment


def column_step(v, guess, physics: Physics, column: Column, phi_now, phi_next, dx, theta,
                iterations):
    """One θ-step of a single column from x to x' (see the module docstring)."""
    mass_now = phi_now * column.inflow_volume
    g_now, _ = divergence(v, phi_now, physics, column)
    explicit = -mass_now * v + dx * (1.0 - theta) * g_now
    return theta_step(guess, explicit, phi_next, dx, theta, physics, column, iterations)


class MarchStatus(NamedTuple):
    """Diagnostics accumulated over the march (scalars).

    Attributes:
        fallback_steps: steps redone with backward Euler by the safeguard.
        bound_violation: max over the field of the distance of c outside [0, 1].
        newton_increment: largest last Newton increment over all steps (convergence).
    """

    fallback_steps: jnp.ndarray
    bound_violation: jnp.ndarray
    newton_increment: jnp.ndarray


class _Carry(NamedTuple):
    v: jnp.ndarray  # (B, N_z + 1) current columns
    v_previous: jnp.ndarray  # (B, N_z + 1) columns one station back (for the predictor)
    dx_previous: jnp.ndarray  # () length of the previous step
    first_moment: jnp.ndarray  # (B,) Σ weight · v_bottom
    second_moment: jnp.ndarray  # (B,) Σ weight · v_bottom²
    status: MarchStatus  # (B,) each


def _bound_violation(v, c0):
    c = c0 + v
    return jnp.maximum(jnp.max(-c), jnp.max(c - 1.0)).clip(min=0.0)


def march(physics: Physics, column: Column, phi, dx, *, scheme, safeguard, iterations,
          startup_steps, bound_tol, newton_tol, output):
    """March a batch of columns from the feed to the end wall with ``lax.scan``.

    The column step is written for one column and vmapped over the batch; the safeguard's
    retry (backward Euler with 2 · iterations + 2 Newton iterations) sits outside that vmap,
    in a ``lax.cond`` on "any column rejected", so a batch in which no column needs it pays
    nothing for it.

    Args:
        physics: Λ, 1/Pe, c0, each of shape (B,).
        column: z-grid arrays.
        phi: 1 − x at the num_x + 1 stations; dx: the num_x step lengths.
        scheme, safeguard, iterations, startup_steps: see :class:`segjax.Grid`.
        bound_tol, newton_tol: what the safeguard accepts from a Crank–Nicolson step.
        output: ``"intensity"`` (carry one column only), ``"deposit"`` (stack v at z = −1
            and θ per step) or ``"field"`` (stack the whole column and θ per step).

    Returns:
        (first_moment, second_moment, status, stacked): the weighted sums of the deposit
        departure and of its square, shape (B,); the status; and ``None``, or
        ``(v_bottom, theta)`` of shapes (num_x, B), or ``(v, theta)`` of (num_x, B, N_z + 1).
    """
    dtype = phi.dtype
    one = jnp.asarray(1.0, dtype)
    base_theta = jnp.asarray(0.5 if scheme == "crank_nicolson" else 1.0, dtype)
    batch = physics.lam.shape[0]
    step_all = jax.vmap(
        lambda v, guess, p, phi_now, phi_next, step_dx, theta: column_step(
            v, guess, p, column, phi_now, phi_next, step_dx, theta, iterations),
        in_axes=(0, 0, 0, None, None, None, 0),
    )
    retry_all = jax.vmap(
        lambda v, guess, p, phi_now, phi_next, step_dx, theta: column_step(
            v, guess, p, column, phi_now, phi_next, step_dx, theta, 2 * iterations + 2),
        in_axes=(0, 0, 0, None, None, None, 0),
    )
    violation_all = jax.vmap(_bound_violation)

    def step(carry: _Carry, coefficients):
        phi_now, phi_next, step_dx, startup = coefficients
        v = carry.v
        # Newton starts from the linear extrapolation of the last two columns, kept in range.
        ratio = step_dx / carry.dx_previous
        c0 = physics.c0[:, None]
        guess = jnp.clip(v + ratio * (v - carry.v_previous), -c0, 1.0 - c0)
        theta = jnp.broadcast_to(jnp.where(startup, one, base_theta), (batch,))
        v_next, increment = step_all(v, guess, physics, phi_now, phi_next, step_dx, theta)
        fallback = jnp.zeros((batch,), jnp.int32)
        if safeguard:
            # Crank–Nicolson steps are checked after the start-up, backward-Euler steps always
            # (a stiff step can need more Newton iterations than the fixed count).
            checked = ~startup if scheme == "crank_nicolson" else True
            rejected = checked & (
                (violation_all(v_next, physics.c0) > bound_tol)
                | (increment > newton_tol)
                | ~jnp.all(jnp.isfinite(v_next), axis=1)
            )

            def retry():
                ones = jnp.broadcast_to(one, (batch,))
                v_be, inc_be = retry_all(v, v, physics, phi_now, phi_next, step_dx, ones)
                return (jnp.where(rejected[:, None], v_be, v_next),
                        jnp.where(rejected, inc_be, increment),
                        jnp.where(rejected, one, theta))

            v_next, increment, theta = jax.lax.cond(
                jnp.any(rejected), retry, lambda: (v_next, increment, theta))
            fallback = rejected.astype(jnp.int32)

        w_old, w_new = step_dx * (1.0 - theta), step_dx * theta
        b_old, b_new = v[:, 0], v_next[:, 0]
        status = MarchStatus(
            fallback_steps=carry.status.fallback_steps + fallback,
            bound_violation=jnp.maximum(carry.status.bound_violation,
                                        violation_all(v_next, physics.c0)),
            newton_increment=jnp.maximum(carry.status.newton_increment, increment),
        )
        new_carry = _Carry(
            v=v_next,
            v_previous=v,
            dx_previous=step_dx,
            first_moment=carry.first_moment + w_old * b_old + w_new * b_new,
            second_moment=carry.second_moment + w_old * b_old**2 + w_new * b_new**2,
            status=status,
        )
        if output == "intensity":
            return new_carry, None
        if output == "deposit":
            return new_carry, (b_new, theta)
        return new_carry, (v_next, theta)

    zeros = jnp.zeros((batch,), dtype)
    columns = jnp.zeros((batch,) + column.inflow_volume.shape, dtype)
    start = _Carry(
        v=columns,
        v_previous=columns,
        dx_previous=dx[0],
        first_moment=zeros,
        second_moment=zeros,
        status=MarchStatus(jnp.zeros((batch,), jnp.int32), zeros, zeros),
    )
    startup = jnp.arange(dx.shape[0]) < startup_steps
    final, stacked = jax.lax.scan(step, start, (phi[:-1], phi[1:], dx, startup))
    return final.first_moment, final.second_moment, final.status, stacked
