"""Tensor-product cubic splines on uniform lattices, the interpolant of the shipped tables
(the tabulated intensity, ``segjax._table``; the front stations' cluster,
``segjax._front_table``), and the logit axis they use for the feed."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


def not_a_knot_matrix(count: int) -> np.ndarray:
    """The linear map from ``count`` ≥ 4 values at uniform nodes to the ``count + 2``
    coefficients of the interpolating cubic B-spline with not-a-knot ends.

    Rows of the system: B-spline sums at the nodes, (a_{i−1} + 4 a_i + a_{i+1}) / 6 = y_i,
    and the jump of the third derivative, −a_{j−1} + 4 a_j − 6 a_{j+1} + 4 a_{j+2} − a_{j+3}
    = 0, at the second node (j = 0) and the last-but-one (j = count − 3); coefficient index
    i + 1 holds a_i, i = −1 … count.
    """
    if count < 4:
        raise ValueError(f"a not-a-knot cubic spline needs at least 4 nodes; got {count}")
    size = count + 2
    system = np.zeros((size, size))
    for i in range(count):
        system[i, i:i + 3] = (1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0)
    system[count, 0:5] = (-1.0, 4.0, -6.0, 4.0, -1.0)
    system[count + 1, size - 5:size] = (-1.0, 4.0, -6.0, 4.0, -1.0)
    return np.linalg.solve(system, np.eye(size)[:, :count])


class TensorSpline(NamedTuple):
    """A tensor-product cubic spline on a uniform lattice (a pytree of arrays).

    ``starts`` and ``steps`` give each axis' first node and spacing, ``counts`` its number of
    nodes; ``coefficients`` has ``count + 2`` entries per axis (:func:`not_a_knot_matrix`).
    """

    starts: np.ndarray | jax.Array
    steps: np.ndarray | jax.Array
    counts: tuple
    coefficients: np.ndarray | jax.Array

    @classmethod
    def interpolating(cls, axes, values) -> TensorSpline:
        """The spline through ``values`` (shape: one entry per node of each of ``axes``, which
        must be uniform)."""
        values = np.asarray(values, float)
        for axis in axes:
            spacing = np.diff(axis)
            if not np.allclose(spacing, spacing[0], rtol=1e-9, atol=0.0):
                raise ValueError("a TensorSpline's nodes must be uniform along each axis")
        coefficients = values
        for dim, axis in enumerate(axes):
            coefficients = np.moveaxis(
                np.tensordot(not_a_knot_matrix(len(axis)), coefficients, axes=(1, dim)), 0, dim)
        return cls(starts=np.asarray([axis[0] for axis in axes], float),
                   steps=np.asarray([axis[1] - axis[0] for axis in axes], float),
                   counts=tuple(len(axis) for axis in axes),
                   coefficients=coefficients)

    def __call__(self, point: jax.Array) -> jax.Array:
        """The spline's value at one point (one coordinate per axis; within the nodes'
        span, where it interpolates: beyond it, the end cells' cubics continue)."""
        scaled = (point - self.starts) / self.steps
        cell = jnp.clip(jnp.floor(scaled), 0.0, jnp.asarray(self.counts, scaled.dtype) - 2.0)
        t = scaled - jax.lax.stop_gradient(cell)
        weights = [jnp.stack([(1 - s) ** 3, 3 * s**3 - 6 * s**2 + 4,
                              -3 * s**3 + 3 * s**2 + 3 * s + 1, s**3]) / 6.0 for s in t]
        block = jax.lax.dynamic_slice(self.coefficients, cell.astype(int),
                                      (4,) * len(self.counts))
        for w in weights:
            block = jnp.tensordot(w, block, axes=(0, 0))
        return block


def logit(c0):
    """ln(c0 / (1 − c0)), the feed axis of the table."""
    return np.log(c0 / (1.0 - c0)) if isinstance(c0, np.ndarray) else jnp.log(c0 / (1.0 - c0))
