"""Two routes through the same scheme agree to rounding.

``benchmarks/numpy_reference.py`` writes the method of ``segjax._numerics`` again in NumPy/SciPy
(a Python loop over x, ``scipy.linalg.solve_banded`` for the Newton steps, its own grid and
flow geometry). Every choice of the scheme (face flux and its numerical diffusion, the
θ-weights, start-up steps, Newton count and projection, the safeguard's test and retry, the
quadrature of I_d) must then give the same deposit and I_d to rounding: a difference
anywhere in either shows up here. One smooth point, and one stiff point (Λ·Pe = 3·10⁴) where
the safeguard redoes many steps with backward Euler, so that its path is compared as well.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import segjax

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_reference.py"
_SPEC = importlib.util.spec_from_file_location("numpy_reference", _PATH)
numpy_reference = importlib.util.module_from_spec(_SPEC)
sys.modules.setdefault("numpy_reference", numpy_reference)
_SPEC.loader.exec_module(numpy_reference)

GRID = segjax.Grid(num_x=40, num_z=16)
POINTS = [(0.83, 19.4, 0.5), (30.0, 1000.0, 0.3)]


@pytest.fixture(scope="module")
def core():
    """segjax on both points in one batch, on both output paths (deposit and I_d only)."""
    lam = np.array([p[0] for p in POINTS])
    pe = np.array([p[1] for p in POINTS])
    c0 = np.array([p[2] for p in POINTS])
    solution = segjax.solve(lam, pe, c0=c0, grid=GRID, warn=False)
    lean = segjax.intensity(lam, pe, c0=c0, grid=GRID, warn=False)
    return solution, np.asarray(lean)


@pytest.mark.parametrize("index", range(len(POINTS)))
def test_numpy_reference_equals_segjax(core, index):
    lam, pe, c0 = POINTS[index]
    solution, lean = core
    reference = numpy_reference.solve_reference_on(lam, pe, GRID, c0=c0)

    np.testing.assert_allclose(np.asarray(solution.x), reference.x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(solution.weights[index]), reference.weights,
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.asarray(solution.deposit[index]), reference.deposit,
                               rtol=0, atol=1e-10)
    np.testing.assert_allclose(lean[index], reference.intensity, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(solution.intensity[index]), reference.intensity,
                               rtol=0, atol=1e-10)
    assert int(solution.status.fallback_steps[index]) == reference.fallback_steps
    # The stiff point must exercise the safeguard, or the comparison misses its path.
    if lam * pe > 1e3:
        assert reference.fallback_steps > 0
    else:
        assert reference.fallback_steps == 0


def test_numpy_reference_conserves_mass():
    """The reference on its own: ∫ deposit dx = c0 with the θ-weights, and the large-particle
    solve (Λ → −Λ, c0 → 1 − c0) deposits 1 − c_s."""
    small = numpy_reference.solve_reference_on(0.83, 19.4, GRID, c0=0.4)
    large = numpy_reference.solve_reference_on(-0.83, 19.4, GRID, c0=0.6)
    np.testing.assert_allclose(np.sum(small.weights * small.deposit), 0.4, rtol=0, atol=1e-13)
    np.testing.assert_allclose(large.deposit, 1.0 - small.deposit, rtol=0, atol=1e-12)
