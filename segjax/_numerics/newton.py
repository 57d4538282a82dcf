"""Newton's method for a column residual with a tridiagonal Jacobian, fixed iteration count.

A fixed count (no while loop) keeps every transformation available, reverse mode included;
the last increment is returned so that the caller can judge convergence. ``rolled=True`` runs
the iterations in a ``lax.fori_loop`` (one copy of the step in the compiled program instead
of one per iteration: less to compile); meant for a solve that is not differentiated through
its iterations (the implicit adjoint), although it stays differentiable.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .tridiagonal import solve_tridiagonal


def newton(residual, guess, *, iterations, low, high, min_batch, rolled=False):
    """Solve residual(v) = 0 from ``guess`` by ``iterations`` Newton steps.

    Args:
        residual: ``v -> (R(v), (lower, diagonal, upper))`` with ∂R/∂v tridiagonal.
        guess: the first iterate, (N_z + 1,) or (N_z + 1, B).
        iterations: number of Newton steps (static).
        low, high: the range every intermediate iterate is projected into.
        min_batch: the batch size from which the tridiagonal solve uses cyclic reduction.
        rolled: iterate in a ``lax.fori_loop`` instead of unrolled Python.

    Returns:
        The last iterate and the max-norm over z of each column's last increment.
    """
    if rolled:
        def body(iteration, state):
            v, _ = state
            value, (lower, diagonal, upper) = residual(v)
            delta = solve_tridiagonal(lower, diagonal, upper, -value, min_batch)
            v = v + delta
            # The projection of intermediate iterates, as below.
            v = jnp.where(iteration < iterations - 1, jnp.clip(v, low, high), v)
            return v, delta

        v, delta = jax.lax.fori_loop(0, iterations, body, (guess, jnp.zeros_like(guess)))
        return v, jnp.max(jnp.abs(delta), axis=0)
    v = guess
    for iteration in range(iterations):
        value, (lower, diagonal, upper) = residual(v)
        delta = solve_tridiagonal(lower, diagonal, upper, -value, min_batch)
        v = v + delta
        if iteration < iterations - 1:
            # A bounded step's solution lies in [0, 1]: projecting intermediate iterates keeps
            # Newton from wandering off when a front jumps a cell (stiff cases). The last
            # iterate is left unprojected, because Σ_i residual_i is linear in v (interior
            # fluxes cancel), so any exact Newton update restores the column's mass balance
            # exactly; a projection would break it. Out-of-range results are left for the
            # safeguard to see.
            v = jnp.clip(v, low, high)
    return v, jnp.max(jnp.abs(delta), axis=0)
