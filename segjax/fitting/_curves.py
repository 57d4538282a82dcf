"""Model values and their ±1σ at any points, through the fit's own compiled Jacobian.

A report draws the model on dense curves (101 points along a deposit, 41 along a sweep). Built
as a problem of its own, those points would compile the model a second time (shapes are
static). Instead they are packed into problems of exactly the fit's shapes — the same number
of solved conditions, deposit, intensity and kinematic points — and evaluated by the
``residual_jacobian`` program the fit compiled: observed = 0 and σ = 1 make r = m and
J = ∂m/∂θ. Slots a chunk does not use keep the fit's own (valid) entries and are ignored.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._identifiability import delta_method
from ._loss import Problem, build_problem, residual_jacobian

_SOLVE = ("solve_d_s", "solve_d_l", "solve_q", "solve_L", "solve_c0")
_DEPOSIT = ("deposit_lower", "deposit_weight", "deposit_offset", "deposit_sign", "deposit_x")
_KINEMATIC = ("kinematic_d_s", "kinematic_d_l", "kinematic_q", "kinematic_kind")


def _sizes(problem: Problem):
    return (problem.solve_d_s.shape[0], problem.deposit_condition.shape[0],
            problem.intensity_condition.shape[0], problem.kinematic_d_s.shape[0])


def _chunks(dense: Problem, shape: Problem):
    """Split the points of ``dense`` into ``(deposit, intensity, kinematic)`` index lists, one
    triple per chunk, each fitting the slots of ``shape``; None if some point cannot fit."""
    solves, deposits, intensities, kinematics = _sizes(shape)
    _, n_dep, n_int, n_kin = _sizes(dense)
    condition = np.asarray(dense.deposit_condition)
    chunks, d, i, k = [], 0, 0, 0
    while d < n_dep or i < n_int or k < n_kin:
        used, dep = set(), []
        while d < n_dep and len(dep) < deposits:
            if condition[d] not in used and len(used) == solves:
                break
            used.add(condition[d])
            dep.append(d)
            d += 1
        take = min(n_int - i, intensities, solves - len(used))
        chunk = (dep, list(range(i, i + take)), list(range(k, k + min(n_kin - k, kinematics))))
        i, k = i + take, k + len(chunk[2])
        if not any(chunk):
            return None
        chunks.append(chunk)
    return chunks


def _pack(dense: Problem, base: dict, chunk, solves):
    """A problem of the shapes of ``base`` holding the points ``chunk`` of ``dense``."""
    dep, intensity, kinematic = chunk
    fields = {name: np.array(value) for name, value in base.items()}
    dense_np = {name: np.asarray(getattr(dense, name)) for name in Problem._fields}
    slot_of = {}
    for j, d in enumerate(dep):
        c = int(dense_np["deposit_condition"][d])
        slot = slot_of.setdefault(c, len(slot_of))
        for name in _SOLVE:
            fields[name][slot] = dense_np[name][c]
        fields["deposit_condition"][j] = slot
        for name in _DEPOSIT:
            fields[name][j] = dense_np[name][d]
    for j, p in enumerate(intensity):
        slot = len(slot_of) + j
        assert slot < solves
        for name in _SOLVE:
            fields[name][slot] = dense_np[name][dense_np["intensity_condition"][p]]
        fields["intensity_condition"][j] = slot
    for j, p in enumerate(kinematic):
        for name in _KINEMATIC:
            fields[name][j] = dense_np[name][p]
    return Problem(**{name: jnp.asarray(value) for name, value in fields.items()})


def model_with_uncertainty(result, sets, templates):
    """Model values and delta-method standard deviations at the points of ``templates``
    (observation sets whose values are ignored), in the order of ``build_problem``.

    Returns ``(value, std, layout)``; the fit's compiled Jacobian is reused whenever the
    points can be packed into its shapes (always, when the templates are of the kinds of the
    fitted ``sets``), else the model is compiled for the templates' shapes.
    """
    grid = result.grid
    shape, _ = build_problem(sets, grid)
    dense, layout = build_problem(templates, grid)
    chunks = _chunks(dense, shape)
    theta = jnp.asarray(result.theta)
    base = shape._replace(observed=jnp.zeros_like(shape.observed),
                          sigma=jnp.ones_like(shape.sigma))._asdict()
    if chunks is None:
        blank = dense._replace(observed=jnp.zeros_like(dense.observed),
                               sigma=jnp.ones_like(dense.sigma))
        jacobian, value, _ = (np.asarray(a) for a in residual_jacobian(theta, blank, grid=grid))
    else:
        solves, deposits, intensities, _ = _sizes(shape)
        _, n_dep, n_int, _ = _sizes(dense)
        value = np.zeros(dense.observed.shape[0])
        jacobian = np.zeros((value.size, theta.size))
        for chunk in chunks:
            J, r, _ = residual_jacobian(theta, _pack(dense, base, chunk, solves), grid=grid)
            J, r = np.asarray(J), np.asarray(r)
            dep, intensity, kinematic = (np.asarray(part, int) for part in chunk)
            rows = (np.arange(dep.size), deposits + np.arange(intensity.size),
                    deposits + intensities + np.arange(kinematic.size))
            targets = (dep, n_dep + intensity, n_dep + n_int + kinematic)
            for row, target in zip(rows, targets, strict=True):
                value[target] = r[row]
                jacobian[target] = J[row]
    std = delta_method(jacobian[:, list(result.free)], result.identifiability)
    return value, std, layout
