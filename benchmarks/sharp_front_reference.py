"""A reference I_d for a sharp front, (Λ, Pe) = (10, 1000), by an independent method.

At Λ·Pe = 10⁴ the small particles reach the bed within a short distance of the feed and
the deposit switches from small-rich to large-rich across a thin front: the segjax march
flags it unresolved on every preset grid but the finest, and its convergence there is of first order. This
script computes I_d by the method of lines of ``tests/test_independent.py`` written again
with an exact sparse Jacobian (so that it scales to 10⁴–10⁵ cells): cell-centred finite
volumes in z with central fluxes, which are monotone because the grid is chosen with cell
Péclet number < 2 everywhere (N ≥ 14 700 cells here), and Radau in s = −ln(1 − x). It shares
the PDE with segjax and nothing of the discretisation. Two cell counts N and 2N give a
Richardson extrapolation in z and its spread.

Then it solves the same case with segjax on its preset grids and prints their errors against
that reference.

Usage:
    python benchmarks/sharp_front_reference.py [--cells 16384] [--rtol 1e-9]
        [--out benchmarks/results/sharp_front_reference.md [--overwrite]]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sparse
from scipy.integrate import solve_ivp

SHEAR_DECAY = 2.3
AMPLITUDE = 1.0 / (2.0 * (1.0 - np.exp(-SHEAR_DECAY)))
LAM, PE, C0 = 10.0, 1000.0, 0.5


def mol_intensity(lam, pe, num_cells, *, c0=0.5, s_end=40.0, rtol=1e-9, atol=1e-12):
    """I_d, the mass defect ∫ c_b dx − c0, and the number of Radau steps."""
    dz = 1.0 / num_cells
    edges = -1.0 + dz * np.arange(num_cells + 1)
    w_edges = AMPLITUDE * np.expm1(SHEAR_DECAY * edges)
    volume = np.diff(w_edges)  # ∫ U dz over each cell = Δw: exact continuity
    w_faces = w_edges[1:-1]
    h_faces = AMPLITUDE * SHEAR_DECAY**2 * np.exp(SHEAR_DECAY * edges[1:-1])
    h_bottom = AMPLITUDE * SHEAR_DECAY**2 * np.exp(-SHEAR_DECAY)
    cell_peclet = pe * dz * np.max(np.abs(w_faces) + abs(lam) * h_faces)
    if cell_peclet >= 2.0:
        raise ValueError(f"num_cells={num_cells} gives cell Péclet {cell_peclet:.2f} >= 2; "
                         "central fluxes need < 2")
    conductance = 1.0 / (pe * dz)
    n = num_cells

    def bottom(c, phi):
        # c_b solves a c_b² + b c_b − g = 0 (zero segregation + diffusion flux at z = −1,
        # one-sided second-order ∂z c), a = 3Δz Λ Pe h_b (1 − x), b = 8 − a, g = 9c_1 − c_2.
        a = 3.0 * dz * lam * pe * phi * h_bottom
        b = 8.0 - a
        g = 9.0 * c[0] - c[1]
        root = 2.0 * g / (b + np.sqrt(b * b + 4.0 * a * g))
        return root, 1.0 / (2.0 * a * root + b)  # c_b and ∂c_b/∂g

    def parts(c, phi):
        c_face = 0.5 * (c[:-1] + c[1:])
        lam_h = lam * phi * h_faces
        flux = w_faces * c_face - lam_h * c_face * (1.0 - c_face) - conductance * (c[1:] - c[:-1])
        speed = w_faces - lam_h * (1.0 - 2.0 * c_face)
        return flux, 0.5 * speed + conductance, 0.5 * speed - conductance

    def rhs(s, y):
        c = y[:n]
        phi = np.exp(-s)
        flux, _, _ = parts(c, phi)
        c_b, _ = bottom(c, phi)
        net = np.zeros(n)
        net[:-1] += flux
        net[1:] -= flux
        net[0] -= w_edges[0] * c_b
        d = c_b - c0
        return np.concatenate([c - net / volume, [phi * d, phi * d * d]])

    def jacobian(s, y):
        c = y[:n]
        phi = np.exp(-s)
        _, d_left, d_right = parts(c, phi)
        c_b, dcb_dg = bottom(c, phi)
        # ∂net_j/∂c: net_j = F_{j+1/2} − F_{j−1/2}
        main = np.zeros(n)
        main[:-1] += d_left
        main[1:] -= d_right
        upper = d_right  # ∂net_j/∂c_{j+1}
        lower = -d_left  # ∂net_{j+1}/∂c_j
        # the outflow −w(−1) c_b in net_0, c_b(c_1, c_2)
        main[0] -= w_edges[0] * 9.0 * dcb_dg
        upper = upper.copy()  # d_right is reused by nothing else, but keep parts() pure
        upper[0] -= w_edges[0] * (-1.0) * dcb_dg
        index = np.arange(n)
        d = c_b - c0
        rows = np.concatenate([index, index[1:], index[:-1], [n, n, n + 1, n + 1]])
        cols = np.concatenate([index, index[:-1], index[1:], [0, 1, 0, 1]])
        values = np.concatenate([
            1.0 - main / volume, -lower / volume[1:], -upper / volume[:-1],
            [phi * 9.0 * dcb_dg, -phi * dcb_dg,
             2.0 * phi * d * 9.0 * dcb_dg, -2.0 * phi * d * dcb_dg]])
        return sparse.csc_matrix((values, (rows, cols)), shape=(n + 2, n + 2))

    start = np.concatenate([np.full(n, c0), [0.0, 0.0]])
    result = solve_ivp(rhs, (0.0, s_end), start, method="Radau", rtol=rtol, atol=atol,
                       jac=jacobian)
    if not result.success:
        raise RuntimeError(result.message)
    first, second = result.y[n:, -1]
    mean = c0 + first
    return (second - first**2) / (mean * (1.0 - mean)), first, result.t.size - 1
