"""The march with the fitted flux: node values and face fluxes as unknowns, TR-BDF2 in x.

Unknowns. Each column carries its node departures v (N_z + 1) and its face fluxes F (N_z),
tied by the face relations R(F, v_l, v_r) = 0 of ``fitted_flux``. A stage of the march
solves the cell balances

    M' v' + E + a [F'_{i+1/2} − F'_{i−1/2}] = 0   (bottom face: the outflow w(−1) v'_0)

together with R(F', v') = 0, where E and a are the stage's known part and weight. One Newton
iteration linearises each face relation, δF = −(R + R_l δv_l + R_r δv_r)/R_F, and substitutes
it into the balances: a tridiagonal system in δv (an M-matrix where R_l ≤ 0 ≤ R_r, R_F > 0,
which holds on the physical branch), then δF per face. The balances are linear in (v, F), so
after the last update each column's mass balance holds to rounding, converged or not; no
iterate is projected (the relation is defined for every state, and a projection would stall
Newton where the exact solution has node values exponentially close to 0 or 1).

Steps (x). TR-BDF2 with γ = 2 − √2 (Bank et al. 1985): a trapezoidal stage to x + γΔx,

    M_γ v_γ − M v + (γΔx/2)(G(v, F) + G(v_γ, F_γ)) = 0,

then BDF2 through x, x + γΔx, x + Δx,

    M' v' − M_γ v_γ / (γ(2 − γ)) + (1 − γ)² M v / (γ(2 − γ)) + (1 − γ)/(2 − γ) Δx G(v', F') = 0.

It is second order and L-stable: the modes a moving front excites (Δx · stiffness ≫ 1) are
damped instead of amplified by ≈ −1 as in Crank–Nicolson. Summing each stage over the cells
(interior fluxes cancel, the bottom outflow is v_0/2) gives the deposit quadrature of one step:
weights Δx/(2(2 − γ)) at x and x + γΔx and Δx(1 − γ)/(2 − γ) at x + Δx; they sum to Δx, are
positive and integrate linear functions exactly. The stage points are therefore deposit
points of their own (``Grid.deposit_stations``). ``scheme="crank_nicolson"`` and
``"backward_euler"`` take one θ-stage per step instead.

Safeguard. A column whose step leaves [0, 1] by more than the bound tolerance, whose Newton
increment stays above the Newton tolerance or that is not finite is first redone with
``Grid.retry_newton_iterations()`` iterations from the attempt. If it is still rejected, the
whole step is redone by backward Euler with the fitted flux (first order in x, but 1/Pe kept,
so the derivative in Pe stays physical), and where that too is rejected by backward Euler
with the capped flux (``flux``), which is bounded (its face fluxes restart from the capped
flux of the new column). Both backward-Euler redos count in ``fallback_steps``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._grid import Grid
from .column import Column, Physics
from .fitted_flux import face_relation, feed_flux, net_flux
from .flux import face_flux
from .march import MarchStatus, bound_violation, column_step
from .step import StepInputs
from .tridiagonal import solve_tridiagonal

GAMMA = 2.0 - np.sqrt(2.0)
"""TR-BDF2's stage fraction γ = 2 − √2 (the value for which both stages share one Jacobian
scale, γ/2 = (1 − γ)/(2 − γ))."""

BDF2_STAGE = 1.0 / (GAMMA * (2.0 - GAMMA))
BDF2_START = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
BDF2_WEIGHT = (1.0 - GAMMA) / (2.0 - GAMMA)
STAGE_WEIGHTS = (0.5 / (2.0 - GAMMA), 0.5 / (2.0 - GAMMA), BDF2_WEIGHT)
"""Deposit quadrature of one TR-BDF2 step at x, x + γΔx, x + Δx, in units of Δx."""


def stage_solve(v, flux, known, mass, weight, phi, *, physics: Physics, column: Column,
                iterations, min_batch):
    """Newton on M v + known + weight · G(v, F) = 0 with the face relations, from (v, F).

    Returns the new (v, F) and the max-norm over z of each column's last node increment."""
    zero = jnp.zeros_like(v[:1])
    for _ in range(iterations):
        relation, d_flux, d_left, d_right = face_relation(v, flux, phi, physics, column)
        offset, slope_left, slope_right = -relation / d_flux, -d_left / d_flux, -d_right / d_flux
        balance = mass * v + known + weight * net_flux(v, flux, column)
        rhs = -balance - weight * (jnp.concatenate([offset, zero])
                                   - jnp.concatenate([zero, offset]))
        diagonal = mass + weight * (jnp.concatenate([slope_left, zero])
                                    - jnp.concatenate([zero + column.w_bottom, slope_right]))
        upper = weight * jnp.concatenate([slope_right, zero])
        lower = -weight * jnp.concatenate([zero, slope_left])
        delta = solve_tridiagonal(lower, diagonal, upper, rhs, min_batch)
        flux = flux + offset + slope_left * delta[:-1] + slope_right * delta[1:]
        v = v + delta
    return v, flux, jnp.max(jnp.abs(delta), axis=0)


class _Carry(NamedTuple):
    v: jnp.ndarray
    flux: jnp.ndarray
    v_previous: jnp.ndarray
    flux_previous: jnp.ndarray
    dx_previous: jnp.ndarray
    first_moment: jnp.ndarray
    second_moment: jnp.ndarray
    status: MarchStatus


def _predict(now, previous, ratio, c0=None):
    guess = now + ratio * (now - previous)
    return guess if c0 is None else jnp.clip(guess, -c0, 1.0 - c0)


def march(physics: Physics, column: Column, phi, dx, grid: Grid, output):
    """March a batch with the fitted flux (module docstring); the interface of
    ``march.march``, except that ``stacked`` holds the deposit (or field) at every deposit
    point after the feed and the quadrature weight of every deposit point:
    ``(values, weights)`` of shapes (P − 1, B) or (P − 1, N_z + 1, B), and (P, B)."""
    dtype = phi.dtype
    bound_tol, newton_tol = grid.tolerances()
    batch = physics.lam.shape[0]
    physics = Physics(*(leaf[None, :] for leaf in physics))
    column = column.batch_last()
    c0 = physics.c0
    two_stage = grid.scheme == "tr_bdf2"
    theta = 0.5 if grid.scheme == "crank_nicolson" else 1.0
    retry_iterations = grid.retry_newton_iterations()
    one = jnp.asarray(1.0, dtype)

    def fallback(v, phi_now, phi_next, step_dx):
        inputs = StepInputs(v, physics, phi_now, phi_next, step_dx, one)
        v_next, increment = column_step(inputs, v, column, grid, retry_iterations)
        flux_next = face_flux(v_next[:-1], v_next[1:], phi_next, physics, column)[0]
        return v_next, flux_next, increment

    def stages(v, flux, carry, phi_now, phi_next, step_dx, startup, ratio, iterations,
               guesses=None):
        """One step's stage solves; ``guesses``: (v, F) of each stage to start from."""
        mass_now = phi_now * column.inflow_volume
        g_now = net_flux(v, flux, column)
        solve = functools.partial(stage_solve, physics=physics, column=column,
                                  iterations=iterations, min_batch=grid.cyclic_reduction_min_batch)
        if two_stage:
            phi_stage = phi_now + GAMMA * (phi_next - phi_now)
            mass_stage = phi_stage * column.inflow_volume
            half = 0.5 * GAMMA * step_dx
            first = guesses[0] if guesses else (
                _predict(v, carry.v_previous, GAMMA * ratio, c0),
                _predict(flux, carry.flux_previous, GAMMA * ratio))
            v_stage, flux_stage, inc_stage = solve(
                *first, -mass_now * v + half * g_now, mass_stage, half, phi_stage)
            extend = (1.0 - GAMMA) / GAMMA
            second = guesses[1] if guesses else (
                _predict(v_stage, v, extend, c0), _predict(flux_stage, flux, extend))
            v_next, flux_next, inc_next = solve(
                *second, -BDF2_STAGE * mass_stage * v_stage + BDF2_START * mass_now * v,
                phi_next * column.inflow_volume, BDF2_WEIGHT * step_dx, phi_next)
            return (v_stage, v_next, flux_next, jnp.maximum(inc_stage, inc_next),
                    bound_violation(v_stage, c0), flux_stage)
        step_theta = jnp.where(startup, one, theta)
        first = guesses[0] if guesses else (_predict(v, carry.v_previous, ratio, c0),
                                            _predict(flux, carry.flux_previous, ratio))
        v_next, flux_next, increment = solve(
            *first, -mass_now * v + step_dx * (1.0 - step_theta) * g_now,
            phi_next * column.inflow_volume, step_dx * step_theta, phi_next)
        return v_next, v_next, flux_next, increment, jnp.zeros((batch,), dtype), flux_next

    def step(carry: _Carry, coefficients):
        phi_now, phi_next, step_dx, startup = coefficients
        v, flux = carry.v, carry.flux
        ratio = step_dx / carry.dx_previous
        attempt = stages(v, flux, carry, phi_now, phi_next, step_dx, startup, ratio,
                         grid.newton_iterations)
        v_stage, v_next, flux_next, increment, stage_violation, flux_stage = attempt
        violation = jnp.maximum(stage_violation, bound_violation(v_next, c0))
        rejected = jnp.zeros((batch,), bool)
        if grid.safeguard:
            rejected = ((violation > bound_tol) | (increment > newton_tol)
                        | ~jnp.all(jnp.isfinite(v_next) & jnp.isfinite(v_stage), axis=0))

            def redo(state):
                # first more Newton iterations from the attempt, then backward Euler with the
                # capped flux for the columns still rejected
                v_stage_a, v_new, flux_new, inc_new, violation_a = state
                finite = lambda a, b: jnp.where(jnp.isfinite(a), a, b)  # noqa: E731
                guesses = ((finite(v_stage_a, v), finite(flux_stage, flux)),
                           (finite(v_new, v), finite(flux_new, flux)))
                again = stages(v, flux, carry, phi_now, phi_next, step_dx, startup, ratio,
                               retry_iterations, guesses)
                v_stage_b, v_b, flux_b, inc_b, stage_violation_b, _ = again
                violation_b = jnp.maximum(stage_violation_b, bound_violation(v_b, c0))
                still = ((violation_b > bound_tol) | (inc_b > newton_tol)
                         | ~jnp.all(jnp.isfinite(v_b) & jnp.isfinite(v_stage_b), axis=0))
                pick = lambda mask, a, b: jnp.where(mask, a, b)  # noqa: E731
                # backward Euler with the fitted flux (first order, 1/Pe kept), then with the
                # capped flux (bounded) for the columns still rejected
                v_fe, flux_fe, inc_fe = stage_solve(
                    v, flux, -(phi_now * column.inflow_volume) * v,
                    phi_next * column.inflow_volume, step_dx, phi_next, physics=physics,
                    column=column, iterations=retry_iterations,
                    min_batch=grid.cyclic_reduction_min_batch)
                bad_fe = ((bound_violation(v_fe, c0) > bound_tol) | (inc_fe > newton_tol)
                          | ~jnp.all(jnp.isfinite(v_fe), axis=0))
                v_cb, flux_cb, inc_cb = fallback(v, phi_now, phi_next, step_dx)
                v_be = pick(bad_fe, v_cb, v_fe)
                flux_be = pick(bad_fe, flux_cb, flux_fe)
                inc_be = pick(bad_fe, inc_cb, inc_fe)
                v_b = pick(still, v_be, v_b)
                return (pick(rejected, pick(still, 0.5 * (v + v_b), v_stage_b), v_stage_a),
                        pick(rejected, v_b, v_new),
                        pick(rejected, pick(still, flux_be, flux_b), flux_new),
                        pick(rejected, pick(still, inc_be, inc_b), inc_new),
                        pick(rejected, pick(still, bound_violation(v_b, c0), violation_b),
                             violation_a)), rejected & still

            (v_stage, v_next, flux_next, increment, violation), rejected = jax.lax.cond(
                jnp.any(rejected), redo, lambda state: (state, jnp.zeros_like(rejected)),
                (v_stage, v_next, flux_next, increment, violation))
        # deposit points of the step and their weights (a fallen-back step is right-point)
        if two_stage:
            weights = [jnp.where(rejected, 0.0, step_dx * w) for w in STAGE_WEIGHTS[:2]]
            weights.append(jnp.where(rejected, step_dx, step_dx * STAGE_WEIGHTS[2]))
            points = (v[0], v_stage[0], v_next[0])
        else:
            old = jnp.where(rejected | startup, 0.0, step_dx * (1.0 - theta))
            weights = [old, step_dx - old]
            points = (v[0], v_next[0])
        first = carry.first_moment + sum(w * b for w, b in zip(weights, points, strict=True))
        second = carry.second_moment + sum(w * b**2 for w, b in zip(weights, points, strict=True))
        status = MarchStatus(
            fallback_steps=carry.status.fallback_steps + rejected.astype(jnp.int32),
            bound_violation=jnp.maximum(carry.status.bound_violation, violation),
            newton_increment=jnp.maximum(carry.status.newton_increment, increment),
        )
        new_carry = _Carry(v_next, flux_next, v, flux, step_dx, first, second, status)
        if output == "intensity":
            return new_carry, None
        later = (v_stage, v_next) if two_stage else (v_next,)
        values = jnp.stack([a[0] if output == "deposit" else a for a in later])
        return new_carry, (values, jnp.stack(weights))

    zeros = jnp.zeros((batch,), dtype)
    columns = jnp.zeros(column.inflow_volume.shape[:1] + (batch,), dtype)
    faces = feed_flux(phi[0], physics, column, columns[:-1])
    start = _Carry(columns, faces, columns, faces, dx[0], zeros, zeros,
                   MarchStatus(jnp.zeros((batch,), jnp.int32), zeros, zeros))
    startup = jnp.arange(dx.shape[0]) < (0 if two_stage else grid.startup_steps)
    final, stacked = jax.lax.scan(step, start, (phi[:-1], phi[1:], dx, startup))
    if stacked is not None:
        values, weights = stacked  # (num_x, S, ...), (num_x, S + 1, B)
        values = values.reshape((-1,) + values.shape[2:])
        # the step's first point is the previous step's last: add the weights up
        per_step = weights.shape[1]
        point_weights = jnp.zeros((dx.shape[0] * (per_step - 1) + 1, batch), dtype)
        for k in range(per_step):
            index = np.arange(dx.shape[0]) * (per_step - 1) + k
            point_weights = point_weights.at[index].add(weights[:, k])
        stacked = (values, point_weights)
    return final.first_moment, final.second_moment, final.status, stacked
