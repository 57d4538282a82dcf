"""The tabulated intensity: the spline is the tensor product of not-a-knot cubic splines, the
shipped table agrees with fresh solves and with the converged references of the plane, its
derivatives are those of the converged solution, and its domain is checked."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

import segjax
from segjax._table import FEED_DOMAIN, LAM_DOMAIN, PE_DOMAIN, TensorSpline, _read, intensity_table

REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "results"


def _lattice():
    return [np.linspace(-1.0, 2.0, 9), np.linspace(0.0, 1.0, 7), np.linspace(0.1, 0.9, 5)]


def _points(axes, count, seed):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(axis[0], axis[-1], count) for axis in axes], axis=-1)


def test_spline_reproduces_cubics_and_passes_through_the_nodes():
    """A not-a-knot cubic spline is exact for cubic polynomials (in each variable) and
    interpolates; its gradient is the polynomial's."""
    axes = _lattice()

    def cubic(p):
        u, v, w = p[..., 0], p[..., 1], p[..., 2]
        return u**3 - 2 * u * v**2 + w**3 * v + 0.5 * u**2 * w - 1.0

    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    spline = TensorSpline.interpolating(axes, cubic(nodes))
    points = _points(axes, 64, seed=0)
    np.testing.assert_allclose(jax.vmap(spline)(jnp.asarray(points)), cubic(points), atol=1e-12)
    gradient = jax.vmap(jax.grad(spline))(jnp.asarray(points))
    u, v, w = points.T
    exact = np.stack([3 * u**2 - 2 * v**2 + u * w, -4 * u * v + w**3,
                      3 * w**2 * v + 0.5 * u**2], axis=-1)
    np.testing.assert_allclose(gradient, exact, atol=1e-11)
    values = np.random.default_rng(1).normal(size=nodes.shape[:-1])
    rough = TensorSpline.interpolating(axes, values)
    np.testing.assert_allclose(jax.vmap(rough)(jnp.asarray(nodes.reshape(-1, 3))),
                               values.ravel(), atol=1e-12)


def test_spline_is_the_tensor_product_of_one_dimensional_not_a_knot_splines():
    """On random data (no polynomial), the value at a point is that of one-dimensional
    not-a-knot interpolation along each axis in turn (SciPy's ``make_interp_spline``)."""
    axes = _lattice()
    values = np.random.default_rng(2).normal(size=tuple(len(a) for a in axes))
    spline = TensorSpline.interpolating(axes, values)

    def successive(point):
        inner = np.array([[make_interp_spline(axes[2], values[i, j], k=3)(point[2])
                           for j in range(len(axes[1]))] for i in range(len(axes[0]))])
        middle = np.array([make_interp_spline(axes[1], inner[i], k=3)(point[1])
                           for i in range(len(axes[0]))])
        return make_interp_spline(axes[0], middle, k=3)(point[0])

    points = _points(axes, 12, seed=3)
    expected = np.array([successive(p) for p in points])
    np.testing.assert_allclose(jax.vmap(spline)(jnp.asarray(points)), expected, atol=1e-12)


def test_table_reproduces_its_nodes():
    """Read at its own nodes, the shipped table gives back the solves stored there."""
    table = intensity_table()
    lam, pe, c0 = np.meshgrid(10.0 ** table.log_lam, 10.0 ** table.log_pe, table.c0,
                              indexing="ij")
    inside = ((lam >= LAM_DOMAIN[0] * (1 - 1e-12)) & (lam <= LAM_DOMAIN[1] * (1 + 1e-12))
              & (pe >= PE_DOMAIN[0] * (1 - 1e-12)) & (pe <= PE_DOMAIN[1] * (1 + 1e-12)))
    read = segjax.tabulated_intensity(np.clip(lam[inside], *LAM_DOMAIN),
                                      np.clip(pe[inside], *PE_DOMAIN), c0=c0[inside])
    np.testing.assert_allclose(read, table.intensity[inside], atol=1e-10)


def test_table_meets_the_converged_references_of_the_plane():
    """At c0 = 0.5, against the converged references (refinement with Richardson
    extrapolation, ``benchmarks/plane.py``): I_d within 1e-3 at every point of the 40 × 40
    and 12 × 12 planes, ∂I_d/∂Λ and ∂I_d/∂Pe (``jax.grad``) within 2 % at 97 % of the points
    with reference derivatives and within 5 % at all, none lost and none of the wrong sign."""
    for size in (40, 12):
        reference = np.load(REFERENCE / f"plane_reference_{size}.npz")
        value = segjax.tabulated_intensity(reference["lam"], reference["pe"])
        assert np.max(np.abs(value - reference["intensity"])) <= 1e-3
    known = np.isfinite(reference["d_pe"])
    lam, pe = reference["lam"][known], reference["pe"][known]
    d_lam, d_pe = jax.vmap(jax.grad(lambda a, b: segjax.tabulated_intensity(a, b),
                                    argnums=(0, 1)))(jnp.asarray(lam), jnp.asarray(pe))
    for mine, name in ((d_lam, "d_lam"), (d_pe, "d_pe")):
        true = reference[name][known]
        relative = np.abs(np.asarray(mine) - true) / np.abs(true)
        assert np.mean(relative <= 0.02) >= 0.97, name
        assert relative.max() <= 0.05, name
        assert np.all(np.sign(mine) == np.sign(true)), name


def test_table_agrees_with_fresh_solves_off_its_nodes():
    """The solver as it stands (``Grid.stiff()`` extrapolated, as the nodes were made) at
    random points of the domain, c0 off the feed nodes included: within 5e-4 (a changed
    solver or a stale table fails here). The large species' I_d at feed c0 is the small
    one's at 1 − c0: for the table exactly, for the solver to its grid's error (it solves the
    large-particle equation, Λ < 0, on its own: 1.7e-6 apart at the stiffest of these)."""
    rng = np.random.default_rng(7)
    count = 16
    lam = 10.0 ** rng.uniform(*np.log10(LAM_DOMAIN), count)
    pe = 10.0 ** rng.uniform(*np.log10(PE_DOMAIN), count)
    c0 = rng.uniform(*FEED_DOMAIN, count)
    solved = segjax.intensity(lam, pe, c0=c0, grid=segjax.Grid.stiff(), richardson=True,
                              warn=False)
    assert np.max(np.abs(segjax.tabulated_intensity(lam, pe, c0=c0) - solved)) <= 5e-4
    large = segjax.intensity(lam[:4], pe[:4], c0=c0[:4], species="large",
                             grid=segjax.Grid.stiff(), richardson=True, warn=False)
    np.testing.assert_allclose(large, segjax.intensity(
        lam[:4], pe[:4], c0=1.0 - c0[:4], grid=segjax.Grid.stiff(), richardson=True,
        warn=False), atol=1e-5)
    table_large = segjax.tabulated_intensity(lam[:4], pe[:4], c0=c0[:4], species="large")
    assert np.max(np.abs(table_large - large)) <= 1e-3
    np.testing.assert_array_equal(table_large, segjax.tabulated_intensity(lam[:4], pe[:4],
                                                                          c0=1.0 - c0[:4]))


def test_gradient_in_the_constants_runs_through_the_table():
    """``jax.grad`` of the table's I_d in the five constants, through
    :func:`segjax.dimensionless`, equals central differences of the same function."""
    args = (1e-3, 2e-3, 8.2e-4, 0.5)  # d_s, d_l (m), q (m²/s), L (m): Λ = 0.83, Pe = 19.4

    def loss(values):
        constants = segjax.ScalingConstants(*values)
        lam, pe = segjax.dimensionless(*args, constants=constants)
        return segjax.tabulated_intensity(lam, pe)

    base = jnp.asarray(segjax.PAPER_CONSTANTS)
    lam, pe = segjax.dimensionless(*args)
    assert LAM_DOMAIN[0] < lam < LAM_DOMAIN[1] and PE_DOMAIN[0] < pe < PE_DOMAIN[1]
    gradient = jax.grad(loss)(base)
    for k in range(5):
        step = 1e-6 * abs(float(base[k]))
        up, down = base.at[k].add(step), base.at[k].add(-step)
        central = (loss(up) - loss(down)) / (2 * step)
        np.testing.assert_allclose(gradient[k], central, rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize(("name", "kwargs"), [
    ("lam", dict(lam=200.0, pe=10.0)), ("lam", dict(lam=1e-3, pe=10.0)),
    ("pe", dict(lam=1.0, pe=0.5)), ("pe", dict(lam=1.0, pe=np.array([10.0, 2e3]))),
    ("c0", dict(lam=1.0, pe=10.0, c0=0.95)), ("lam", dict(lam=np.nan, pe=10.0)),
])
def test_outside_the_domain_is_refused_by_name(name, kwargs):
    with pytest.raises(ValueError, match=rf"^{name} must be"):
        segjax.tabulated_intensity(**kwargs)


def test_traced_points_outside_the_domain_are_nan_and_the_read_compiles_once():
    read = jax.jit(lambda a, b: segjax.tabulated_intensity(a, b, c0=0.5))
    value = read(jnp.array([1.0, 200.0, 1.0]), jnp.array([10.0, 10.0, 5e3]))
    assert np.isfinite(value[0]) and np.isnan(value[1]) and np.isnan(value[2])
    before = _read._cache_size()
    for lam in (0.1, 1.0, 10.0):
        segjax.tabulated_intensity(np.full(5, lam), np.linspace(1.0, 1e3, 5), c0=0.3)
    assert _read._cache_size() - before <= 1
    with pytest.raises(ValueError, match="species"):
        segjax.tabulated_intensity(1.0, 10.0, species="medium")


def test_first_read_under_a_transformation_leaves_no_tracer_in_the_cache():
    """The table is read and its spline built on the first call; where that call is inside
    ``jax.jit`` or ``jax.grad``, the cached spline must hold constants, not the trace's
    values (else every later call fails with a leaked tracer)."""
    intensity_table.cache_clear()
    try:
        slope = jax.jit(jax.grad(lambda a: segjax.tabulated_intensity(a, 50.0)))(1.0)
        assert np.isfinite(slope) and slope > 0.0
        assert not isinstance(intensity_table().spline.coefficients, jax.core.Tracer)
        np.testing.assert_allclose(segjax.tabulated_intensity(1.0, 50.0),
                                   jax.jit(lambda a: segjax.tabulated_intensity(a, 50.0))(1.0),
                                   rtol=1e-14)
    finally:
        intensity_table.cache_clear()
