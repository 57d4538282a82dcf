"""Phase maps, contours and critical fill rates: equal routes, root-find accuracy, the paper's
claims on computed maps (section III), and the delta method against finite differences."""

import dataclasses
import json
import math
import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

import segjax
from segjax._contour import intensity_contour
from segjax._critical import critical_mass_feed, critical_rise_velocity
from segjax._phase import _chunk_solver, phase_map

GRID = segjax.Grid()  # the default grid: the claims are checked where it resolves them
CHUNK = 64
MAP = dict(grid=GRID, chunk_size=CHUNK, progress=False)
LEVEL = 1.0 / math.e
V_R = np.geomspace(1e-5, 1e-1, 13)  # three points per decade, m/s
ROOT = pathlib.Path(__file__).resolve().parents[1]


def _one_by_one(lam, pe):
    """I_d and the resolved flag at each (Λ, Pe), every point solved alone (scalar solve)."""
    pairs = [segjax.intensity(a, b, grid=GRID, return_status=True, warn=False)
             for a, b in zip(np.ravel(lam), np.ravel(pe), strict=True)]
    intensity = np.array([float(value) for value, _ in pairs]).reshape(np.shape(lam))
    resolved = np.array([bool(status.resolved) for _, status in pairs]).reshape(np.shape(lam))
    return intensity, resolved


# -- equal routes ----------------------------------------------------------------------------
def test_batched_map_equals_one_by_one_solves():
    v_r, lengths = np.geomspace(1e-4, 3e-2, 4), np.array([0.3, 3.0])
    m = phase_map("v_r", v_r, "L", lengths, d_s=1e-3, d_l=2e-3, **MAP)
    assert m.intensity.shape == m.resolved.shape == (2, 4)
    q = segjax.flow_rate_from_rise_velocity(v_r[None, :], lengths[:, None])
    lam, pe = segjax.dimensionless(1e-3, 2e-3, q, lengths[:, None])
    np.testing.assert_allclose(m.lam, lam, rtol=1e-14)
    np.testing.assert_allclose(m.pe, pe, rtol=1e-14)
    intensity, resolved = _one_by_one(m.lam, m.pe)
    np.testing.assert_allclose(m.intensity, intensity, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(m.resolved, resolved)


def test_control_parameter_routes_give_the_same_points():
    """(v_r, d_l) vs (ṁ, R) vs (q, d̄): one physical grid described three ways."""
    feed = dict(rho=2500.0, f=0.6, T=9e-3, W=0.44)
    scale = feed["rho"] * feed["f"] * feed["T"] * feed["W"]  # ṁ = ρ f T W v_r, kg/s per m/s
    v_r, d_l, L = np.array([1e-3, 1e-2]), np.array([1.5e-3, 3e-3]), 0.5
    base = phase_map("v_r", v_r, "d_l", d_l, d_s=1e-3, L=L, **MAP)
    mass = phase_map("m_dot", v_r * scale, "R", d_l / 1e-3, d_s=1e-3, L=L, **feed, **MAP)
    q = v_r * L * math.cos(math.radians(segjax.DEFAULT_HEAP_ANGLE_DEG))
    flow = phase_map("q", q, "d_l", d_l, d_s=1e-3, L=L, **MAP)
    for other in (mass, flow):
        np.testing.assert_allclose(other.lam, base.lam, rtol=1e-13)
        np.testing.assert_allclose(other.pe, base.pe, rtol=1e-13)
        np.testing.assert_allclose(other.intensity, base.intensity, rtol=1e-12, atol=1e-15)
    d_mean = 0.5 * (1e-3 + d_l)
    means = phase_map("v_r", v_r, "d_mean", d_mean, d_s=1e-3, L=L, **MAP)
    np.testing.assert_allclose(means.lam, base.lam, rtol=1e-13)
    np.testing.assert_allclose(means.pe, base.pe, rtol=1e-13)


def test_multi_chunk_map_compiles_once_and_equals_one_chunk():
    lengths = np.geomspace(0.2, 20.0, 7)
    one_chunk = phase_map("v_r", V_R[:8], "L", lengths, d_s=1e-3, d_l=2e-3, **MAP)
    solver, _ = _chunk_solver(GRID, tuple(jax.devices()))  # jit's cache counts compilations
    before = solver._cache_size()
    chunked = phase_map("v_r", V_R[:8], "L", lengths, d_s=1e-3, d_l=2e-3, grid=GRID,
                        chunk_size=20, progress=False)  # 56 points: 3 chunks, the last padded
    assert solver._cache_size() - before == 1
    np.testing.assert_allclose(chunked.intensity, one_chunk.intensity, rtol=1e-13, atol=1e-16)
    np.testing.assert_array_equal(chunked.resolved, one_chunk.resolved)
    phase_map("v_r", V_R[5:], "L", lengths * 1.5, d_s=1e-3, d_l=3e-3, grid=GRID, chunk_size=20,
              progress=False)  # another sweep: no new compilation
    assert solver._cache_size() - before == 1


_SHARDED = """
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np, segjax
from segjax._phase import phase_map
assert len(jax.devices()) == 2, jax.devices()
m = phase_map("v_r", np.geomspace(1e-5, 1e-1, 13), "L", [0.3, 3.0, 30.0], d_s=1e-3, d_l=2e-3,
              chunk_size=16, progress=False)  # default grid; 3 chunks of 8 points per device
json.dump({"devices": len(m.setup.devices), "intensity": m.intensity.tolist(),
           "fallback": np.asarray(m.status.fallback_steps).tolist()}, sys.stdout)
"""


def test_two_device_sharded_map_equals_single_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    run = subprocess.run([sys.executable, "-c", _SHARDED], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True, timeout=300)
    sharded = json.loads(run.stdout)
    assert sharded["devices"] == 2
    single = phase_map("v_r", V_R, "L", [0.3, 3.0, 30.0], d_s=1e-3, d_l=2e-3,
                       devices=jax.devices()[:1], **MAP)
    np.testing.assert_allclose(np.array(sharded["intensity"]), single.intensity, rtol=1e-13,
                               atol=1e-16)
    np.testing.assert_array_equal(np.array(sharded["fallback"]), single.status.fallback_steps)


# -- contours --------------------------------------------------------------------------------
def test_contour_points_solve_to_the_level_individually():
    lengths = np.array([0.3, 1.0, 3.0, 10.0])
    m = phase_map("v_r", V_R[::2], "L", lengths, d_s=1e-3, d_l=2e-3, **MAP)  # coarse: 2/decade
    contours = intensity_contour(m, [LEVEL, 0.2, 0.7])
    for contour in contours:
        assert contour.x.size == lengths.size and contour.converged.all()
        np.testing.assert_array_equal(contour.y, lengths)
        q = segjax.flow_rate_from_rise_velocity(contour.x, contour.y)
        lam, pe = segjax.dimensionless(1e-3, 2e-3, q, contour.y)
        again, _ = _one_by_one(lam, pe)
        assert np.max(np.abs(again - contour.level)) <= 1e-4
        assert np.max(np.abs(contour.intensity - contour.level)) <= 1e-5
    # The same curve found along the other axis of the transposed map.
    swapped = phase_map("L", lengths, "v_r", V_R[::2], d_s=1e-3, d_l=2e-3, **MAP)
    other = intensity_contour(swapped, LEVEL, along="y")
    np.testing.assert_allclose(other.y, contours[0].x, rtol=1e-4)


def test_contour_in_the_lambda_pe_plane_along_lambda():
    m = phase_map("lam", np.geomspace(0.05, 20.0, 7), "pe", [3.0, 10.0, 30.0], **MAP)
    contour = intensity_contour(m, LEVEL)
    again, _ = _one_by_one(contour.x, contour.y)
    assert contour.x.size == 3
    assert np.max(np.abs(again - LEVEL)) <= 1e-4


def test_valid_points_are_resolved_and_possible(size_ratio_map):
    """``valid`` took any finite I_d of a resolved point; I_d outside [0, 1] (a march whose
    columns left their bounds, as without the safeguard) is no valid value either."""
    m = size_ratio_map
    assert np.array_equal(m.valid, m.resolved)  # the safeguarded map: every I_d possible
    spoiled = np.array(m.intensity, copy=True)
    spoiled.flat[0], spoiled.flat[1], spoiled.flat[2] = np.nan, 1.016, -1e-3
    status = m.status._replace(  # every point resolved: only the value can spoil it
        converged=np.ones_like(m.status.converged), fallback_steps=np.zeros_like(
            m.status.fallback_steps), cell_peclet=np.zeros_like(m.status.cell_peclet),
        deposit_jump=np.zeros_like(m.status.deposit_jump))
    forced = dataclasses.replace(m, intensity=spoiled, status=status)
    assert forced.resolved.all()
    assert not forced.valid.flat[:3].any() and forced.valid.flat[3:].all()


# -- the paper's claims, on computed maps ----------------------------------------------------
@pytest.fixture(scope="module")
def size_ratio_map():
    ratios = np.array([1.05, 4.0 / 3.0, 1.5, 2.0, 2.5, 3.0])
    return phase_map("v_r", V_R, "R", ratios, d_s=1e-3, L=0.5, **MAP)


def test_intensity_falls_with_rise_velocity(size_ratio_map):
    """Fig. 8: faster filling leaves less time to segregate, for every mixture."""
    assert np.all(np.diff(size_ratio_map.intensity, axis=1) < 0)


def test_intensity_rises_with_size_ratio_up_to_three(size_ratio_map):
    """Λ ∝ ln R/(R + 1) (eq. 11) grows up to R ≈ 3.6, so I_d rises with R on 1 < R ≤ 3."""
    assert np.all(np.diff(size_ratio_map.intensity, axis=0) > 0)


def test_near_monodisperse_mixture_is_mixed_at_every_rise_velocity():
    m = phase_map("v_r", V_R, "R", [1.0005, 1.001, 1.01], d_s=1e-3, L=1.0, **MAP)
    assert np.all(m.intensity < LEVEL)
    # Linear response: the deposit departs from c0 by O(Λ) and Λ ∝ ln R, so I_d ∝ (ln R)².
    slope = np.log(m.intensity[1] / m.intensity[0]) / np.log(np.log(1.001) / np.log(1.0005))
    np.testing.assert_allclose(slope, 2.0, atol=0.02)


def _largest_change(intensity, axis, offset):
    """Largest |ΔI_d| between samples ``offset`` apart along ``axis``."""
    a = np.moveaxis(intensity, axis, 0)
    return np.max(np.abs(a[offset:] - a[:-offset]))


def test_weak_dependence_on_length():
    """A decade of L moves I_d less than half as much as a decade of v_r (Figs. 9, 10)."""
    m = phase_map("v_r", V_R, "L", [0.3, 3.0], d_s=1e-3, d_l=2e-3, **MAP)
    along_length = _largest_change(m.intensity, axis=0, offset=1)
    along_rate = _largest_change(m.intensity, axis=1, offset=3)
    assert along_length < 0.5 * along_rate


def test_weak_dependence_on_mean_diameter_at_fixed_ratio():
    """Λ ∝ d̄^0.05 and Pe ∝ d̄^0.055 (eq. 11): a factor 4 in d̄ at R = 2, from
    (0.5, 1) mm to (2, 4) mm, moves I_d far less than a factor 4 in v_r."""
    v_r = 1e-5 * 4.0 ** np.arange(7)  # factors of 4, m/s
    m = phase_map("v_r", v_r, "d_mean", [0.75e-3, 3e-3], R=2.0, L=0.5, **MAP)
    along_mean = _largest_change(m.intensity, axis=0, offset=1)
    along_rate = _largest_change(m.intensity, axis=1, offset=1)
    assert along_mean < 0.25 * along_rate


def test_mixing_contour_shifts_little_between_size_ratios_two_and_three():
    m = phase_map("v_r", V_R, "R", [1.5, 2.0, 3.0], d_s=1e-3, L=1.0, **MAP)
    contour = intensity_contour(m, LEVEL)
    log_v = dict(zip(contour.y, np.log(contour.x), strict=True))
    assert abs(log_v[3.0] - log_v[2.0]) < abs(log_v[2.0] - log_v[1.5])


# -- critical fill rate ----------------------------------------------------------------------
def test_critical_rise_velocity_lies_on_the_contour():
    lengths = np.array([0.3, 3.0])
    rate = critical_rise_velocity(1e-3, 2e-3, lengths, grid=GRID, tolerance=1e-11)
    assert rate.converged.all() and rate.std is None
    q = segjax.flow_rate_from_rise_velocity(rate.value, lengths)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, q, lengths)
    again, _ = _one_by_one(lam, pe)
    np.testing.assert_allclose(again, LEVEL, atol=1e-10)
    m = phase_map("v_r", V_R, "L", lengths, d_s=1e-3, d_l=2e-3, **MAP)
    contour = intensity_contour(m, LEVEL, tolerance=1e-9)
    np.testing.assert_allclose(contour.x, rate.value, rtol=1e-6)


def test_critical_mass_feed_is_the_rise_velocity_times_the_feed_section():
    feed = dict(rho=2500.0, f=0.6, T=9e-3, W=0.44)
    both = critical_rise_velocity([1e-3, 1e-3], [2e-3, 1.0005e-3], 1.0, grid=GRID)
    mass = critical_mass_feed([1e-3, 1e-3], [2e-3, 1.0005e-3], 1.0, grid=GRID, **feed)
    q = segjax.flow_rate_from_mass_feed(mass.value[0], 1.0, **feed)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, q, 1.0)
    np.testing.assert_allclose(_one_by_one(lam, pe)[0], LEVEL, atol=1e-8)
    np.testing.assert_allclose(mass.value[0], both.value[0] * 2500 * 0.6 * 9e-3 * 0.44,
                               rtol=1e-8)
    # R → 1 is mixed at every rate: no crossing in the bracket, reported as NaN.
    assert np.isnan(both.value[1]) and np.isnan(mass.value[1]) and not mass.converged[1]


def test_delta_method_matches_finite_differences():
    d_s, d_l, L = 1e-3, np.array([2e-3, 3e-3]), 1.0
    theta = np.array(segjax.PAPER_CONSTANTS)
    relative = np.array([0.05, 0.02, 0.03, 0.1, 0.02])
    cov = np.diag((relative * theta) ** 2)
    cov[0, 3] = cov[3, 0] = 0.5 * np.sqrt(cov[0, 0] * cov[3, 3])
    rate = critical_rise_velocity(d_s, d_l, L, grid=GRID, covariance=cov, tolerance=1e-12)

    def log_rate(values):
        constants = segjax.ScalingConstants(*values)
        return np.log(critical_rise_velocity(d_s, d_l, L, grid=GRID, constants=constants,
                                             tolerance=1e-12).value)

    fd = np.empty((2, 5))
    for j in range(5):
        step = np.zeros(5)
        step[j] = 1e-4 * theta[j]
        fd[:, j] = (log_rate(theta + step) - log_rate(theta - step)) / (2 * step[j])
    np.testing.assert_allclose(rate.log_sensitivity, fd, rtol=1e-4, atol=1e-6)
    sigma = np.sqrt(np.einsum("bi,ij,bj->b", fd, cov, fd))
    np.testing.assert_allclose(rate.std, rate.value * sigma, rtol=1e-4)
    np.testing.assert_allclose(rate.lower, rate.value * np.exp(-sigma), rtol=1e-4)
    np.testing.assert_allclose(rate.upper, rate.value * np.exp(sigma), rtol=1e-4)
    # (C_S, C_δ, C_D) → (a² C_S, a C_δ, a³ C_D) changes no concentration (docs/model.md), so the
    # rate has no sensitivity along that direction, and a log-space covariance of the same
    # uncertainty gives the same band.
    direction = np.array([2 * theta[0], theta[1], 0.0, 3 * theta[3], 0.0])
    scale = np.abs(rate.log_sensitivity * theta).sum(axis=1)
    assert np.all(np.abs(rate.log_sensitivity @ direction) < 1e-8 * scale)
    log_cov = cov / np.outer(theta, theta)
    in_logs = critical_rise_velocity(d_s, d_l, L, grid=GRID, covariance=log_cov,
                                     covariance_space="log", tolerance=1e-12)
    np.testing.assert_allclose(in_logs.std, rate.std, rtol=1e-10)


# -- input checks ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("call", "word"),
    [
        (lambda: phase_map("speed", [1e-3], "L", [1.0], d_s=1e-3, d_l=2e-3), "axis"),
        (lambda: phase_map("v_r", [1e-3], "L", [1.0], d_s=1e-3), "mixture"),
        (lambda: phase_map("v_r", [1e-3], "L", [1.0], d_s=1e-3, d_l=2e-3, R=2.0), "d_mean"),
        (lambda: phase_map("R", [2.0], "L", [1.0], d_s=1e-3), "fill rate"),
        (lambda: phase_map("R", [2.0], "v_r", [1e-3], d_s=1e-3), "L"),
        (lambda: phase_map("v_r", [-1e-3], "L", [1.0], d_s=1e-3, d_l=2e-3), "v_r"),
        (lambda: phase_map("v_r", [1e-3], "R", [0.5], d_s=1e-3, L=1.0), "R"),
        (lambda: phase_map("m_dot", [1e-2], "L", [1.0], d_s=1e-3, d_l=2e-3), "rho"),
        (lambda: phase_map("lam", [1.0], "L", [1.0]), "lam"),
        (lambda: phase_map("v_r", [1e-3], "L", [1.0], d_s=1e-3, d_l=2e-3, chunk_size=0),
         "chunk_size"),
        (lambda: critical_rise_velocity(1e-3, 2e-3, 1.0, level=1.5), "level"),
        (lambda: critical_rise_velocity(1e-3, 2e-3, 1.0, bracket=(1.0, 1e-3)), "bracket"),
        (lambda: critical_rise_velocity(1e-3, 2e-3, -1.0), "L"),
        (lambda: critical_rise_velocity(1e-3, 2e-3, 1.0, covariance=-np.eye(5)),
         "covariance"),
        (lambda: critical_rise_velocity(1e-3, 2e-3, 1.0, covariance=np.eye(3)), "covariance"),
        (lambda: critical_mass_feed(1e-3, 2e-3, 1.0, rho=2500, f=1.5, T=9e-3, W=0.4), "f"),
    ],
)
def test_bad_input_names_the_parameter(call, word):
    with pytest.raises(ValueError, match=word):
        call()


def test_bad_contour_input_names_the_parameter():
    m = phase_map("v_r", V_R[:3], "L", [1.0], d_s=1e-3, d_l=2e-3, **MAP)
    with pytest.raises(ValueError, match="level"):
        intensity_contour(m, 0.0)
    with pytest.raises(ValueError, match="along"):
        intensity_contour(m, LEVEL, along="z")


# -- memory ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_chunk_memory_does_not_grow_with_num_x():
    """The I_d-only path carries one column per point: XLA's buffers for a chunk stay the
    same when the number of x steps grows eightfold (bar the per-step scan inputs)."""
    from segjax._phase import _chunk_solver

    sizes = []
    for num_x in (32, 256):
        grid = segjax.Grid(num_x=num_x, num_z=24)
        solver, sharding = _chunk_solver(grid, tuple(jax.devices()))
        spec = jax.ShapeDtypeStruct((CHUNK,), np.float64, sharding=sharding)
        analysis = solver.lower(spec, spec, spec).compile().memory_analysis()
        sizes.append(analysis.temp_size_in_bytes)
    column_bytes = CHUNK * 25 * 8  # one column of the chunk
    assert sizes[1] - sizes[0] < column_bytes  # a field would add 224 columns
