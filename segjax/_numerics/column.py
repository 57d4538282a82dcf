"""The data a march step works on: the physical leaves (Λ, 1/Pe, c0) and the z-grid arrays.

Both are pytrees: :class:`Physics` is all array leaves (a sweep over Λ or Pe never
recompiles); :class:`Column` keeps Δz as a static field (a compile-time constant of the grid)
and the z arrays as leaves.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._flow import ColumnGeometry


class Physics(NamedTuple):
    """The array leaves of a solve: Λ (signed), 1/Pe and c0.

    Scalars for one column, or shape (1, B) for a batch laid out as (N_z + 1, B)."""

    lam: jnp.ndarray
    inv_pe: jnp.ndarray
    c0: jnp.ndarray


@dataclasses.dataclass(frozen=True)
class Column:
    """The z-grid arrays of ``ColumnGeometry`` as JAX arrays of the solve's dtype.

    Shapes (N_z + 1,) for ``inflow_volume`` and (N_z,) for the faces as built;
    :meth:`batch_last` gives them a trailing axis of length 1 so that they broadcast against
    (N_z, B) batches of columns.

    Attributes:
        dz: node spacing Δz = 1/N_z (static: a Python float).
        inflow_volume: ∫ U dz over each dual cell.
        w_faces: w at the interior faces.
        shear_faces: H at the interior faces.
        shear_intervals: the mean of H over each interval (for the fitted flux).
        w_bottom: w(−1) = −1/2, the outflow velocity into the bed.
    """

    dz: float
    inflow_volume: jnp.ndarray
    w_faces: jnp.ndarray
    shear_faces: jnp.ndarray
    shear_intervals: jnp.ndarray
    w_bottom: jnp.ndarray

    @classmethod
    def from_geometry(cls, geometry: ColumnGeometry, dtype) -> Column:
        arrays = {field.name: jnp.asarray(getattr(geometry, field.name), dtype)
                  for field in dataclasses.fields(cls) if field.name != "dz"}
        return cls(dz=float(geometry.dz), **arrays)

    def batch_last(self) -> Column:
        return dataclasses.replace(self, inflow_volume=self.inflow_volume[:, None],
                                   w_faces=self.w_faces[:, None],
                                   shear_faces=self.shear_faces[:, None],
                                   shear_intervals=self.shear_intervals[:, None])


jax.tree_util.register_dataclass(
    Column, data_fields=["inflow_volume", "w_faces", "shear_faces", "shear_intervals",
                         "w_bottom"],
    meta_fields=["dz"])
