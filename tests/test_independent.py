"""I_d by a second, independent method: the method of lines with a stiff ODE integrator.

The same problem (docs/model.md),

    ∂x(u c) + ∂z F = 0,   F = w c − Λ h c (1 − c) − (1/Pe) ∂z c,   c(0, z) = c0,

zero segregation + diffusion flux at z = 0, −1 and the outflow w c at z = −1, is discretised
here in a way that shares as little as possible with ``segjax._numerics``:

- z: cell-centred finite volumes (N cells, unknowns at the cell centres, not on the nodes),
  central face fluxes without added diffusion, the primitive variable c (not c − c0). The
  bottom value c_b = c(x, −1), which is the deposit, is not an unknown: it solves the
  boundary condition Λ h c_b (1 − c_b) + (1/Pe) ∂z c = 0 with the one-sided second-order
  derivative ∂z c ≈ (−8 c_b + 9 c_1 − c_2) / (3 Δz), a quadratic in c_b.
- x: no march. With s = −ln(1 − x) (so 1 − x = e^{−s} and the end wall is s → ∞) the
  semi-discrete system ∫U_j (dc_j/ds − c_j) + F_{j+1/2} − F_{j−1/2} = 0 is regular and is
  integrated by ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-10) to s = 40, where e^{−s} leaves
  < 1e-17 of the layer. The moments ∫(c_b − c0) dx = ∫(c_b − c0) e^{−s} ds and
  ∫(c_b − c0)² dx are integrated alongside, so I_d needs no x quadrature rule either.

What the two methods share is the PDE (u, w, h written again below) and its exactness in
second order; their z errors differ (other unknowns, other boundary closure), so Richardson
extrapolation in z of each must meet the same limit.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.sparse import diags, lil_matrix

import segjax

SHEAR_DECAY = 2.3
AMPLITUDE = 1.0 / (2.0 * (1.0 - np.exp(-SHEAR_DECAY)))
POINTS = [(0.83, 19.4), (0.3, 5.0)]


def mol_intensity(lam, pe, *, c0=0.5, num_cells=100, s_end=40.0, rtol=1e-10, atol=1e-12):
    """I_d and the mass defect ∫c_b dx − c0 by the method of lines (see the module docstring).

    Args:
        lam: Λ > 0 (small particles); pe: Pe > 0; c0: feed concentration.
        num_cells: z cells of width Δz = 1/num_cells.
    """
    dz = 1.0 / num_cells
    edges = -1.0 + dz * np.arange(num_cells + 1)
    w_edges = AMPLITUDE * np.expm1(SHEAR_DECAY * edges)  # w = A (e^{kz} − 1)
    volume = np.diff(w_edges)  # ∫ U dz = Δw over each cell: exact continuity
    w_faces = w_edges[1:-1]
    shear_faces = AMPLITUDE * SHEAR_DECAY**2 * np.exp(SHEAR_DECAY * edges[1:-1])
    shear_bottom = AMPLITUDE * SHEAR_DECAY**2 * np.exp(-SHEAR_DECAY)
    # Central fluxes need a cell Péclet number below 2 to be monotone.
    assert pe * dz * np.max(np.abs(w_faces) + lam * shear_faces) < 2.0

    def bottom_value(c, phi):
        # 3Δz Λ Pe h_b c_b² + (8 − 3Δz Λ Pe h_b) c_b − (9 c_1 − c_2) = 0, root in [0, 1],
        # written without cancellation as Λ → 0.
        a = 3.0 * dz * lam * pe * phi * shear_bottom
        b = 8.0 - a
        g = 9.0 * c[0] - c[1]
        return 2.0 * g / (b + np.sqrt(b * b + 4.0 * a * g))

    def rhs(s, y):
        c = y[:num_cells]
        phi = np.exp(-s)  # 1 − x
        c_face = 0.5 * (c[:-1] + c[1:])
        flux = (w_faces * c_face - lam * phi * shear_faces * c_face * (1.0 - c_face)
                - (c[1:] - c[:-1]) / (pe * dz))
        c_bottom = bottom_value(c, phi)
        net = np.zeros(num_cells)
        net[:-1] += flux
        net[1:] -= flux
        net[0] -= w_edges[0] * c_bottom  # outflow into the bed; the top face carries none
        departure = c_bottom - c0
        return np.concatenate([c - net / volume, [phi * departure, phi * departure**2]])

    # Jacobian pattern for the finite-difference Jacobian: tridiagonal in the cells (c_b
    # depends on c_1 and c_2 only), the two moments on c_1 and c_2.
    sparsity = lil_matrix((num_cells + 2, num_cells + 2))
    sparsity[:num_cells, :num_cells] = diags([1.0, 1.0, 1.0], [-1, 0, 1],
                                             shape=(num_cells, num_cells))
    sparsity[num_cells:, :2] = 1.0
    start = np.concatenate([np.full(num_cells, c0), [0.0, 0.0]])
    result = solve_ivp(rhs, (0.0, s_end), start, method="Radau", rtol=rtol, atol=atol,
                       jac_sparsity=sparsity.tocsc())
    assert result.success, result.message
    first, second = result.y[num_cells:, -1]
    mean = c0 + first
    return (second - first**2) / (mean * (1.0 - mean)), first


def mol_extrapolated(lam, pe, num_cells):
    """MOL I_d on N and 2N cells, Richardson-extrapolated in z (second order), and the
    successive differences for an order check."""
    coarse, defect_coarse = mol_intensity(lam, pe, num_cells=num_cells)
    fine, defect_fine = mol_intensity(lam, pe, num_cells=2 * num_cells)
    # A conservative discretisation deposits all that is fed in (up to the ODE tolerance).
    np.testing.assert_allclose([defect_coarse, defect_fine], 0.0, atol=1e-9)
    return fine + (fine - coarse) / 3.0, coarse, fine


def test_method_of_lines_agrees_fast():
    """Default run: MOL on 50 and 100 cells (extrapolated: error ~1e-7) against segjax on a
    moderate grid whose own error is ~3e-5; a wrong flux, boundary condition, velocity
    profile or quadrature moves I_d by far more than the 1e-4 allowed."""
    grid = segjax.Grid(num_x=512, num_z=192)
    lam = np.array([p[0] for p in POINTS])
    pe = np.array([p[1] for p in POINTS])
    core = np.asarray(segjax.intensity(lam, pe, grid=grid, warn=False))
    mol = np.array([mol_extrapolated(*p, num_cells=50)[0] for p in POINTS])
    np.testing.assert_allclose(core, mol, rtol=0, atol=1e-4)


@pytest.mark.slow
def test_method_of_lines_agrees_accurate():
    """MOL on 200 and 400 cells against segjax on ``Grid.accurate()``: ≤ 1e-4 as asked, and
    the stronger statement that both converge, at second order, to the same limit: the
    Richardson extrapolations (MOL in z; segjax in x and z together, against the half grid)
    agree to 1e-7, far below either method's own error on these grids."""
    grid = segjax.Grid.accurate()
    lam = np.array([p[0] for p in POINTS])
    pe = np.array([p[1] for p in POINTS])
    fine = np.asarray(segjax.intensity(lam, pe, grid=grid, warn=False))
    half = np.asarray(segjax.intensity(lam, pe, grid=grid.coarsened(), warn=False))
    core_limit = fine + (fine - half) / 3.0

    results = [mol_extrapolated(*p, num_cells=200) for p in POINTS]
    mol_limit = np.array([r[0] for r in results])
    for (_, coarse, finer), (p_lam, p_pe) in zip(results, POINTS, strict=True):
        # The MOL itself is second order in z: its error falls fourfold from 100 to 200 cells.
        middle, _ = mol_intensity(p_lam, p_pe, num_cells=100)
        np.testing.assert_allclose((middle - coarse) / (coarse - finer), 4.0, rtol=0.05)

    np.testing.assert_allclose(fine, mol_limit, rtol=0, atol=1e-4)
    np.testing.assert_allclose(core_limit, mol_limit, rtol=0, atol=1e-7)
