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
``Grid.retry_newton_iterations()`` iterations from the attempt (only the rejected columns,
gathered in chunks of ``Grid.retry_chunk_columns(B)`` columns, as in ``march``). If it is still
rejected, the whole step is redone by backward Euler with the fitted flux (first order in x,
but 1/Pe kept, so the derivative in Pe stays physical), and where that too is rejected by
backward Euler with the capped flux (``flux``), which is bounded (its face fluxes restart from
the capped flux of the new column; where its Newton iteration fails too, it is solved by
continuation in the step length, ``march.backward_euler``). Both backward-Euler redos count in
``fallback_steps``.

Derivatives (``Grid.adjoint="implicit"``, the default). The step is evaluated, never
differentiated through its iterations: each stage's root u = (v, F) of
S(u; a) = (M v + known + weight G(v, F), R(F, v; Λ, 1/Pe, c0)) is differentiated by the
implicit function theorem, u̇ = −(∂S/∂u)⁻¹ ∂S/∂a · ȧ, with the same elimination of the face
relations as Newton's (:func:`eliminate`). The TR-BDF2 chain is followed stage by stage (the
BDF2 stage's known part holds v_γ), and a column the safeguard redid is differentiated as the
root of the residual it satisfies (fitted or capped backward Euler), the choice held fixed.
Reverse mode keeps the step's outputs and that choice, and rebuilds the linearisations from
them. ``"unrolled"`` differentiates through the iterations (a cross-check, far slower to
compile).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.ad_checkpoint import checkpoint_name

from .._grid import Grid
from .adjoint import AUX_NAME, ROOT_NAME, SAVED_NAMES
from .batching import fold_vmap
from .column import Column, Physics
from .fitted_flux import face_relation, feed_flux, net_flux
from .flux import face_flux
from .march import (
    MarchStatus,
    backward_euler,
    bound_violation,
    redo_rejected,
    step_failed,
)
from .step import StepInputs, theta_residual
from .tridiagonal import solve_direct, solve_tridiagonal

GAMMA = 2.0 - np.sqrt(2.0)
"""TR-BDF2's stage fraction γ = 2 − √2 (the value for which both stages share one Jacobian
scale, γ/2 = (1 − γ)/(2 − γ))."""

BDF2_STAGE = 1.0 / (GAMMA * (2.0 - GAMMA))
BDF2_START = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
BDF2_WEIGHT = (1.0 - GAMMA) / (2.0 - GAMMA)
STAGE_WEIGHTS = (0.5 / (2.0 - GAMMA), 0.5 / (2.0 - GAMMA), BDF2_WEIGHT)
"""Deposit quadrature of one TR-BDF2 step at x, x + γΔx, x + Δx, in units of Δx."""


def eliminate(balance, relation, derivatives, mass, weight, column: Column, min_batch):
    """Solve one stage's linearisation for (δv, δF): the balances
    (mass + weight ∂G/∂v) δv + weight ∂G/∂F δF = −balance and the face relations
    R_F δF + R_l δv_l + R_r δv_r = −relation, with ``derivatives`` = (R_F, R_l, R_r).

    Each face relation gives δF = −(relation + R_l δv_l + R_r δv_r)/R_F; substituted into
    the balances (G is linear in (v, F)) it leaves a tridiagonal system in δv. Newton's
    iteration and the implicit derivative (``stage_tangent``) both solve this system.
    """
    d_flux, d_left, d_right = derivatives
    zero = jnp.zeros_like(balance[:1])
    offset, slope_left, slope_right = -relation / d_flux, -d_left / d_flux, -d_right / d_flux
    rhs = -balance - weight * (jnp.concatenate([offset, zero])
                               - jnp.concatenate([zero, offset]))
    diagonal = mass + weight * (jnp.concatenate([slope_left, zero])
                                - jnp.concatenate([zero + column.w_bottom, slope_right]))
    upper = weight * jnp.concatenate([slope_right, zero])
    lower = -weight * jnp.concatenate([zero, slope_left])
    delta = solve_tridiagonal(lower, diagonal, upper, rhs, min_batch)
    return delta, offset + slope_left * delta[:-1] + slope_right * delta[1:]


def stage_solve(v, flux, known, mass, weight, phi, *, physics: Physics, column: Column,
                iterations, min_batch, rolled=False):
    """Newton on M v + known + weight · G(v, F) = 0 with the face relations, from (v, F).

    ``rolled=True`` iterates in a ``lax.fori_loop`` (one copy of the iteration in the
    compiled program; for a solve that is not differentiated through its iterations, as
    under the implicit derivative). Returns the new (v, F) and the max-norm over z of each
    column's last node increment."""
    def iterate(state):
        v, flux, _ = state
        relation, *derivatives = face_relation(v, flux, phi, physics, column)
        balance = mass * v + known + weight * net_flux(v, flux, column)
        delta, flux_delta = eliminate(balance, relation, derivatives, mass, weight, column,
                                      min_batch)
        return v + delta, flux + flux_delta, delta

    state = (v, flux, jnp.zeros_like(v))
    if rolled:
        state = jax.lax.fori_loop(0, iterations, lambda _, state: iterate(state), state)
    else:
        for _ in range(iterations):
            state = iterate(state)
    v, flux, delta = state
    return v, flux, jnp.max(jnp.abs(delta), axis=0)


def stage_tangent(v, flux, known_dot, physics, physics_dot, mass, weight, phi, column,
                  min_batch):
    """The implicit derivative of a stage's root (v, F) (the solution of ``stage_solve``):

        J (v̇, Ḟ) = −(∂S/∂a · ȧ),   S = (M v + known + weight G(v, F),  R(F, v; Λ, 1/Pe, c0)),

    with ∂S/∂a · ȧ = (knowṅ, ∂R/∂p · ṗ) at the fixed root and J its Jacobian in (v, F), solved
    by :func:`eliminate` (module ``adjoint`` explains why this is the exact derivative)."""
    def relation_of(p):
        return face_relation(v, flux, phi, p, column)

    (_, *derivatives), (relation_dot, *_) = jax.jvp(relation_of, (physics,), (physics_dot,))
    return eliminate(known_dot, relation_dot, derivatives, mass, weight, column, min_batch)


class _Carry(NamedTuple):
    v: jnp.ndarray
    flux: jnp.ndarray
    v_previous: jnp.ndarray
    flux_previous: jnp.ndarray
    dx_previous: jnp.ndarray
    first_moment: jnp.ndarray
    second_moment: jnp.ndarray
    status: MarchStatus


class _StepInputs(NamedTuple):
    """What one step of the fitted march depends on (everything traced that reaches its
    implicit derivative; the predictor's columns travel separately, as the guess)."""

    v: jnp.ndarray  # (N_z + 1, B) node departures at x
    flux: jnp.ndarray  # (N_z, B) face fluxes at x
    physics: Physics  # (1, B) each
    column: Column  # batch-last
    phi_now: jnp.ndarray  # 1 − x
    phi_next: jnp.ndarray  # 1 − x'
    dx: jnp.ndarray  # x' − x
    startup: jnp.ndarray  # bool: a start-up (backward-Euler) step


REGULAR, FITTED_EULER, CAPPED_EULER = 0, 1, 2
"""How a column's step was taken (``mode``): the scheme's stages, or a safeguard redo by
backward Euler with the fitted flux, or with the capped flux."""


def _predict(now, previous, ratio, c0=None):
    guess = now + ratio * (now - previous)
    return guess if c0 is None else jnp.clip(guess, -c0, 1.0 - c0)


def _is_column(args):
    """Which leaves of ``advance``'s (guess, inputs) carry the batch axis (for ``fold_vmap``)."""
    guess, inputs = args
    physics = Physics(True, True, True)
    return ((True, True, False),
            _StepInputs(True, True, physics, jax.tree_util.tree_map(lambda _: False,
                                                                     inputs.column),
                        False, False, False, False))


def _advance(guess, inputs: _StepInputs, grid: Grid):
    """One step of the batch (stages, then the safeguard), evaluated only.

    Returns ``((v_stage, v', F_stage, F'), (increment, violation, mode))``: the stage and
    new columns and face fluxes (for a one-stage scheme the stage is the new column; for a
    column redone by backward Euler the stage is (v + v')/2, F_stage = F'), and per column
    the last Newton increment, the bound violation and the ``mode`` of the step.
    """
    v_previous, flux_previous, ratio = guess
    v, flux, physics, column, phi_now, phi_next, step_dx, startup = inputs
    dtype = v.dtype
    batch = v.shape[1]
    bound_tol, newton_tol = grid.tolerances()
    c0 = physics.c0
    two_stage = grid.scheme == "tr_bdf2"
    theta = 0.5 if grid.scheme == "crank_nicolson" else 1.0
    retry_iterations = grid.retry_newton_iterations()
    one = jnp.asarray(1.0, dtype)
    rolled = grid.adjoint == "implicit"  # the stages are evaluated, not differentiated

    def fallback(v, physics):
        step_inputs = StepInputs(v, physics, phi_now, phi_next, step_dx, one)
        v_next, increment = backward_euler(step_inputs, column, grid, retry_iterations)
        flux_next = face_flux(v_next[:-1], v_next[1:], phi_next, physics, column)[0]
        return v_next, flux_next, increment

    def stages(v, flux, physics, iterations, guesses=None):
        """One step's stage solves; ``guesses``: (v, F) of each stage to start from."""
        c0 = physics.c0
        mass_now = phi_now * column.inflow_volume
        g_now = net_flux(v, flux, column)
        solve = functools.partial(stage_solve, physics=physics, column=column,
                                  iterations=iterations, min_batch=grid.cyclic_reduction_min_batch,
                                  rolled=rolled)
        if two_stage:
            phi_stage = phi_now + GAMMA * (phi_next - phi_now)
            mass_stage = phi_stage * column.inflow_volume
            half = 0.5 * GAMMA * step_dx
            first = guesses[0] if guesses else (
                _predict(v, v_previous, GAMMA * ratio, c0),
                _predict(flux, flux_previous, GAMMA * ratio))
            v_stage, flux_stage, inc_stage = solve(
                *first, -mass_now * v + half * g_now, mass_stage, half, phi_stage)
            extend = (1.0 - GAMMA) / GAMMA
            second = guesses[1] if guesses else (
                _predict(v_stage, v, extend, c0), _predict(flux_stage, flux, extend))
            v_next, flux_next, inc_next = solve(
                *second, -BDF2_STAGE * mass_stage * v_stage + BDF2_START * mass_now * v,
                phi_next * column.inflow_volume, BDF2_WEIGHT * step_dx, phi_next)
            return (v_stage, v_next, flux_stage, flux_next, jnp.maximum(inc_stage, inc_next),
                    bound_violation(v_stage, c0))
        step_theta = jnp.where(startup, one, theta)
        first = guesses[0] if guesses else (_predict(v, v_previous, ratio, c0),
                                            _predict(flux, flux_previous, ratio))
        v_next, flux_next, increment = solve(
            *first, -mass_now * v + step_dx * (1.0 - step_theta) * g_now,
            phi_next * column.inflow_volume, step_dx * step_theta, phi_next)
        return v_next, v_next, flux_next, flux_next, increment, jnp.zeros_like(increment)

    def rejects(attempt, c0=c0):
        v_stage, v_next, _, _, increment, stage_violation = attempt
        violation = jnp.maximum(stage_violation, bound_violation(v_next, c0))
        bad = ((violation > bound_tol) | (increment > newton_tol)
               | ~jnp.all(jnp.isfinite(v_next) & jnp.isfinite(v_stage), axis=0))
        return bad, violation

    v_stage, v_next, flux_stage, flux_next, increment, _ = attempt = stages(
        v, flux, physics, grid.newton_iterations)
    rejected, violation = rejects(attempt)
    mode = jnp.zeros((batch,), jnp.int32)
    if not grid.safeguard:
        return (v_stage, v_next, flux_stage, flux_next), (increment, violation, mode)

    def redo(columns, state):
        # The rejected columns only (``redo_rejected``): first more Newton iterations from
        # the attempt; for the columns still rejected, backward Euler with the fitted flux
        # (first order, 1/Pe kept), and where that too is rejected, backward Euler with the
        # capped flux (bounded).
        v, flux, *physics = columns
        physics = Physics(*physics)
        c0 = physics.c0
        v_stage_a, v_new, flux_stage_a, flux_new, _, _, _ = state
        finite = lambda a, b: jnp.where(jnp.isfinite(a), a, b)  # noqa: E731
        guesses = ((finite(v_stage_a, v), finite(flux_stage_a, flux)),
                   (finite(v_new, v), finite(flux_new, flux)))
        again = stages(v, flux, physics, retry_iterations, guesses)
        still, violation_b = rejects(again, c0)
        v_stage_b, v_b, flux_stage_b, flux_b, inc_b, _ = again
        pick = lambda mask, a, b: jnp.where(mask, a, b)  # noqa: E731
        v_fe, flux_fe, inc_fe = stage_solve(
            v, flux, -(phi_now * column.inflow_volume) * v, phi_next * column.inflow_volume,
            step_dx, phi_next, physics=physics, column=column, iterations=retry_iterations,
            min_batch=grid.cyclic_reduction_min_batch, rolled=rolled)
        bad_fe = step_failed(v_fe, inc_fe, c0, grid)
        v_cb, flux_cb, inc_cb = fallback(v, physics)
        v_be, flux_be, inc_be = (pick(bad_fe, a, b) for a, b in
                                 ((v_cb, v_fe), (flux_cb, flux_fe), (inc_cb, inc_fe)))
        v_b, flux_b = pick(still, v_be, v_b), pick(still, flux_be, flux_b)
        v_stage_b = pick(still, 0.5 * (v + v_b) if two_stage else v_b, v_stage_b)
        flux_stage_b = pick(still, flux_b, flux_stage_b)
        mode = jnp.where(still, jnp.where(bad_fe, CAPPED_EULER, FITTED_EULER), REGULAR)
        return (v_stage_b, v_b, flux_stage_b, flux_b, pick(still, inc_be, inc_b),
                pick(still, bound_violation(v_b, c0), violation_b), mode.astype(jnp.int32))

    state = (v_stage, v_next, flux_stage, flux_next, increment, violation, mode)
    state = jax.lax.cond(
        jnp.any(rejected),
        lambda state: redo_rejected(redo, rejected, (v, flux, *physics), state,
                                    columns_per_chunk=grid.retry_chunk_columns(v.shape[-1])),
        lambda state: state, state)
    v_stage, v_next, flux_stage, flux_next, increment, violation, mode = state
    return (v_stage, v_next, flux_stage, flux_next), (increment, violation, mode)


def _tangent(inputs: _StepInputs, dot: _StepInputs, outputs, mode, grid: Grid):
    """The derivative of a step's outputs (v_stage, v', F_stage, F') in the direction ``dot``
    of its inputs, by the implicit function theorem at the roots the step found: each stage
    is differentiated as the root of its residual (``stage_tangent``), the capped
    backward-Euler redo as the root of ``step.theta_residual``. Linear in ``dot``."""
    v, flux, physics, column, phi_now, phi_next, step_dx, startup = inputs
    v_dot, flux_dot, physics_dot = dot.v, dot.flux, dot.physics
    v_stage, v_next, flux_stage, flux_next = outputs
    min_batch = grid.cyclic_reduction_min_batch
    mass_now = phi_now * column.inflow_volume
    mass_next = phi_next * column.inflow_volume
    tangent = functools.partial(stage_tangent, physics=physics, physics_dot=physics_dot,
                                column=column, min_batch=min_batch)
    if grid.scheme == "tr_bdf2":
        phi_stage = phi_now + GAMMA * (phi_next - phi_now)
        mass_stage = phi_stage * column.inflow_volume
        half = 0.5 * GAMMA * step_dx
        known = -mass_now * v_dot + half * net_flux(v_dot, flux_dot, column)
        stage_dot = tangent(v_stage, flux_stage, known, mass=mass_stage, weight=half,
                            phi=phi_stage)
        known = -BDF2_STAGE * mass_stage * stage_dot[0] + BDF2_START * mass_now * v_dot
        next_dot = tangent(v_next, flux_next, known, mass=mass_next,
                           weight=BDF2_WEIGHT * step_dx, phi=phi_next)
    else:
        step_theta = jnp.where(startup, 1.0, 0.5 if grid.scheme == "crank_nicolson" else 1.0)
        known = -mass_now * v_dot + step_dx * (1.0 - step_theta) * net_flux(v_dot, flux_dot,
                                                                           column)
        next_dot = tangent(v_next, flux_next, known, mass=mass_next,
                           weight=step_dx * step_theta, phi=phi_next)
        stage_dot = next_dot
    regular = (stage_dot[0], next_dot[0], stage_dot[1], next_dot[1])
    if not grid.safeguard:
        return regular

    def redone(regular):
        fitted_v, fitted_flux = tangent(v_next, flux_next, -mass_now * v_dot, mass=mass_next,
                                        weight=step_dx, phi=phi_next)
        one = jnp.ones((), v.dtype)

        def capped_residual(v_now, p):
            residual = theta_residual(StepInputs(v_now, p, phi_now, phi_next, step_dx, one),
                                      column)
            return residual(v_next)

        (_, (lower, diagonal, upper)), (residual_dot, _) = jax.jvp(
            capped_residual, (v, physics), (v_dot, physics_dot))
        capped_v = solve_direct(lower, diagonal, upper, -residual_dot, min_batch)
        _, capped_flux = jax.jvp(
            lambda u, p: face_flux(u[:-1], u[1:], phi_next, p, column)[0],
            (v_next, physics), (capped_v, physics_dot))
        stage_v, new_v, stage_flux, new_flux = regular
        fitted, capped = mode == FITTED_EULER, mode == CAPPED_EULER
        new_v = jnp.where(capped, capped_v, jnp.where(fitted, fitted_v, new_v))
        new_flux = jnp.where(capped, capped_flux, jnp.where(fitted, fitted_flux, new_flux))
        fell_back = mode != REGULAR
        if grid.scheme == "tr_bdf2":
            stage_v = jnp.where(fell_back, 0.5 * (v_dot + new_v), stage_v)
        else:
            stage_v = new_v
        stage_flux = jnp.where(fell_back, new_flux, stage_flux)
        return stage_v, new_v, stage_flux, new_flux

    return jax.lax.cond(jnp.any(mode != REGULAR), redone, lambda regular: regular, regular)


def _implicit_advance(grid: Grid):
    """``_advance`` with the implicit derivative (``_tangent``) and the ``vmap`` rule that
    folds a mapped axis into the batch (``batching``)."""
    forward = fold_vmap(functools.partial(_advance, grid=grid), _is_column)

    @jax.custom_jvp
    def advance(guess, inputs):
        return forward(guess, inputs)

    @advance.defjvp
    def advance_jvp(primals, tangents):
        guess, inputs = primals
        _, dot = tangents
        # The root through ``advance`` itself, not ``forward``: a second derivative then
        # differentiates this rule again instead of the stages' iterations.
        outputs, (increment, violation, mode) = advance(guess, inputs)
        # Named, so that the march's checkpoint keeps them and the backward pass rebuilds
        # the linearisation from them without rerunning the stages (``adjoint``).
        outputs = tuple(checkpoint_name(a, ROOT_NAME) for a in outputs)
        mode = checkpoint_name(mode, AUX_NAME)
        outputs_dot = _tangent(inputs, dot, outputs, mode, grid)
        aux = (increment, violation, mode)
        aux_dot = (jnp.zeros_like(increment), jnp.zeros_like(violation),
                   np.zeros(mode.shape, dtype=jax.dtypes.float0))
        return (outputs, aux), (outputs_dot, aux_dot)

    return advance


def march(physics: Physics, column: Column, phi, dx, grid: Grid, output):
    """March a batch with the fitted flux (module docstring); the interface of
    ``march.march``, except that ``stacked`` holds the deposit (or field) at every deposit
    point after the feed and the quadrature weight of every deposit point:
    ``(values, weights)`` of shapes (P − 1, B) or (P − 1, N_z + 1, B), and (P, B)."""
    dtype = phi.dtype
    batch = physics.lam.shape[0]
    physics = Physics(*(leaf[None, :] for leaf in physics))
    column = column.batch_last()
    two_stage = grid.scheme == "tr_bdf2"
    theta = 0.5 if grid.scheme == "crank_nicolson" else 1.0
    implicit = grid.adjoint == "implicit"
    advance = _implicit_advance(grid) if implicit else functools.partial(_advance, grid=grid)

    def step(carry: _Carry, coefficients):
        phi_now, phi_next, step_dx, startup = coefficients
        v, flux = carry.v, carry.flux
        guess = (carry.v_previous, carry.flux_previous, step_dx / carry.dx_previous)
        inputs = _StepInputs(v, flux, physics, column, phi_now, phi_next, step_dx, startup)
        (v_stage, v_next, _, flux_next), (increment, violation, mode) = advance(guess, inputs)
        rejected = mode != REGULAR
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
            deposit_jump=jnp.maximum(carry.status.deposit_jump, jnp.max(
                jnp.abs(jnp.diff(jnp.stack(points), axis=0)), axis=0)),
        )
        new_carry = _Carry(v_next, flux_next, v, flux, step_dx, first, second, status)
        if output == "intensity":
            return new_carry, None
        later = (v_stage, v_next) if two_stage else (v_next,)
        values = jnp.stack([a[0] if output == "deposit" else a for a in later])
        return new_carry, (values, jnp.stack(weights))

    if implicit:
        step = jax.checkpoint(step, policy=jax.checkpoint_policies.save_only_these_names(
            *SAVED_NAMES))
    zeros = jnp.zeros((batch,), dtype)
    columns = jnp.zeros(column.inflow_volume.shape[:1] + (batch,), dtype)
    faces = feed_flux(phi[0], physics, column, columns[:-1])
    start = _Carry(columns, faces, columns, faces, dx[0], zeros, zeros,
                   MarchStatus(jnp.zeros((batch,), jnp.int32), zeros, zeros, zeros))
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
