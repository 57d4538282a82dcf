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
solve: cyclic reduction for batches, LAPACK for single columns; neither needs pivoting
here (see :func:`cyclic_reduction`).

Layout. A batch of columns is one (N_z + 1, B) array, z first and the batch last, so that
every operation of the step, the tridiagonal solve included, is a vector operation over the
batch (on the 2-core CPU ~2.7× faster at B = 1024 than a per-column LAPACK solve mapped over
the batch).

Why CN rings and what is done about it: where a sharp front moves, modes with
Δx·(stiffness) ≫ 1 are amplified by ≈ −1 per step; with ``safeguard`` the step is redone with
backward Euler whenever the CN column leaves [0, 1] (or Newton has not converged), which
damps them, and the switch is counted in the status. Only the rejected columns are redone,
gathered in chunks (see :func:`march`); a step in which none is rejected pays nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.lax.linalg import tridiagonal_solve

from ._flow import ColumnGeometry


class Physics(NamedTuple):
    """The array leaves of a solve: Λ (signed), 1/Pe and c0.

    Scalars for one column, or shape (1, B) for a batch laid out as (N_z + 1, B)."""

    lam: jnp.ndarray
    inv_pe: jnp.ndarray
    c0: jnp.ndarray


class Column(NamedTuple):
    """The z-grid arrays of ``ColumnGeometry`` as JAX arrays of the solve's dtype (Δz stays
    a Python float, a compile-time constant: it is static with the grid).

    Shapes (N_z,) and (N_z + 1,) as built; :meth:`batch_last` gives them a trailing axis of
    length 1 so that they broadcast against (N_z, B) batches of columns."""

    dz: float
    inflow_volume: jnp.ndarray
    w_faces: jnp.ndarray
    shear_faces: jnp.ndarray
    w_bottom: jnp.ndarray

    @classmethod
    def from_geometry(cls, geometry: ColumnGeometry, dtype) -> Column:
        return cls(*(getattr(geometry, name) if name == "dz"
                     else jnp.asarray(getattr(geometry, name), dtype) for name in cls._fields))

    def batch_last(self) -> Column:
        return self._replace(inflow_volume=self.inflow_volume[:, None],
                             w_faces=self.w_faces[:, None],
                             shear_faces=self.shear_faces[:, None])


class FaceCoefficients(NamedTuple):
    """The parts of the face flux that do not depend on the state, at one station.

    Attributes:
        lam_h: Λ h_f = Λ (1 − x) H(z_f).
        conductance: (1/Pe + ε_f) / Δz, with ε_f the numerical diffusion (module docstring).
    """

    lam_h: jnp.ndarray
    conductance: jnp.ndarray


def face_coefficients(phi, physics: Physics, column: Column) -> FaceCoefficients:
    """Λ h_f and (1/Pe + ε_f)/Δz at 1 − x = ``phi`` (computed once per station)."""
    lam_h = physics.lam * (phi * column.shear_faces)
    # |a| ≤ |w| + |Λ h| for every c in [0, 1] (a = ∂(w c − Λ h c(1 − c))/∂c): with this
    # bound the flux is monotone (non-decreasing in v_left, non-increasing in v_right) for
    # all states, not only the current one, which is what makes the implicit step bounded.
    speed_bound = jnp.abs(column.w_faces) + jnp.abs(lam_h)
    diffusivity = jnp.maximum(physics.inv_pe, 0.5 * speed_bound * column.dz)  # 1/Pe + ε_f
    return FaceCoefficients(lam_h=lam_h, conductance=diffusivity / column.dz)


def face_flux(v_left, v_right, phi, physics: Physics, column: Column,
              coefficients: FaceCoefficients | None = None):
    """Interior face fluxes F_f (v form) at 1 − x = ``phi`` and their derivatives.

    ``coefficients`` (from :func:`face_coefficients` at the same ``phi``) may be passed to
    reuse them across Newton iterations. Returns ``(F, ∂F/∂v_left, ∂F/∂v_right)``, each of
    the broadcast shape of the faces: (N_z,) for one column, (N_z, B) for a batch.
    """
    if coefficients is None:
        coefficients = face_coefficients(phi, physics, column)
    lam_h, conductance = coefficients
    v_face = 0.5 * (v_left + v_right)
    slope = (1.0 - 2.0 * physics.c0) - 2.0 * v_face  # 1 − 2 c_f
    speed = column.w_faces - lam_h * slope  # a_f = ∂(w c − Λ h c(1 − c))/∂c at c_f
    mobility = physics.c0 * (1.0 - physics.c0) + v_face * (slope + v_face)  # c_f (1 − c_f)
    flux = column.w_faces * v_face - lam_h * mobility - conductance * (v_right - v_left)
    return flux, 0.5 * speed + conductance, 0.5 * speed - conductance


def divergence(v, phi, physics: Physics, column: Column,
               coefficients: FaceCoefficients | None = None):
    """Net flux out of each dual cell G_i = F_{i+1/2} − F_{i−1/2} and its tridiagonal
    Jacobian ``(lower, diagonal, upper)``, each of the shape of ``v``: (N_z + 1,) or
    (N_z + 1, B), z first."""
    flux, d_left, d_right = face_flux(v[:-1], v[1:], phi, physics, column, coefficients)
    zero = jnp.zeros_like(v[:1])
    outflow = column.w_bottom * v[:1]
    value = jnp.concatenate([flux, zero]) - jnp.concatenate([outflow, flux])
    diagonal = (jnp.concatenate([d_left, zero])
                - jnp.concatenate([zero + column.w_bottom, d_right]))
    upper = jnp.concatenate([d_right, zero])
    lower = jnp.concatenate([zero, -d_left])
    return value, (lower, diagonal, upper)


def cyclic_reduction(lower, diagonal, upper, rhs):
    """Solve tridiagonal systems by cyclic reduction, without pivoting, z first.

    All arguments have the same shape (n,) or (n, B): row i of each system reads
    lower[i] x[i−1] + diagonal[i] x[i] + upper[i] x[i+1] = rhs[i] (lower[0] and upper[n−1]
    must be 0). Each level eliminates the even rows from the odd ones,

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


RETRY_CHUNKS = 16
"""The safeguard redoes rejected columns in chunks of ⌈B / RETRY_CHUNKS⌉ (see :func:`march`)."""

CYCLIC_REDUCTION_MIN_BATCH = 16
"""Batches of at least this many columns are solved by :func:`cyclic_reduction`, smaller ones
by LAPACK's ``gtsv`` (``lax.linalg.tridiagonal_solve``), which compiles faster. On the
2-core CPU the whole batched march ran 1.6× (B = 16) to 2.7× (B = 1024) faster with the
reduction than with ``gtsv``."""


def _lapack_solve(lower, diagonal, upper, rhs):
    """``lax.linalg.tridiagonal_solve`` (LAPACK ``gtsv``) on the z-first layout."""
    if rhs.ndim == 1:
        return tridiagonal_solve(lower, diagonal, upper, rhs[:, None])[:, 0]
    return tridiagonal_solve(lower.T, diagonal.T, upper.T, rhs.T[:, :, None])[:, :, 0].T


@jax.custom_jvp
def solve_tridiagonal(lower, diagonal, upper, rhs):
    """Solve the tridiagonal systems of a column (N_z + 1,) or a batch (N_z + 1, B), z first
    (conventions of :func:`cyclic_reduction`); the method depends on B only.

    Derivatives are those of the solution, A ẋ = ḃ − Ȧ x, with the tangent system solved by
    LAPACK: reverse mode then transposes one ``gtsv`` call instead of differentiating
    through the reduction's levels (``grad`` over a batch of 64 at the default grid: 12 s to
    compile and run once, against 20 s through the levels).
    """
    if rhs.ndim == 2 and rhs.shape[1] >= CYCLIC_REDUCTION_MIN_BATCH:
        return cyclic_reduction(lower, diagonal, upper, rhs)
    return _lapack_solve(lower, diagonal, upper, rhs)


@solve_tridiagonal.defjvp
def _solve_tridiagonal_jvp(primals, tangents):
    lower, diagonal, upper, rhs = primals
    lower_dot, diagonal_dot, upper_dot, rhs_dot = tangents
    x = solve_tridiagonal(lower, diagonal, upper, rhs)
    residual_dot = rhs_dot - _tridiagonal_product(lower_dot, diagonal_dot, upper_dot, x)
    return x, _lapack_solve(lower, diagonal, upper, residual_dot)


def _tridiagonal_product(lower, diagonal, upper, x):
    """(A x)_i = lower_i x_{i−1} + diagonal_i x_i + upper_i x_{i+1}, z first."""
    zero = jnp.zeros_like(x[:1])
    return (diagonal * x + lower * jnp.concatenate([zero, x[:-1]])
            + upper * jnp.concatenate([x[1:], zero]))


def theta_step(guess, explicit, phi_next, dx, theta, physics: Physics, column: Column, iterations):
    """Solve M' v' + explicit + Δx θ G(x', v') = 0 for v' by Newton from ``guess``.

    Returns the new columns and the max-norm over z of each one's last Newton increment.
    """
    mass_next = phi_next * column.inflow_volume
    implicit = dx * theta
    coefficients = face_coefficients(phi_next, physics, column)
    v_next = guess
    for iteration in range(iterations):
        value, (lower, diagonal, upper) = divergence(v_next, phi_next, physics, column,
                                                     coefficients)
        residual = mass_next * v_next + explicit + implicit * value
        delta = solve_tridiagonal(implicit * lower, mass_next + implicit * diagonal,
                                  implicit * upper, -residual)
        v_next = v_next + delta
        if iteration < iterations - 1:
            # A bounded step's solution lies in [0, 1]: projecting intermediate iterates keeps
            # Newton from wandering off when a front jumps a cell (stiff cases). The last
            # iterate is left unprojected, because Σ_i residual_i is linear in v (interior
            # fluxes cancel), so any exact Newton update restores the column's mass balance
            # exactly; a projection would break it. Out-of-range results are left for the
            # safeguard to see.
            v_next = jnp.clip(v_next, -physics.c0, 1.0 - physics.c0)
    return v_next, jnp.max(jnp.abs(delta), axis=0)


def column_step(v, guess, physics: Physics, column: Column, phi_now, phi_next, dx, theta,
                iterations):
    """One θ-step of a column, or of a (N_z + 1, B) batch of them, from x to x'."""
    mass_now = phi_now * column.inflow_volume
    g_now, _ = divergence(v, phi_now, physics, column)
    explicit = -mass_now * v + dx * (1.0 - theta) * g_now
    return theta_step(guess, explicit, phi_next, dx, theta, physics, column, iterations)


class MarchStatus(NamedTuple):
    """Diagnostics accumulated over the march, shape (B,) each.

    Attributes:
        fallback_steps: steps redone with backward Euler by the safeguard.
        bound_violation: max over the field of the distance of c outside [0, 1].
        newton_increment: largest last Newton increment over all steps (convergence).
    """

    fallback_steps: jnp.ndarray
    bound_violation: jnp.ndarray
    newton_increment: jnp.ndarray


class _Carry(NamedTuple):
    v: jnp.ndarray  # (N_z + 1, B) current columns
    v_previous: jnp.ndarray  # (N_z + 1, B) columns one station back (for the predictor)
    dx_previous: jnp.ndarray  # () length of the previous step
    first_moment: jnp.ndarray  # (B,) Σ weight · v_bottom
    second_moment: jnp.ndarray  # (B,) Σ weight · v_bottom²
    status: MarchStatus  # (B,) each


def _bound_violation(v, c0):
    """Distance of c = c0 + v outside [0, 1], per column of a (N_z + 1, B) batch."""
    c = c0 + v
    return jnp.maximum(jnp.max(-c, axis=0), jnp.max(c - 1.0, axis=0)).clip(min=0.0)


def march(physics: Physics, column: Column, phi, dx, *, scheme, safeguard, iterations,
          startup_steps, bound_tol, newton_tol, output):
    """March a batch of columns from the feed to the end wall with ``lax.scan``.

    The batch is one (N_z + 1, B) array (z first). The safeguard's retry (backward Euler with
    2 · iterations + 2 Newton iterations) costs nothing when no column is rejected; otherwise
    the rejected columns are gathered in chunks of ⌈B / RETRY_CHUNKS⌉, and only the chunks
    that hold one are redone (a ``lax.cond`` per chunk in a ``lax.scan``: one trace).

    Args:
        physics: Λ, 1/Pe, c0, each of shape (B,).
        column: z-grid arrays (as built by ``Column.from_geometry``).
        phi: 1 − x at the num_x + 1 stations; dx: the num_x step lengths.
        scheme, safeguard, iterations, startup_steps: see :class:`segjax.Grid`.
        bound_tol, newton_tol: what the safeguard accepts from a Crank–Nicolson step.
        output: ``"intensity"`` (carry one column only), ``"deposit"`` (stack v at z = −1
            and θ per step) or ``"field"`` (stack the whole column and θ per step).

    Returns:
        (first_moment, second_moment, status, stacked): the weighted sums of the deposit
        departure and of its square, shape (B,); the status; and ``None``, or
        ``(v_bottom, theta)`` of shapes (num_x, B), or ``(v, theta)`` of (num_x, N_z + 1, B).
    """
    dtype = phi.dtype
    one = jnp.asarray(1.0, dtype)
    base_theta = jnp.asarray(0.5 if scheme == "crank_nicolson" else 1.0, dtype)
    batch = physics.lam.shape[0]
    physics = Physics(*(leaf[None, :] for leaf in physics))  # (1, B)
    column = column.batch_last()
    gather_size = -(-batch // RETRY_CHUNKS)  # columns per retry chunk
    num_chunks = -(-batch // gather_size)
    retry_iterations = 2 * iterations + 2

    def retry(v, rejected, new, phi_now, phi_next, step_dx):
        # The rejected columns' indices, in order, padded with `batch` (past the end: clipped
        # when gathered, dropped when scattered back), in chunks of gather_size; a chunk is
        # redone only if it holds a rejected column, so the cost follows their number.
        (index,) = jnp.nonzero(rejected, size=num_chunks * gather_size, fill_value=batch)

        def redo_chunk(state, chunk):
            def redo(state):
                v_next, increment, theta = state
                subset = Physics(*(jnp.take(leaf, chunk, axis=1, mode="clip")
                                   for leaf in physics))
                v_sub = jnp.take(v, chunk, axis=1, mode="clip")
                v_be, inc_be = column_step(v_sub, v_sub, subset, column, phi_now, phi_next,
                                           step_dx, one, retry_iterations)
                return (v_next.at[:, chunk].set(v_be, mode="drop"),
                        increment.at[chunk].set(inc_be, mode="drop"),
                        theta.at[chunk].set(one, mode="drop"))

            return jax.lax.cond(chunk[0] < batch, redo, lambda state: state, state), None

        return jax.lax.scan(redo_chunk, new, index.reshape(num_chunks, gather_size))[0]

    def step(carry: _Carry, coefficients):
        phi_now, phi_next, step_dx, startup = coefficients
        v = carry.v
        # Newton starts from the linear extrapolation of the last two columns, kept in range.
        ratio = step_dx / carry.dx_previous
        guess = jnp.clip(v + ratio * (v - carry.v_previous), -physics.c0, 1.0 - physics.c0)
        step_theta = jnp.where(startup, one, base_theta)  # the same for the whole batch
        v_next, increment = column_step(v, guess, physics, column, phi_now, phi_next, step_dx,
                                        step_theta, iterations)
        theta = jnp.broadcast_to(step_theta, (batch,))
        fallback = jnp.zeros((batch,), jnp.int32)
        if safeguard:
            # Crank–Nicolson steps are checked after the start-up, backward-Euler steps always
            # (a stiff step can need more Newton iterations than the fixed count).
            checked = ~startup if scheme == "crank_nicolson" else True
            rejected = checked & (
                (_bound_violation(v_next, physics.c0) > bound_tol)
                | (increment > newton_tol)
                | ~jnp.all(jnp.isfinite(v_next), axis=0)
            )
            v_next, increment, theta = jax.lax.cond(
                jnp.any(rejected), lambda new: retry(v, rejected, new, phi_now, phi_next, step_dx),
                lambda new: new, (v_next, increment, theta))
            fallback = rejected.astype(jnp.int32)

        w_old, w_new = step_dx * (1.0 - theta), step_dx * theta
        b_old, b_new = v[0], v_next[0]
        status = MarchStatus(
            fallback_steps=carry.status.fallback_steps + fallback,
            bound_violation=jnp.maximum(carry.status.bound_violation,
                                        _bound_violation(v_next, physics.c0)),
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
    columns = jnp.zeros(column.inflow_volume.shape[:1] + (batch,), dtype)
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
