"""The residual that one x step solves, and its Jacobian in the new column.

With m = M(x) v, M = (1 − x) ∫U (exact cell integrals), the θ-step from x to x' solves

    R(v'; v, p) = M' v' − M v + Δx [θ G(x', v') + (1 − θ) G(x, v)] = 0,

G = F_up − F_down per cell (``flux.divergence``), p = (Λ, 1/Pe, c0); θ = 1/2 is
Crank–Nicolson, θ = 1 backward Euler. ∂R/∂v' = M' + Δx θ ∂G/∂v' is tridiagonal. Summed over
cells R says that the deposit flux −w(−1) v_0 = v_0/2 is integrated by the rule with weights
Δx(1 − θ), Δx θ on the two stations: ∫ deposit dx = c0 holds to rounding with those weights
(the trapezoid rule for CN). At the end wall M' = 0 and the step is a steady 1D solve,
regular since h = 0 there.

The residual is all that the Newton solver (``newton``) and the implicit derivative
(``adjoint``) need to know of a step: a different flux or scheme changes this module only.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .column import Column, Physics
from .flux import divergence, face_coefficients


class StepInputs(NamedTuple):
    """What the residual of a θ-step depends on, besides the new column v'.

    Attributes:
        v: the columns at x, (N_z + 1,) or (N_z + 1, B).
        physics: Λ, 1/Pe, c0 (scalars, or (1, B) for a batch).
        phi_now, phi_next: 1 − x and 1 − x' (scalars).
        dx: the step length x' − x (scalar).
        theta: θ, a scalar or one per column, shape (1, B).
    """

    v: jnp.ndarray
    physics: Physics
    phi_now: jnp.ndarray
    phi_next: jnp.ndarray
    dx: jnp.ndarray
    theta: jnp.ndarray


def theta_residual(inputs: StepInputs, column):
    """The step's residual as a function of v': ``residual(v') -> (R, (lower, diagonal,
    upper))``, with ∂R/∂v' as three arrays of the shape of v' (conventions of
    ``tridiagonal``). The parts that do not depend on v' are computed once, here.

    ``column``: the z grid (a :class:`Column`), or on moving nodes the two stations' grids
    (a ``moving_nodes.ColumnPair``, with the relative face velocity of the step)."""
    v, physics, phi_now, phi_next, dx, theta = inputs
    now, after = (column, column) if isinstance(column, Column) else column
    mass_now = phi_now * now.inflow_volume
    g_now, _ = divergence(v, phi_now, physics, now)
    explicit = -mass_now * v + dx * (1.0 - theta) * g_now
    mass_next = phi_next * after.inflow_volume
    implicit = dx * theta
    coefficients = face_coefficients(phi_next, physics, after)

    def residual(v_next):
        value, (lower, diagonal, upper) = divergence(v_next, phi_next, physics, after,
                                                     coefficients)
        return (mass_next * v_next + explicit + implicit * value,
                (implicit * lower, mass_next + implicit * diagonal, implicit * upper))

    return residual
