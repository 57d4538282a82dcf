"""The weighted least-squares misfit of heterogeneous observations, and its derivatives.

For observations y_i with stated standard uncertainties σ_i and model predictions m_i(θ),

    r_i(θ) = (m_i(θ) − y_i) / σ_i,        ℓ(θ) = ½ Σ_i r_i²  (= ½ χ²)

over every point of every set: deposit concentrations c(x_i, −1), intensities I_d, layer
depths δ (m), diffusion coefficients D (m²/s) and percolation lengths |S| (m). Dividing by σ_i
makes the kinds commensurable (each residual is in units of its own uncertainty), and makes ℓ
the negative log-likelihood of independent Gaussian errors, so that its curvature at the
optimum is the inverse covariance (``_identifiability``).

The parameters are θ = log of the five constants (C_S, C_δ, β_δ, C_D, β_D): the constants
stay positive, and the degeneracy (C_S, C_δ, C_D) → (a² C_S, a C_δ, a³ C_D) of the
concentrations becomes the straight line θ + t (2, 1, 0, 3, 0).

Model. Deposits and I_d come from one batched :func:`segjax.solve` over all their conditions
(Λ, Pe from :func:`segjax.dimensionless`); a deposit is interpolated linearly from the grid
stations to the measured x/L (the weights are fixed on the host, so the interpolation is linear
in the solution and costs nothing to differentiate). δ, D and |S| come from
:func:`segjax.kinematics` and need no solve.

Derivatives (``benchmarks/bench_fit.py``, ``benchmarks/results/fit.md``; default grid
96 × 48, idle 2-core CPU, ratios to one forward solve of the same batch).
Each march step is differentiated by the implicit function theorem (``Grid.adjoint``):

- forward mode, J = ∂r/∂θ by ``jax.jacfwd`` (5 tangents, one tridiagonal solve per step):
  1.9–3.3× a forward solve in wall time for B = 12–64 conditions (1.9–3.5× in CPU time; with
  the unrolled Newton derivative 9.6–11.0× CPU); J gives both the gradient Jᵀr and the
  Gauss–Newton matrix JᵀJ, so the fit uses it by default;
- reverse mode, ∇ℓ by ``jax.grad``: 1.2–2.5× a forward solve in wall time (1.6–2.9× CPU;
  unrolled 11.3–17.9× CPU); it keeps the new column and the step's discrete choices per x
  step, XLA temporaries 0.9 MB at B = 12 and 5.1 MB at B = 64 (unrolled: 75 and 388 MB).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._constants import ScalingConstants
from .._grid import Grid
from .._kinematics import dimensionless, kinematics
from .._solve import solve
from .._table import TabulatedModel, read_intensity
from ._data import ObservationSet

_KINEMATIC_KINDS = ("delta", "D", "S")


class Problem(NamedTuple):
    """The array leaves of a fit (a pytree; shapes are static, values are not).

    Solve conditions (B,): d_s, d_l (m), q (m²/s), L (m), c0. Deposit points (P_d,): the
    condition, the lower station and linear weight of the interpolation, (offset, sign)
    giving c_s (0, 1) or c_l = 1 − c_s (1, −1), and the observed x (interpolated in the model
    where each heap has stations of its own, ``Grid(grading="front")``). Intensity points
    (P_i,): the condition.
    Kinematic points (P_k,): d_s, d_l, q and the kind (0: δ, 1: D, 2: |S|). Observed values and
    uncertainties (P,) in the order deposits, intensities, kinematics.
    """

    solve_d_s: jnp.ndarray
    solve_d_l: jnp.ndarray
    solve_q: jnp.ndarray
    solve_L: jnp.ndarray
    solve_c0: jnp.ndarray
    deposit_condition: jnp.ndarray
    deposit_lower: jnp.ndarray
    deposit_weight: jnp.ndarray
    deposit_offset: jnp.ndarray
    deposit_sign: jnp.ndarray
    deposit_x: jnp.ndarray
    intensity_condition: jnp.ndarray
    kinematic_d_s: jnp.ndarray
    kinematic_d_l: jnp.ndarray
    kinematic_q: jnp.ndarray
    kinematic_kind: jnp.ndarray
    observed: jnp.ndarray
    sigma: jnp.ndarray


@dataclasses.dataclass(frozen=True)
class GridGroups:
    """The solved conditions split over grids (static, hashable: compiled into the model).

    ``grids[k]`` solves the conditions ``members[k]`` (indices into the problem's solved
    conditions, every condition in exactly one group). Deposits are interpolated in the model
    on each heap's own stations, as for ``Grid(grading="front")``.
    """

    grids: tuple
    members: tuple

    @classmethod
    def from_levels(cls, grids, levels) -> GridGroups:
        """Condition i on ``grids[levels[i]]``; grids that no condition needs are left out."""
        levels = np.asarray(levels, int)
        used = [k for k in range(len(grids)) if np.any(levels == k)]
        return cls(grids=tuple(grids[k] for k in used),
                   members=tuple(tuple(int(i) for i in np.nonzero(levels == k)[0])
                                 for k in used))

    @property
    def finest(self) -> Grid:
        return max(self.grids, key=lambda g: g.num_x * g.num_z)


def _interpolates_in_model(grid) -> bool:
    """Deposits are interpolated in the model where heaps have stations of their own (and
    there are none to place for the tabulated model)."""
    return isinstance(grid, (GridGroups, TabulatedModel)) or grid.grading == "front"


class Layout(NamedTuple):
    """Where each observation set sits in the residual vector (host-side bookkeeping)."""

    names: tuple
    kinds: tuple
    slices: tuple  # slice of the residual vector, per set


def build_problem(sets: list[ObservationSet], grid: Grid) -> tuple[Problem, Layout]:
    """Gather observation sets into one :class:`Problem` for ``grid`` (order: deposits,
    intensities, kinematics; within a kind, the order given)."""
    if not sets:
        raise ValueError("observations must hold at least one observation set; got none")
    # With grading 'front' each heap has stations of its own: the deposit is interpolated at
    # the observed x in the model (``deposit_x``); else the interpolation is fixed here.
    stations = None if _interpolates_in_model(grid) else grid.x_stations()
    solve_rows, deposit, intensity, kinematic = [], [], [], []
    observed, sigma, order = [], [], []
    for kind_group in (("deposit",), ("intensity",), _KINEMATIC_KINDS):
        for s in (s for s in sets if s.kind in kind_group):
            d_s, d_l, q, L = s.control_parameters()
            start = sum(len(v) for v in observed)
            if s.kind == "deposit":
                condition = len(solve_rows)
                solve_rows.append((d_s[0], d_l[0], q[0], L[0], s.c0))
                if stations is None:
                    lower, weight = np.zeros(len(s.x), int), np.zeros(len(s.x))
                else:
                    lower = np.clip(np.searchsorted(stations, s.x, side="right") - 1,
                                    0, stations.size - 2)
                    weight = (s.x - stations[lower]) / (stations[lower + 1] - stations[lower])
                large = s.species == "large"
                deposit += [(condition, i, w, float(large), -1.0 if large else 1.0, x)
                            for i, w, x in zip(lower, weight, s.x, strict=True)]
            elif s.kind == "intensity":
                for k in range(s.num_points):
                    intensity.append(len(solve_rows))
                    solve_rows.append((d_s[k], d_l[k], q[k], L[k], s.c0))
            else:
                code = _KINEMATIC_KINDS.index(s.kind)
                kinematic += [(d_s[k], d_l[k], q[k], code) for k in range(s.num_points)]
            observed.append(s.values)
            sigma.append(s.sigma)
            order.append((s.name, s.kind, slice(start, start + s.num_points)))

    def column(rows, index, dtype=jnp.float64):
        return jnp.asarray(np.array([r[index] for r in rows]), dtype) if rows \
            else jnp.zeros((0,), dtype)

    problem = Problem(
        *(column(solve_rows, i) for i in range(5)),
        column(deposit, 0, jnp.int32), column(deposit, 1, jnp.int32),
        *(column(deposit, i) for i in (2, 3, 4, 5)),
        jnp.asarray(np.array(intensity, int), jnp.int32),
        *(column(kinematic, i) for i in range(3)), column(kinematic, 3, jnp.int32),
        jnp.asarray(np.concatenate(observed)), jnp.asarray(np.concatenate(sigma)),
    )
    names, kinds, slices = zip(*order, strict=True)
    return problem, Layout(names, kinds, slices)


def _one_grid_solve(lam, pe, problem: Problem, grid: Grid):
    """(c_s at the deposit points, I_d and resolved per condition) on one grid."""
    solution = solve(lam, pe, c0=problem.solve_c0, grid=grid, warn=False)
    deposit = solution.deposit.astype(jnp.float64)
    rows = deposit[problem.deposit_condition]
    if grid.grading == "front":  # the stations of each heap's own
        stations = solution.x.astype(jnp.float64)[problem.deposit_condition]
        c = jax.vmap(jnp.interp)(problem.deposit_x, stations, rows)
    else:
        lower = jnp.take_along_axis(rows, problem.deposit_lower[:, None], axis=1)[:, 0]
        upper = jnp.take_along_axis(rows, problem.deposit_lower[:, None] + 1, axis=1)[:, 0]
        c = lower + problem.deposit_weight * (upper - lower)
    return c, solution.intensity.astype(jnp.float64), solution.status.resolved


def _grouped_solves(lam, pe, problem: Problem, groups: GridGroups):
    """As :func:`_one_grid_solve`, each group of conditions solved on its own grid: I_d and
    the status scattered back to the conditions, each deposit point interpolated on the
    stations of its own heap's group."""
    size = problem.solve_d_s.shape[0]
    intensity = jnp.zeros((size,), jnp.float64)
    resolved = jnp.zeros((size,), bool)
    c = jnp.zeros(problem.deposit_x.shape, jnp.float64)
    group_of = np.zeros(size, int)
    for k, members in enumerate(groups.members):
        group_of[list(members)] = k
    for k, (grid, members) in enumerate(zip(groups.grids, groups.members, strict=True)):
        index = np.asarray(members, int)
        solution = solve(lam[index], pe[index], c0=problem.solve_c0[index], grid=grid,
                         warn=False)
        intensity = intensity.at[index].set(solution.intensity.astype(jnp.float64))
        resolved = resolved.at[index].set(solution.status.resolved)
        if problem.deposit_x.shape[0]:
            local = np.zeros(size, int)  # condition → its row in this group's solution
            local[index] = np.arange(index.size)
            rows = jnp.asarray(local)[problem.deposit_condition]
            stations = jnp.broadcast_to(jnp.asarray(solution.x, jnp.float64),
                                        solution.deposit.shape)[rows]
            here = jax.vmap(jnp.interp)(problem.deposit_x, stations,
                                        solution.deposit.astype(jnp.float64)[rows])
            c = jnp.where(jnp.asarray(group_of)[problem.deposit_condition] == k, here, c)
    return c, intensity, resolved


def _tabulated(lam, pe, problem: Problem, grid: TabulatedModel):
    """As :func:`_one_grid_solve`, I_d off the table (NaN outside its domain, which counts
    as not resolved); there are no deposit points (``fit`` refuses deposit sets)."""
    value = read_intensity(lam, pe, problem.solve_c0)
    return jnp.zeros(problem.deposit_x.shape, jnp.float64), value, jnp.isfinite(value)


def _model(constants: ScalingConstants, problem: Problem, grid: Grid):
    """Model values m_i in the order of ``problem.observed``, and per solved condition
    whether the grid resolved it (``SolveStatus.resolved``)."""
    parts = []
    resolved = jnp.ones((problem.solve_d_s.shape[0],), bool)
    if problem.solve_d_s.shape[0]:
        lam, pe = dimensionless(problem.solve_d_s, problem.solve_d_l, problem.solve_q,
                                problem.solve_L, constants)
        solves = (_tabulated if isinstance(grid, TabulatedModel) else
                  _grouped_solves if isinstance(grid, GridGroups) else _one_grid_solve)
        c, intensity, resolved = solves(lam, pe, problem, grid)
        parts += [problem.deposit_offset + problem.deposit_sign * c,
                  intensity[problem.intensity_condition]]
    if problem.kinematic_d_s.shape[0]:
        S, delta, D = kinematics(problem.kinematic_d_s, problem.kinematic_d_l,
                                 problem.kinematic_q, constants)
        kind = problem.kinematic_kind
        parts.append(jnp.where(kind == 0, delta, jnp.where(kind == 1, D, S)))
    return jnp.concatenate(parts), resolved


def predictions(constants: ScalingConstants, problem: Problem, grid: Grid) -> jnp.ndarray:
    """Model values m_i for every observation, in the order of ``problem.observed``."""
    return _model(constants, problem, grid)[0]


def constants_from_log(theta) -> ScalingConstants:
    """θ = log(C_S, C_δ, β_δ, C_D, β_D) → :class:`ScalingConstants`."""
    return ScalingConstants.from_array(jnp.exp(theta))


def residuals(theta, problem: Problem, grid: Grid) -> jnp.ndarray:
    """r_i = (m_i − y_i)/σ_i at log-constants θ (shape (5,))."""
    return (predictions(constants_from_log(theta), problem, grid) - problem.observed) \
        / problem.sigma


@functools.partial(jax.jit, static_argnames=("grid",))
def residual_jacobian(theta, problem: Problem, *, grid: Grid):
    """Forward mode: (J, r, resolved): J = ∂r/∂θ over all five log-constants, shape (P, 5),
    and per solved condition whether the grid resolved it.

    The fit drops the columns of held constants on the host, so that the choice of ``fixed``
    does not change what is compiled.
    """

    def r(t):
        model, resolved = _model(constants_from_log(t), problem, grid)
        value = (model - problem.observed) / problem.sigma
        return value, (value, resolved)

    J, (value, resolved) = jax.jacfwd(r, has_aux=True)(theta)
    return J, value, resolved


@functools.partial(jax.jit, static_argnames=("grid",))
def loss_and_gradient(theta, problem: Problem, *, grid: Grid):
    """Reverse mode: (ℓ, ∂ℓ/∂θ) with ℓ = ½ Σ r², θ the five log-constants."""
    return jax.value_and_grad(loss)(theta, problem, grid)


def loss(theta, problem: Problem, grid: Grid):
    """ℓ = ½ Σ r² at log-constants θ (not jitted: it is traced inside its callers)."""
    r = residuals(theta, problem, grid)
    return 0.5 * jnp.sum(r * r)
