"""Exact derivatives of a step that is solved iteratively: the implicit function theorem.

A step defines its new column v' implicitly, R(v'; a) = 0, where a are the step's inputs
(the previous column, Λ, 1/Pe, c0, …; for a multi-stage step, the earlier stages too).
Differentiating the identity R(v'(a); a) = 0 in a direction ȧ gives

    ∂R/∂v' · v̇' + ∂R/∂a · ȧ = 0   ⇒   v̇' = −(∂R/∂v')⁻¹ (∂R/∂a · ȧ),

one linear solve with the Jacobian ∂R/∂v' at the solution, which for a column is the
tridiagonal matrix Newton already builds. ∂R/∂a · ȧ is the forward-mode derivative of the
residual in its inputs at fixed v' (``jax.jvp``), so any residual the step solves — another
flux, another scheme, each stage of a multi-stage scheme — gets its exact derivative from
this module unchanged. The rule is a ``jax.custom_jvp``: it is linear in ȧ, so JAX
transposes it for reverse mode (the cotangent solve is the transposed tridiagonal solve), and
``jvp``, ``jacfwd``, ``grad`` and ``vmap`` of them all follow.

What this buys, and what it means:

- The derivative is that of the converged discrete solution, independent of the Newton
  iteration count, the predictor and the projections. It differs from the derivative of
  the unrolled iterations by about the Newton residual (≲ 1e-12 relative on resolved cases).
- The forward solver is never differentiated. Its safeguard (``lax.cond`` retries) leaves no
  residuals for reverse mode, and a derivative costs one tridiagonal solve per step instead
  of one per Newton iteration.
- Discrete choices the solver made (here θ per column after a backward-Euler retry) are
  returned by it as ``aux`` and define which residual the solution satisfies; they are held
  fixed (piecewise constant, derivative zero), as for any branch of a piecewise function.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.ad_checkpoint import checkpoint_name
from jax.custom_derivatives import SymbolicZero

from .tridiagonal import solve_direct

ROOT_NAME = "segjax_implicit_root"
AUX_NAME = "segjax_implicit_aux"
SAVED_NAMES = (ROOT_NAME, AUX_NAME)
"""Checkpoint names of what :func:`implicit_solve`'s derivative needs of the forward solve."""


def _zero_tangent(x):
    dtype = jnp.result_type(x)
    if jnp.issubdtype(dtype, jnp.inexact):
        return jnp.zeros_like(x)
    return np.zeros(np.shape(x), dtype=jax.dtypes.float0)


def implicit_solve(solve, residual, guess, inputs, *, min_batch):
    """Solve for the root of a column residual; derivatives by the implicit function theorem.

    Args:
        solve: ``(guess, inputs) -> (v, aux)``, any forward solver (Newton, safeguard,
            retries); it is only evaluated, never differentiated.
        residual: ``(inputs, aux) -> (v -> (R(v), (lower, diagonal, upper)))``, the residual
            the solution satisfies and its tridiagonal Jacobian in v (as Newton builds it);
            differentiable in ``inputs``.
        guess: the first iterate; it does not change the derivative.
        inputs: a pytree of arrays, the differentiable inputs of the step.
        min_batch: the batch size from which the tangent solve uses cyclic reduction.

    Returns:
        ``(v, aux)`` as from ``solve``; v carries the implicit derivative, aux a zero one.
    """

    @jax.custom_jvp
    def root(guess, inputs):
        return solve(guess, inputs)

    def root_jvp(primals, tangents):
        guess, inputs = primals
        _, inputs_dot = tangents
        # The root through ``root`` itself, not ``solve``: differentiated once more (forward
        # mode), this rule is applied again, so second derivatives are those of the
        # converged solution too, never of the solver's iterations.
        v, aux = root(guess, inputs)
        # Named, so that a ``jax.checkpoint`` around the caller can keep the solution and the
        # solver's choices (policy ``save_only_these_names(*SAVED_NAMES)``): the backward
        # pass then rebuilds the linearisation from them and never reruns the solver.
        v = checkpoint_name(v, ROOT_NAME)
        aux = jax.tree_util.tree_map(lambda leaf: checkpoint_name(leaf, AUX_NAME), aux)
        aux_dot = jax.tree_util.tree_map(_zero_tangent, aux)
        leaves, tree = jax.tree_util.tree_flatten(inputs)
        leaves_dot = jax.tree_util.tree_leaves(
            inputs_dot, is_leaf=lambda t: isinstance(t, SymbolicZero))
        live = [i for i, t in enumerate(leaves_dot) if not isinstance(t, SymbolicZero)]
        if not live:
            return (v, aux), (jnp.zeros_like(v), aux_dot)

        def residual_of_live(*values):
            merged = list(leaves)
            for i, value in zip(live, values, strict=True):
                merged[i] = value
            return residual(jax.tree_util.tree_unflatten(tree, merged), aux)(v)

        # One evaluation gives ∂R/∂a · ȧ and, as its primal output, ∂R/∂v' at the solution.
        (_, (lower, diagonal, upper)), (residual_dot, _) = jax.jvp(
            residual_of_live, [leaves[i] for i in live], [leaves_dot[i] for i in live])
        v_dot = solve_direct(lower, diagonal, upper, -residual_dot, min_batch)
        return (v, aux), (v_dot, aux_dot)

    root.defjvp(root_jvp, symbolic_zeros=True)
    return root(guess, inputs)
