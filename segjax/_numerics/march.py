"""The march in x: a ``lax.scan`` of θ-steps over a batch of columns, with the safeguard
that redoes rejected steps by backward Euler, and the status it accumulates.

Each step runs a fixed number of Newton iterations (``newton``) on the step's residual
(``step``) from the linear extrapolation of the last two columns.

Layout. A batch of columns is one (N_z + 1, B) array, z first and the batch last, so that
every operation of the step, the tridiagonal solve included, is a vector operation over the
batch (on the 2-core CPU ~2.7× faster at B = 1024 than a per-column LAPACK solve mapped over
the batch).

Why CN rings and what is done about it: where a sharp front moves, modes with
Δx·(stiffness) ≫ 1 are amplified by ≈ −1 per step; with ``Grid.safeguard`` the step is redone
with backward Euler whenever the CN column leaves [0, 1] (or Newton has not converged), which
damps them, and the switch is counted in the status. Only the rejected columns are redone,
gathered in chunks (see :func:`march`); a step in which none is rejected pays nothing.

Moving z nodes (``Grid(z_grading="interface")``, ``moving_nodes``). The carry holds each
heap's nodes with what its grid takes from them (``moving_nodes.NodeGeometry``: e^{kz} at the
faces and w at the cell boundaries, evaluated once per station, not once per step and grid);
before each step the next station's are placed from the current columns, and the step's
residual is the θ-step on the two stations' grids. The predictor's first iterate and the
current column (the next step's previous one) are interpolated to the new nodes with one
search for both (:func:`_interpolation`). Every step is then checked, the start-up ones too,
and a column that fails its backward-Euler retry is redone once more on the
nodes of the previous station (which it then keeps).

Derivatives (``Grid.adjoint``). ``"implicit"``: each step's forward solve (Newton and
safeguard, :func:`advance`) is evaluated only, and the new column is differentiated as the
root of the residual it satisfies (``adjoint``); that forward solve also carries a ``vmap``
rule that folds a user's mapped axis into the batch (``batching``). ``"unrolled"``:
derivatives through the Newton iterations and the retry, as written (a cross-check; slower,
and its ``vmap`` turns the safeguard's conds into selects).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._grid import Grid
from .adjoint import SAVED_NAMES, implicit_solve
from .batching import fold_vmap
from .column import Column, Physics
from .flux import cell_peclet
from .moving_nodes import (
    NodeGeometry,
    columns_at_rest,
    columns_between,
    need,
    node_geometry,
    place_nodes,
    uniform_nodes,
)
from .newton import newton
from .step import StepInputs, theta_residual

CONTINUATION_STAGES = (16, 128)
"""A backward-Euler retry whose Newton iteration fails is solved again by continuation in the
step length, through n backward-Euler steps from the same column (lengths Δx/n, 2Δx/n, …, Δx),
each started from the last one's solution (:func:`backward_euler`): n = 16 first, and for
the columns where that fails too, n = 128. Measured on 96 × 384 at the 144 points of
the stability atlas: 16 stages alone left 17 (c0 = 0.9) and 16 (c0 = 0.99) points with an
unconverged step, 64 none; at (Λ, Pe) = (79, 100) on 96 × 768, 8 stages left one step
unconverged, 16 converged it."""

STAY_ITERATIONS = 3
"""On moving nodes, a step redone on the nodes at rest gets this many times the retry's Newton
iterations (the last resort, for the columns whose retry failed: at (Λ, Pe) = (100, 1e4),
(30, 1000) and (1e3, 1e5) 1× left Newton unconverged, 3× converged)."""


class MarchStatus(NamedTuple):
    """Diagnostics accumulated over the march, shape (B,) each.

    Attributes:
        fallback_steps: steps redone with backward Euler by the safeguard.
        bound_violation: max over the field of the distance of c outside [0, 1].
        newton_increment: largest last Newton increment over all steps (convergence).
        deposit_jump: largest change of the deposit c(x, −1) between consecutive deposit
            points (how well the x stations resolve a front on the bed).
        cell_peclet: on moving nodes only (else None), the largest cell Péclet number
            Pe (|ω_f| + |Λ| h_f) Δz_f over the stations.
    """

    fallback_steps: jnp.ndarray
    bound_violation: jnp.ndarray
    newton_increment: jnp.ndarray
    deposit_jump: jnp.ndarray
    cell_peclet: jnp.ndarray | None = None


class _Carry(NamedTuple):
    v: jnp.ndarray  # (N_z + 1, B) current columns
    v_previous: jnp.ndarray  # (N_z + 1, B) columns one station back (for the predictor)
    dx_previous: jnp.ndarray  # () length of the previous step
    first_moment: jnp.ndarray  # (B,) Σ weight · v_bottom
    second_moment: jnp.ndarray  # (B,) Σ weight · v_bottom²
    status: MarchStatus  # (B,) each
    # each heap's z nodes, (N_z + 1, B), and what its grid takes from them (moving nodes only)
    geometry: NodeGeometry | None = None


def bound_violation(v, c0):
    """Distance of c = c0 + v outside [0, 1], per column of a (N_z + 1, B) batch."""
    c = c0 + v
    return jnp.maximum(jnp.max(-c, axis=0), jnp.max(c - 1.0, axis=0)).clip(min=0.0)


def column_step(inputs: StepInputs, guess, column: Column, grid: Grid, iterations):
    """Newton on one θ-step of a (N_z + 1, B) batch: the new columns and last increments."""
    c0 = inputs.physics.c0
    return newton(theta_residual(inputs, column), guess, iterations=iterations, low=-c0,
                  high=1.0 - c0, min_batch=grid.cyclic_reduction_min_batch,
                  rolled=grid.adjoint == "implicit")


def column_bounded(v, c0, grid: Grid):
    """Per column of a (N_z + 1, B) batch: finite, and within [0, 1] to the bound tolerance."""
    return ((bound_violation(v, c0) <= grid.tolerances()[0])
            & jnp.all(jnp.isfinite(v), axis=0))


def step_failed(v, increment, c0, grid: Grid):
    """Per column of a (N_z + 1, B) batch: whether a step's result is rejected (it is not
    :func:`column_bounded`, or its last Newton increment is above the Newton tolerance)."""
    return ~column_bounded(v, c0, grid) | (increment > grid.tolerances()[1])


def backward_euler(inputs: StepInputs, column: Column, grid: Grid, iterations):
    """The backward-Euler step of the columns ``inputs.v`` (Newton from them), and where its
    Newton iteration fails (:func:`step_failed`), the same step by continuation in its
    length. Returns the new columns and their last Newton increments.

    The step from x to x' = x + Δx solves R(v'; Δx) = M(x') v' − M(x) v + Δx G(x', v') = 0.
    Where Λ h Δx / Δz ≫ 1 (strong segregation on fine z cells) Newton from the previous
    column can cycle between projected iterates or diverge (at (Λ, Pe) = (79, 100) on
    96 × 384 the march returned I_d = 1.74 from a field 88 outside [0, 1]). The same
    equation for a shorter step, R(·; sΔx) with x' = x + sΔx, is a backward-Euler step of
    length sΔx from the same column: bounded (the capped flux is monotone) and closer to v.
    So for s = 1/n, 2/n, …, 1 Newton solves R(·; sΔx) = 0 from the solution at the previous
    s: n = 1 (the plain step) first, then n = 16 and n = 128 for the columns that failed
    (``CONTINUATION_STAGES``; halving s instead, from s = 1/128, failed more often). The last
    stage is the step's own residual, so the accepted column is the backward-Euler root that
    the implicit derivative differentiates; only the path to it changes.

    With the implicit adjoint (the step is evaluated, never differentiated through) every
    level runs the same compiled stage loop, a ``lax.while_loop`` over the levels that stops
    at the first level where no column fails: one copy of Newton in the program, as for a
    plain step. With ``Grid(adjoint="unrolled")`` the levels are static (a ``lax.cond`` each),
    each rematerialised in the backward pass (``jax.checkpoint``): reverse mode keeps a level's
    inputs, not its stages' Newton iterates (36 GB at B = 64 on the default grid, 0.4 GB so)."""
    c0 = inputs.physics.c0
    one = jnp.ones((), inputs.v.dtype)
    inputs = inputs._replace(theta=one)

    def continued(attempt, stages):
        """The level with ``stages`` stages (a number, or a traced integer), merged into
        ``attempt`` where it failed."""
        stages_f = jnp.asarray(stages, inputs.v.dtype)

        def stage(k, state):
            guess, _, _ = state
            last = k == stages
            fraction = jnp.asarray(k, inputs.v.dtype) / stages_f
            shorter = inputs._replace(
                phi_next=jnp.where(last, inputs.phi_next, inputs.phi_now - fraction * inputs.dx),
                dx=jnp.where(last, inputs.dx, fraction * inputs.dx))
            v_stage, increment = column_step(shorter, guess, column, grid, iterations)
            return jnp.clip(v_stage, -c0, 1.0 - c0), v_stage, increment

        start = (inputs.v, inputs.v, jnp.zeros_like(attempt[1]))
        _, v_new, inc_new = jax.lax.fori_loop(1, stages + 1, stage, start)
        failed = step_failed(*attempt, c0, grid)
        return (jnp.where(failed[None, :], v_new, attempt[0]),
                jnp.where(failed, inc_new, attempt[1]))

    # No attempt yet: every column "fails" with an infinite increment, so level 0 (the plain
    # step) solves them all.
    attempt = (inputs.v, jnp.full(inputs.v.shape[1:], jnp.inf, inputs.v.dtype))
    levels = (1, *CONTINUATION_STAGES)
    if grid.adjoint != "implicit":
        attempt = continued(attempt, 1)
        for stages in CONTINUATION_STAGES:  # each level only where the one before failed
            # Rematerialised: reverse mode keeps the level's inputs, not each stage's Newton
            # residuals (all stages of both levels at every step and chunk, taken or not).
            level = jax.checkpoint(functools.partial(continued, stages=stages))
            attempt = jax.lax.cond(jnp.any(step_failed(*attempt, c0, grid)), level,
                                   lambda attempt: attempt, attempt)
        return attempt
    stage_counts = jnp.asarray(levels, jnp.int32)

    def more(state):
        level, attempt = state
        return (level < len(levels)) & jnp.any(step_failed(*attempt, c0, grid))

    def next_level(state):
        level, attempt = state
        return level + 1, continued(attempt, stage_counts[level])

    return jax.lax.while_loop(more, next_level, (jnp.zeros((), jnp.int32), attempt))[1]


def advance(guess, step_inputs, grid: Grid):
    """One x step of a (N_z + 1, B) batch: θ-step Newton from ``guess``, then the safeguard.

    The safeguard redoes the rejected columns by backward Euler with
    ``grid.retry_newton_iterations()`` Newton iterations; it costs nothing when no column is
    rejected; otherwise the rejected columns are gathered in chunks of
    ``grid.retry_chunk_columns(B)`` columns, and only the chunks that hold one are redone (a
    ``lax.cond`` per chunk in a ``lax.scan``: one trace).

    Args:
        guess: the first Newton iterate, (N_z + 1, B).
        step_inputs: ``(StepInputs, startup, column)``, startup True for the start-up
            steps, column the z-grid arrays (batch-last).

    Returns:
        ``(v', (increment, theta, rejected))``: the new columns, and per column the last
        Newton increment, the θ of the step taken, and whether the safeguard redid it.
    """
    inputs, startup, column = step_inputs
    physics = inputs.physics
    batch = guess.shape[1]
    per_column = _own_stations(inputs)
    moving = not isinstance(column, Column)  # each heap has z nodes of its own
    if moving:
        column, at_rest = column
    one = jnp.ones((), guess.dtype)
    v_next, increment = column_step(inputs, guess, column, grid, grid.newton_iterations)
    theta = jnp.broadcast_to(inputs.theta, (batch,))
    rejected = jnp.zeros((batch,), bool)
    kept = (rejected,) if moving else ()
    if not grid.safeguard:
        return v_next, (increment, theta, rejected, *kept)
    # Every step is checked, the start-up steps too (from the uniform feed column a stiff
    # step can need more Newton iterations than the fixed count: at (Λ, Pe) = (79, 100) on
    # 96 × 192 a start-up step's iteration stalled, unseen, at an increment of 1e-2). Steps
    # that are backward Euler by design (the start-up of Crank–Nicolson) and only needed
    # the retry's iterations are not counted as fallback steps: the scheme did not change
    # (on moving nodes, where a start-up step can move the nodes far, they are).
    rejected = step_failed(v_next, increment, physics.c0, grid)
    by_design = grid.scheme == "crank_nicolson" and not moving  # start-up steps: BE anyway
    scheme_changed = rejected & ~startup if by_design else rejected
    retry_iterations = grid.retry_newton_iterations()

    stations = (inputs.phi_now, inputs.phi_next, inputs.dx) if per_column else ()
    own_grid = column if moving else None

    def redo(columns, state, iterations=retry_iterations, same_scheme_first=moving):
        v_sub, lam, inv_pe, c0, stations_sub, grid_sub, guess_sub, newton_only, first = columns
        sub_inputs = inputs._replace(v=v_sub, physics=Physics(lam, inv_pe, c0), theta=one)
        if per_column:
            phi_now, phi_next, dx = stations_sub
            sub_inputs = sub_inputs._replace(phi_now=phi_now, phi_next=phi_next, dx=dx)
        def backward(_):
            # From the previous column; on moving nodes from its values at the new nodes.
            if moving:
                return column_step(sub_inputs, guess_sub, grid_sub, grid, iterations)
            return backward_euler(sub_inputs, column, grid, iterations)

        if not same_scheme_first:
            v_be, inc_be = backward(None)
            return v_be, inc_be, jnp.ones_like(state[2])

        # On moving nodes a column that stayed in [0, 1] and was rejected only because Newton
        # had not converged (the first iterate, interpolated to the new nodes, is poorer
        # there: 650 of the 3516 redone steps of the 12 × 12 plane, front stations, 96 × 48)
        # is first continued by the step's own scheme for newton_iterations more: where that
        # converges the step keeps its order. The others, and those it fails, are redone by
        # backward Euler. On fixed nodes the rule would keep the order of few steps (55 of the
        # 3326 redone over that plane on the default grid) and add jumps in I_d where the
        # continuation converges on one side of a parameter value and not on the other
        # (3.4e-4 at (Λ, Pe) = (438, 0.27), where the march had been smooth): there every
        # rejected step is redone by backward Euler. (The moving nodes and the front stations
        # are not differentiated and jump with the parameters anyway.)
        def again(_):
            v_own, inc_own = column_step(sub_inputs._replace(theta=inputs.theta), first,
                                         grid_sub, grid, grid.newton_iterations)
            return v_own, inc_own, newton_only & ~step_failed(v_own, inc_own, c0, grid)

        def skip(_):
            unconverged = jnp.full(newton_only.shape, jnp.inf, v_sub.dtype)
            return v_sub, unconverged, jnp.zeros_like(newton_only)

        v_own, inc_own, kept_order = jax.lax.cond(jnp.any(newton_only), again, skip, None)
        v_be, inc_be = jax.lax.cond(jnp.all(kept_order), lambda _: (v_own, inc_own), backward,
                                    None)
        return (jnp.where(kept_order[None, :], v_own, v_be),
                jnp.where(kept_order, inc_own, inc_be),
                jnp.where(kept_order, state[2], one))

    if moving:  # the columns a continued Newton iteration may keep at their order
        newton_only = rejected & column_bounded(v_next, physics.c0, grid) & (inputs.theta < 1)

    def retry(new):
        # (fixed nodes: the backward-Euler retry starts from the previous column alone)
        moving_only = (guess, newton_only, v_next) if moving else (None, None, None)
        return redo_rejected(redo, rejected, (inputs.v, *physics, stations, own_grid,
                                              *moving_only), new,
                             columns_per_chunk=grid.retry_chunk_columns(batch))

    v_next, increment, theta = jax.lax.cond(jnp.any(rejected), retry, lambda new: new,
                                            (v_next, increment, theta))
    if not moving:
        return v_next, (increment, theta, scheme_changed)
    # A step solved again by its own scheme is no fallback.
    scheme_changed = scheme_changed & ~(newton_only & (theta == inputs.theta))
    # On moving nodes a redone step can still fail (Newton, at Λ ≳ 30 with fine cells): then
    # its nodes stay where they are, and it is redone once more on them by backward Euler.
    kept = rejected & step_failed(v_next, increment, physics.c0, grid)

    def stay(new):
        return redo_rejected(functools.partial(redo, iterations=STAY_ITERATIONS * retry_iterations,
                                               same_scheme_first=False),
                             kept, (inputs.v, *physics, stations, at_rest, inputs.v, None,
                                    None), new,
                             columns_per_chunk=grid.retry_chunk_columns(batch))

    v_next, increment, theta = jax.lax.cond(jnp.any(kept), stay, lambda new: new,
                                            (v_next, increment, theta))
    return v_next, (increment, theta, scheme_changed, kept)


def redo_rejected(redo, rejected, columns, state, *, columns_per_chunk):
    """Redo the rejected columns of a batch only, in chunks: ``state`` with the columns where
    ``rejected`` replaced by ``redo(columns[rejected], state[rejected])``.

    ``columns`` and ``state`` are pytrees of arrays whose last axis is the batch (B,)
    (scalar leaves of ``columns`` are shared by the batch and passed as they are). The
    rejected columns' indices, in order, are padded with B (past the end: clipped when
    gathered, dropped when scattered back) into chunks of ``columns_per_chunk``; a chunk is
    redone only if it holds a rejected column (a ``lax.cond`` per chunk in a ``lax.scan``:
    one trace), so the cost follows their number.
    """
    batch = rejected.shape[0]
    num_chunks = -(-batch // columns_per_chunk)
    (index,) = jnp.nonzero(rejected, size=num_chunks * columns_per_chunk, fill_value=batch)

    def redo_chunk(state, chunk):
        def redo_here(state):
            def take(a):
                return a if jnp.ndim(a) == 0 else jnp.take(a, chunk, axis=-1, mode="clip")

            new = redo(jax.tree_util.tree_map(take, columns),
                       jax.tree_util.tree_map(take, state))
            return jax.tree_util.tree_map(lambda a, b: a.at[..., chunk].set(b, mode="drop"),
                                          state, new)

        return jax.lax.cond(chunk[0] < batch, redo_here, lambda state: state, state), None

    return jax.lax.scan(redo_chunk, state, index.reshape(num_chunks, columns_per_chunk))[0]


def _where_kept(kept, moved, at_rest):
    """The step's z grids per column: ``at_rest`` where ``kept`` (B,), else ``moved``."""
    return jax.tree_util.tree_map(
        lambda a, b: a if jnp.ndim(a) == 0 else jnp.where(kept[None, :], b, a), moved, at_rest)


def _interpolation(nodes_to, nodes_from):
    """Linear interpolation of columns from ``nodes_from`` to ``nodes_to`` (both (N, B), each
    column sorted), as ``jnp.interp`` computes it (constant beyond the end nodes), with the
    search for the intervals done once: returns ``values (N, B) -> values at nodes_to``."""
    size = nodes_from.shape[0]
    upper = jax.vmap(functools.partial(jnp.searchsorted, side="right"), in_axes=1,
                     out_axes=1)(nodes_from, nodes_to)
    upper = jnp.clip(upper, 1, size - 1)
    lower = upper - 1

    def at(values, index):
        return jnp.take_along_axis(values, index, axis=0)

    spacing = at(nodes_from, upper) - at(nodes_from, lower)
    offset = nodes_to - at(nodes_from, lower)
    tiny = jnp.abs(spacing) <= np.spacing(np.finfo(nodes_from.dtype).eps)
    fraction = offset / jnp.where(tiny, 1, spacing)
    below, above = nodes_to < nodes_from[:1], nodes_to > nodes_from[-1:]

    def interpolate(values):
        low = at(values, lower)
        inside = jnp.where(tiny, low, low + fraction * (at(values, upper) - low))
        return jnp.where(above, values[-1:], jnp.where(below, values[:1], inside))

    return interpolate


def _own_stations(inputs: StepInputs) -> bool:
    """Whether each column has stations of its own: φ and Δx of shape (1, B), not scalars."""
    return jnp.ndim(inputs.dx) == 2


def _column_leaves(args):
    """Which leaves of ``advance``'s (guess, (inputs, startup, column)) carry the batch axis
    (the stations too where each column has its own)."""
    _, (inputs, _, column) = args
    own = _own_stations(inputs)
    moving = not isinstance(column, Column)  # per-heap grids: all but the scalar w(−1)
    return (True, (StepInputs(True, Physics(True, True, True), own, own, own, False),
                   False, jax.tree_util.tree_map(lambda a: moving and jnp.ndim(a) > 0,
                                                 column)))


def march(physics: Physics, column: Column, phi, dx, grid: Grid, output):
    """March a batch of columns from the feed to the end wall with ``lax.scan``.

    The batch is one (N_z + 1, B) array (z first); each step is :func:`advance`.

    Args:
        physics: Λ, 1/Pe, c0, each of shape (B,).
        column: z-grid arrays (as built by ``Column.from_geometry``).
        phi: 1 − x at the num_x + 1 stations; dx: the num_x step lengths. Shapes
            (num_x + 1,) and (num_x,) for stations shared by the batch, (num_x + 1, B) and
            (num_x, B) where each column has its own (``Grid(grading="front")``).
        grid: the static configuration (scheme, safeguard, Newton iterations, start-up
            steps, tolerances, retry chunks, tridiagonal method, adjoint); see
            :class:`segjax.Grid`.
        output: ``"intensity"`` (carry one column only), ``"deposit"`` (stack v at z = −1
            and θ per step) or ``"field"`` (stack the whole column and θ per step).

    Returns:
        (first_moment, second_moment, status, stacked): the weighted sums of the deposit
        departure and of its square, shape (B,); the status; and ``None``, or
        ``(v_bottom, theta)`` of shapes (num_x, B), or ``(v, theta)`` of (num_x, N_z + 1, B).
    """
    dtype = phi.dtype
    one = jnp.asarray(1.0, dtype)
    base_theta = jnp.asarray(0.5 if grid.scheme == "crank_nicolson" else 1.0, dtype)
    batch = physics.lam.shape[0]
    physics = Physics(*(leaf[None, :] for leaf in physics))  # (1, B)
    column = column.batch_last()
    moving = grid.z_grading == "interface"
    if moving:  # how much each heap's nodes gather, from its uniform cell Péclet number
        share = need(cell_peclet(column, physics, 1.0))[None, :]

    def forward(guess, step_inputs):
        return advance(guess, step_inputs, grid)

    def residual(step_inputs, aux):
        # The residual the accepted column satisfies: θ per column, 1 where it was redone.
        # (Everything traced reaches the custom derivative as an argument, the column too.)
        inputs, _, step_column = step_inputs
        _, theta, _, *kept = aux
        if kept:  # moving nodes: the columns that stayed solved on the nodes at rest
            step_column = _where_kept(kept[0], *step_column)
        return theta_residual(inputs._replace(theta=theta[None, :]), step_column)

    if grid.adjoint == "implicit":
        folded = fold_vmap(forward, _column_leaves)

        def solve_step(guess, step_inputs):
            return implicit_solve(folded, residual, guess, step_inputs,
                                  min_batch=grid.cyclic_reduction_min_batch)
    else:
        solve_step = forward

    def step(carry: _Carry, coefficients):
        phi_now, phi_next, step_dx, startup = coefficients
        if phi_now.ndim == 1:  # stations of each column's own: (B,) → (1, B)
            phi_now, phi_next, step_dx = phi_now[None], phi_next[None], step_dx[None]
        v = carry.v
        # Newton starts from the linear extrapolation of the last two columns, kept in range.
        ratio = step_dx / carry.dx_previous
        guess = jnp.clip(v + ratio * (v - carry.v_previous), -physics.c0, 1.0 - physics.c0)
        step_theta = jnp.where(startup, one, base_theta)  # the same for the whole batch
        inputs = StepInputs(v, physics, phi_now, phi_next, step_dx, step_theta)
        if moving:  # the next station's nodes, placed from the current columns
            nodes = carry.geometry.nodes
            geometry_next = node_geometry(place_nodes(v, nodes, step_dx, share))
            step_column = (columns_between(carry.geometry, geometry_next, phi_next, step_dx),
                           columns_at_rest(carry.geometry))
            # The extrapolation (v_previous is kept at the current nodes), interpolated to
            # the new nodes.
            to_next = _interpolation(geometry_next.nodes, nodes)
            guess = to_next(guess)
        else:
            geometry_next, step_column = None, column
        v_next, (increment, theta, rejected, *kept) = solve_step(guess, (inputs, startup,
                                                                         step_column))
        if moving:
            geometry_next = _where_kept(kept[0], geometry_next, carry.geometry)
            step_column = _where_kept(kept[0], *step_column)
        fallback = rejected.astype(jnp.int32)

        column_dx = jnp.reshape(step_dx, (-1,))  # () or (1, B) → (1,) or (B,)
        w_old, w_new = column_dx * (1.0 - theta), column_dx * theta
        b_old, b_new = v[0], v_next[0]
        status = MarchStatus(
            fallback_steps=carry.status.fallback_steps + fallback,
            bound_violation=jnp.maximum(carry.status.bound_violation,
                                        bound_violation(v_next, physics.c0)),
            newton_increment=jnp.maximum(carry.status.newton_increment, increment),
            deposit_jump=jnp.maximum(carry.status.deposit_jump, jnp.abs(b_new - b_old)),
            cell_peclet=None if not moving else jnp.maximum(
                carry.status.cell_peclet, cell_peclet(step_column.next, physics, phi_next)),
        )
        new_carry = _Carry(
            v=v_next,
            # v at the new station's nodes (a column kept at rest keeps its nodes and v).
            v_previous=jnp.where(kept[0][None, :], v, to_next(v)) if moving else v,
            dx_previous=step_dx,
            first_moment=carry.first_moment + w_old * b_old + w_new * b_new,
            second_moment=carry.second_moment + w_old * b_old**2 + w_new * b_new**2,
            status=status,
            geometry=geometry_next,
        )
        if output == "intensity":
            return new_carry, None
        if output == "deposit":
            return new_carry, (b_new, theta)
        if moving:
            return new_carry, (v_next, theta, geometry_next.nodes)
        return new_carry, (v_next, theta)

    zeros = jnp.zeros((batch,), dtype)
    columns = jnp.zeros(column.inflow_volume.shape[:1] + (batch,), dtype)
    start = _Carry(
        v=columns,
        v_previous=columns,
        dx_previous=dx[0] if dx.ndim == 1 else dx[0][None],
        first_moment=zeros,
        second_moment=zeros,
        status=MarchStatus(jnp.zeros((batch,), jnp.int32), zeros, zeros, zeros,
                           zeros if moving else None),
        geometry=node_geometry(uniform_nodes(grid.num_z, batch, dtype)) if moving else None,
    )
    startup = jnp.arange(dx.shape[0]) < grid.startup_steps
    if grid.adjoint == "implicit":
        # Reverse mode keeps only each step's new column and the solver's choices (θ per
        # column), named by ``implicit_solve``, and the carry: the backward pass rebuilds the
        # step's linearisation (∂R/∂v', ∂R/∂a) from them and never reruns Newton. Measured
        # (bench_grad, B = 64): 2 column arrays per x step instead of 17 without the
        # checkpoint, grad 22 ms instead of 31 ms when the Newton solve was recomputed.
        step = jax.checkpoint(step, policy=jax.checkpoint_policies.save_only_these_names(
            *SAVED_NAMES))
    final, stacked = jax.lax.scan(step, start, (phi[:-1], phi[1:], dx, startup))
    return final.first_moment, final.second_moment, final.status, stacked
