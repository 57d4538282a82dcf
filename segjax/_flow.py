"""Velocity and shear-rate field of the bounded heap, integrated on the z grid.

Dimensionless flowing layer x ∈ [0, 1] (feed → end wall), z ∈ [−1, 0] (bed → free surface).
With k = 2.3 and A = 1 / (2 (1 − e^{−k})), the paper's exponential profile (eqs. 6–7) reads

    u(x, z) = (1 − x) U(z),   U(z) = A k e^{k z}
    w(z)    = A (e^{k z} − 1)
    h(x, z) = (1 − x) H(z),   H(z) = A k² e^{k z}      (shear rate γ̇ δ² / 2q)

so that ∂u/∂x + ∂w/∂z = 0, ∫ u dz = (1 − x)/2, w(0) = 0 and w(−1) = −1/2.

The z grid is vertex centred: nodes z_i = −1 + i Δz (i = 0 … N_z), each owning the dual cell
between the midpoints of its neighbours (half cells at z = −1 and z = 0). Discrete continuity
is exact because U is integrated exactly over each dual cell, ∫ U dz = w(top) − w(bottom),
and w is taken at the same faces: a uniform concentration is then a discrete steady state.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._validate import check_positive_int

SHEAR_DECAY = 2.3
"""k, the decay rate of the exponential velocity profile into the layer (paper: 2.3)."""

AMPLITUDE = 1.0 / (2.0 * (1.0 - np.exp(-SHEAR_DECAY)))
"""A = 1 / (2 (1 − e^{−k})), so that the depth-integrated inflow is 1/2."""


def streamwise_profile(z):
    """U(z) = A k e^{kz}; the velocity is u = (1 − x) U(z)."""
    return AMPLITUDE * SHEAR_DECAY * np.exp(SHEAR_DECAY * np.asarray(z))


def normal_velocity(z):
    """w(z) = A (e^{kz} − 1), independent of x; w(0) = 0, w(−1) = −1/2."""
    return AMPLITUDE * np.expm1(SHEAR_DECAY * np.asarray(z))


def shear_profile(z):
    """H(z) = A k² e^{kz}; the shear rate is h = (1 − x) H(z)."""
    return AMPLITUDE * SHEAR_DECAY**2 * np.exp(SHEAR_DECAY * np.asarray(z))


class ColumnGeometry(NamedTuple):
    """The x-independent part of the flow on a vertex-centred z grid (NumPy float64).

    Attributes:
        dz: node spacing Δz = 1/N_z.
        z_nodes: node positions, shape (N_z + 1,).
        inflow_volume: ∫ U dz over each dual cell, shape (N_z + 1,); the cell's streamwise
            mass flux is (1 − x) · inflow_volume · c.
        w_faces: w at the N_z interior faces (midpoints between nodes).
        shear_faces: H at the interior faces.
        shear_intervals: the mean of H over each interval [z_i, z_{i+1}], exactly
            (1/Δz) ∫ H dz = A k (e^{k z_{i+1}} − e^{k z_i}) / Δz; the fitted flux uses it, so
            that the discrete zero-flux state is the exact logit c = −Λ Pe ∫ h dz + const.
        w_bottom: w(−1) = −1/2, the outflow velocity into the bed.
    """

    dz: float
    z_nodes: np.ndarray
    inflow_volume: np.ndarray
    w_faces: np.ndarray
    shear_faces: np.ndarray
    shear_intervals: np.ndarray
    w_bottom: float


def column_geometry(num_z: int) -> ColumnGeometry:
    """Exact cell integrals of the heap flow on ``num_z`` intervals of [−1, 0]."""
    check_positive_int("num_z", num_z)
    dz = 1.0 / num_z
    z_nodes = -1.0 + dz * np.arange(num_z + 1)
    z_faces = -1.0 + dz * (np.arange(num_z) + 0.5)
    boundaries = np.concatenate([[-1.0], z_faces, [0.0]])
    w_boundaries = normal_velocity(boundaries)
    return ColumnGeometry(
        dz=dz,
        z_nodes=z_nodes,
        inflow_volume=np.diff(w_boundaries),  # ∫ A k e^{kz} dz = Δw, exactly
        w_faces=w_boundaries[1:-1],
        shear_faces=shear_profile(z_faces),
        shear_intervals=np.diff(streamwise_profile(z_nodes)) / dz,  # ∫ H dz = ΔU, exactly
        w_bottom=float(w_boundaries[0]),
    )
