"""Arrays for drawing a solved field: one place for the shapes a grid gives its nodes."""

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
