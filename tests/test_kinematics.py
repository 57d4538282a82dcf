"""Scaling laws (eqs. 4, 8–11): hand calculation, exponents by autodiff, bad input."""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import segjax


def _by_hand(d_s, d_l, q, L, C_S=0.26, C_d=4.10, b_d=0.35, C_D=0.055, b_D=1.42, g=9.81):
    d = 0.5 * (d_s + d_l)
    Q = q / math.sqrt(g * d**3)
    S = C_S * d_s * math.log(d_l / d_s)
    delta = C_d * d * Q**b_d
    D = C_D * math.sqrt(g * d**3) * (d / delta) ** 2 * Q**b_D
    return S * L / delta**2, 2 * q * delta / (D * L), (S, delta, D)


@pytest.mark.parametrize(
    "d_s, d_l, q, L",
    [(1e-3, 1.5e-3, 1.2e-3, 0.50), (1e-3, 2e-3, 8.2e-4, 0.50), (1.75e-3, 3e-3, 4.2e-3, 0.40)],
)
def test_fig7_cases_match_hand_calculation(d_s, d_l, q, L):
    lam_ref, pe_ref, kin_ref = _by_hand(d_s, d_l, q, L)
    lam, pe = segjax.dimensionless(d_s, d_l, q, L)
    np.testing.assert_allclose([float(lam), float(pe)], [lam_ref, pe_ref], rtol=1e-12)
    np.testing.assert_allclose(segjax.kinematics(d_s, d_l, q), kin_ref, rtol=1e-12)


def test_fig7_values_in_expected_range():
    # Order-of-magnitude anchors of the paper's Fig. 7 conditions (docs/model.md).
    lam, pe = segjax.dimensionless(1e-3, 1.5e-3, 1.2e-3, 0.5)
    assert 0.3 < float(lam) < 0.6 and 15 < float(pe) < 35
    lam, pe = segjax.dimensionless(1e-3, 2e-3, 8.2e-4, 0.5)
    assert 0.7 < float(lam) < 1.0 and 15 < float(pe) < 25


def test_fig4_percolation_length():
    S, _, _ = segjax.kinematics(1.25e-3, 2.25e-3, 4.02e-3)
    np.testing.assert_allclose(float(S), 0.26 * 1.25e-3 * math.log(1.8), rtol=1e-14)
    # The paper's measured |S| = 0.178 mm; the law gives 0.19 mm (a 7% fit residual).
    assert abs(float(S) - 0.178e-3) / 0.178e-3 < 0.1


def _log_groups(log_v, log_L, log_d, R=2.0, alpha=24.0):
    d_mean = jnp.exp(log_d)
    d_s = 2 * d_mean / (R + 1)
    L = jnp.exp(log_L)
    q = segjax.flow_rate_from_rise_velocity(jnp.exp(log_v), L, alpha)
    lam, pe = segjax.dimensionless(d_s, R * d_s, q, L)
    return jnp.stack([jnp.log(lam), jnp.log(pe)])


def test_eq11_exponents_by_autodiff():
    point = (jnp.log(0.01), jnp.log(0.5), jnp.log(1.5e-3))
    jac = jnp.stack(jax.jacfwd(_log_groups, argnums=(0, 1, 2))(*point), axis=1)
    np.testing.assert_allclose(jac[0], [-0.7, 0.3, 0.05], atol=1e-12)
    np.testing.assert_allclose(jac[1], [0.63, -0.37, 0.055], atol=1e-12)


def test_flow_rate_routes_agree():
    m_dot, rho, f, T, W, L = 18.4e-3, 2500.0, 0.6, 9e-3, 0.44, 0.44
    q_mass = segjax.flow_rate_from_mass_feed(m_dot, L, rho=rho, f=f, T=T, W=W)
    v_r = m_dot / (rho * f * T * W)
    np.testing.assert_allclose(float(q_mass), float(segjax.flow_rate_from_rise_velocity(v_r, L)))
    np.testing.assert_allclose(
        float(segjax.rise_velocity_from_flow_rate(q_mass, L)), v_r, rtol=1e-14)


def test_monodisperse_gives_zero_lambda():
    lam, pe = segjax.dimensionless(1e-3, 1e-3, 1e-3, 0.5)
    assert float(lam) == 0.0 and float(pe) > 0


def test_constants_scale_invariance():
    # (C_S, C_δ, C_D) → (a² C_S, a C_δ, a³ C_D) leaves Λ and Pe unchanged (docs/model.md).
    a = 1.7
    c = segjax.PAPER_CONSTANTS
    scaled = c._replace(C_S=a**2 * c.C_S, C_delta=a * c.C_delta, C_D=a**3 * c.C_D)
    args = (1e-3, 2e-3, 8.2e-4, 0.5)
    np.testing.assert_allclose(segjax.dimensionless(*args, scaled), segjax.dimensionless(*args),
                               rtol=1e-13)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: segjax.dimensionless(-1e-3, 2e-3, 1e-3, 0.5), "d_s"),
        (lambda: segjax.dimensionless(1e-3, float("nan"), 1e-3, 0.5), "d_l"),
        (lambda: segjax.dimensionless(2e-3, 1e-3, 1e-3, 0.5), "d_l must be at least d_s"),
        (lambda: segjax.dimensionless(1e-3, 2e-3, 0.0, 0.5), "q"),
        (lambda: segjax.dimensionless(1e-3, 2e-3, 1e-3, float("inf")), "L"),
        (lambda: segjax.dimensionless(1e-3, 2e-3, 1e-3, -0.5), "L"),
        (lambda: segjax.flow_rate_from_rise_velocity(-1.0, 0.5), "v_r"),
        (lambda: segjax.flow_rate_from_rise_velocity(0.01, 0.5, alpha_deg=95.0), "alpha_deg"),
        (lambda: segjax.flow_rate_from_mass_feed(0.01, 0.5, rho=2500, f=1.5, T=0.01, W=0.4), "f"),
        (lambda: segjax.flow_rate_from_mass_feed(0.01, 0.5, rho=0, f=0.6, T=0.01, W=0.4), "rho"),
    ],
)
def test_bad_input_names_the_parameter(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_size_ratio_above_three_warns():
    with pytest.warns(UserWarning, match="extrapolated"):
        segjax.dimensionless(1e-3, 4e-3, 1e-3, 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        segjax.dimensionless(1e-3, 2.9e-3, 1e-3, 0.5)
