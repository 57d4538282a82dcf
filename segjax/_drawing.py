"""Arrays for drawing: a solved field on the nodes its grid used, and a map's cells around its
points (public as :func:`segjax.plotting.cell_edges`)."""

from __future__ import annotations

import numpy as np


def field_mesh(solution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, z, c) of one heap's field as three arrays of shape (num_x + 1, num_z + 1), for
    ``pcolormesh(x, z, c, shading="gouraud")``: the stations x / L against the nodes z / δ —
    one set of nodes for every station, or, on a grid whose nodes move with the layer
    (``Grid(z_grading="interface")``, ``Grid.stiff()``), each station's own."""
    x, z = np.asarray(solution.x), np.asarray(solution.z)
    field = np.asarray(solution.field)
    if x.ndim != 1 or field.ndim != 2:
        raise ValueError("field_mesh draws one heap's field (solution.x of one dimension); got "
                         f"x of shape {x.shape} and field of shape {field.shape}")
    x_mesh, z_mesh = np.broadcast_arrays(x[:, None], z if z.ndim == 2 else z[None, :])
    return x_mesh, z_mesh, field


def cell_edges(values, log: bool = False) -> np.ndarray:
    """The edges of a map's cells along one axis, for ``pcolormesh(..., shading="flat")``.

    Each of the ``num`` values lies in the middle of its cell — the geometric middle
    √(e_i e_(i+1)) on a log axis, the arithmetic one otherwise — and the two outer cells are as
    wide as their neighbours (in log units on a log axis). matplotlib's own
    ``shading="auto"``/``"nearest"`` takes arithmetic middles, which on a log axis shift the
    cells off their points and can give the first cell a negative edge (it is then cut off).

    Args:
        values: the axis's values, increasing (at least two; positive where ``log``).
        log: whether the axis is drawn on a log scale.

    Returns:
        ``num + 1`` edges.

    Example:
        >>> import numpy as np
        >>> from segjax.plotting import cell_edges
        >>> tuple(round(float(e), 6) for e in cell_edges(np.array([1.0, 10.0, 100.0]), log=True))
        (0.316228, 3.162278, 31.622777, 316.227766)
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or values.size < 2 or not np.all(np.diff(values) > 0):
        raise ValueError(f"values must be at least two increasing numbers; got {values!r}")
    if log and not np.all(values > 0):
        raise ValueError(f"values on a log axis must be positive; got {values!r}")
    v = np.log(values) if log else values
    middles = 0.5 * (v[1:] + v[:-1])
    edges = np.concatenate([[2 * v[0] - middles[0]], middles, [2 * v[-1] - middles[-1]]])
    return np.exp(edges) if log else edges
