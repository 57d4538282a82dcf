"""Direct tridiagonal solves on the z-first layout: cyclic reduction for batches, LAPACK
``gtsv`` for single columns and small batches, and the derivative of the solution.

Row i of each system reads lower[i] x[i−1] + diagonal[i] x[i] + upper[i] x[i+1] = rhs[i]
(lower[0] and upper[n−1] are 0); every array has the shape (n,) or (n, B), z first.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.lax.linalg import tridiagonal_solve


def cyclic_reduction(lower, diagonal, upper, rhs):
    """Solve tridiagonal systems by cyclic reduction, without pivoting, z first.

    Each level eliminates the even rows from the odd ones,

        α = −a_o / b_{o−1},  γ = −c_o / b_{o+1},
        a' = α a_{o−1},  b' = b_o + α c_{o−1} + γ a_{o+1},  c' = γ c_{o+1},
        d' = d_o + α d_{o−1} + γ d_{o+1},

    which halves the system; the even unknowns follow from the odd ones on the way back,
    x_e = (d_e − a_e x_{e−1} − c_e x_{e+1}) / b_e. A system of even size gets one identity row.
    That is ⌈log₂ n⌉ levels of whole-array operations (vectorised over the batch and over z)
    instead of the 2 n sequential row operations of the Thomas algorithm (on the 2-core CPU,
    n = 49, B = 1024: 118 µs against 181 µs for a Thomas sweep in ``lax.scan``).

    No pivoting is needed for the march's matrices M' + Δx θ J: the monotone face flux gives
    ∂F/∂v_left ≥ 0 ≥ ∂F/∂v_right, so J has a non-negative diagonal, non-positive
    off-diagonals and non-negative column sums (interior fluxes cancel, the outflow adds
    |w(−1)| = 1/2 to the first): a non-singular M-matrix once M' ≥ 0 is added. Each level's
    reduced system is a Schur complement of it, hence again an M-matrix, so every divisor
    b_e is positive and the reduction is stable.
    """
    n = diagonal.shape[0]
    if n == 1:
        return rhs / diagonal
    if n % 2 == 0:
        zero = jnp.zeros_like(diagonal[:1])
        lower, upper, rhs = (jnp.concatenate([part, zero]) for part in (lower, upper, rhs))
        diagonal = jnp.concatenate([diagonal, zero + 1.0])
    a_e, b_e, c_e, d_e = lower[0::2], diagonal[0::2], upper[0::2], rhs[0::2]
    a_o, b_o, c_o, d_o = lower[1::2], diagonal[1::2], upper[1::2], rhs[1::2]
    alpha = -a_o / b_e[:-1]
    gamma = -c_o / b_e[1:]
    x_o = cyclic_reduction(alpha * a_e[:-1], b_o + alpha * c_e[:-1] + gamma * a_e[1:],
                            gamma * c_e[1:], d_o + alpha * d_e[:-1] + gamma * d_e[1:])
    zero = jnp.zeros_like(x_o[:1])
    x_padded = jnp.concatenate([zero, x_o, zero])
    x_e = (d_e - a_e * x_padded[:-1] - c_e * x_padded[1:]) / b_e
    half = x_o.shape[0]
    interleaved = jnp.stack([x_e[:half], x_o], axis=1).reshape((2 * half,) + x_o.shape[1:])
    return jnp.concatenate([interleaved, x_e[half:]])[:n]


def lapack_solve(lower, diagonal, upper, rhs):
    """``lax.linalg.tridiagonal_solve`` (LAPACK ``gtsv``) on the z-first layout."""
    if rhs.ndim == 1:
        return tridiagonal_solve(lower, diagonal, upper, rhs[:, None])[:, 0]
    return tridiagonal_solve(lower.T, diagonal.T, upper.T, rhs.T[:, :, None])[:, :, 0].T


def solve_direct(lower, diagonal, upper, rhs, min_batch):
    """Cyclic reduction for batches (N_z + 1, B) with B ≥ ``min_batch``, LAPACK otherwise
    (``Grid.cyclic_reduction_min_batch``); differentiated through its arithmetic."""
    if rhs.ndim == 2 and rhs.shape[1] >= min_batch:
        return cyclic_reduction(lower, diagonal, upper, rhs)
    return lapack_solve(lower, diagonal, upper, rhs)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def solve_tridiagonal(lower, diagonal, upper, rhs, min_batch):
    """Solve the tridiagonal systems of a column (N_z + 1,) or a batch (N_z + 1, B), z first,
    by :func:`solve_direct`; the method depends on B only.

    Derivatives are those of the solution, A ẋ = ḃ − Ȧ x, with the tangent system solved by
    LAPACK: reverse mode then transposes one ``gtsv`` call instead of differentiating
    through the reduction's levels (``grad`` over a batch of 64 at the default grid: 12 s to
    compile and run once, against 20 s through the levels).
    """
    return solve_direct(lower, diagonal, upper, rhs, min_batch)


@solve_tridiagonal.defjvp
def _solve_tridiagonal_jvp(min_batch, primals, tangents):
    lower, diagonal, upper, rhs = primals
    lower_dot, diagonal_dot, upper_dot, rhs_dot = tangents
    x = solve_tridiagonal(lower, diagonal, upper, rhs, min_batch)
    residual_dot = rhs_dot - tridiagonal_product(lower_dot, diagonal_dot, upper_dot, x)
    return x, lapack_solve(lower, diagonal, upper, residual_dot)


def tridiagonal_product(lower, diagonal, upper, x):
    """(A x)_i = lower_i x_{i−1} + diagonal_i x_i + upper_i x_{i+1}, z first."""
    zero = jnp.zeros_like(x[:1])
    return (diagonal * x + lower * jnp.concatenate([zero, x[:-1]])
            + upper * jnp.concatenate([x[1:], zero]))
