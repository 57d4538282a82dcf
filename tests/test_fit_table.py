"""``fit(grid="table")``: the model's I_d off the tabulated intensity.

Data made by the table itself at known constants, beyond the paper's band (Pe up to ≈ 320,
where the default grid's ∂I_d/∂Pe is lost), must give back those constants; the model must be
the table, not a solve (data of the solver would leave a bias of the grid's size); what the
table cannot predict is refused by name."""

import dataclasses
import json

import numpy as np
import pytest

import segjax
from segjax.fitting import intensity_uncertainty, sample_posterior, synthetic_set, write_report

TRUE = segjax.ScalingConstants(C_S=1.0, C_delta=4.1, beta_delta=0.35, C_D=0.02, beta_D=1.42)
RISE = np.geomspace(1e-3, 3e-2, 6)  # v_r, m/s


def _table_sets(constants=TRUE, c0=0.5):
    """Two I_d sweeps whose values are the table's at ``constants``, and δ, D, |S| values."""
    sets, peclet = [], []
    for L in (0.5, 2.0):
        template = synthetic_set(f"I_L{L:g}", "intensity",
                                 {"d_s": 1e-3, "d_l": 2e-3, "L": L, "alpha_deg": 24.0},
                                 sweep="v_r", x=RISE, uncertainty=0.005, constants=constants,
                                 grid=segjax.Grid(num_x=24, num_z=12), c0=c0)
        lam, pe = segjax.dimensionless(*template.control_parameters(), constants)
        peclet.append(np.asarray(pe))
        values = np.asarray(segjax.tabulated_intensity(lam, pe, c0=c0))
        sets.append(dataclasses.replace(template, values=values))
    peclet = np.concatenate(peclet)
    assert np.all(peclet > 1.0) and np.all(peclet < 1e3) and peclet.max() > 300.0
    for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "10%")):
        sets.append(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                  x=np.geomspace(1e-4, 3e-3, 6), uncertainty=sigma,
                                  constants=constants))
    return sets


@pytest.fixture(scope="module")
def table_fit():
    sets = _table_sets()
    return sets, segjax.fit(sets, grid="table", progress=False)


def test_table_fit_recovers_the_constants_of_table_made_data(table_fit):
    """From the paper's constants (C_S 0.3 → 1.0, C_D 0.1 → 0.02) to the data's, every one
    within 1e-5 relative, χ² ≈ 0, all five determined."""
    sets, result = table_fit
    assert result.converged and result.determined
    for name in segjax.CONSTANT_NAMES:
        assert getattr(result.constants, name) == pytest.approx(getattr(TRUE, name), rel=1e-5)
    assert result.reduced_chi2 < 1e-8
    assert result.unresolved_conditions == 0
    assert "tabulated intensity" in result.summary()


def test_table_made_data_tell_the_table_from_a_solve(table_fit):
    """What makes the recovery above a test of the model: the default grid's I_d at the true
    constants misses these data by more than their σ (a fit on it could not return the
    constants to 1e-5), so the fit's model must be the table."""
    sets, _ = table_fit
    misses = []
    for s in sets[:2]:
        lam, pe = segjax.dimensionless(*s.control_parameters(), TRUE)
        solved = np.asarray(segjax.intensity(lam, pe, c0=s.c0, warn=False))
        misses.append(np.abs(solved - s.values) / s.sigma)
    assert np.max(np.concatenate(misses)) > 2.0


def test_intensity_uncertainty_of_a_table_fit_reads_the_table(table_fit, tmp_path):
    sets, result = table_fit
    value, std = intensity_uncertainty(result, 1e-3, 2e-3, 1e-3, 0.5)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, 1e-3, 0.5, result.constants)
    assert float(value) == pytest.approx(float(segjax.tabulated_intensity(lam, pe)), abs=1e-12)
    assert 0.0 < float(std) < 0.05
    with pytest.raises(ValueError, match="outside the table.*lam must be in"):
        intensity_uncertainty(result, 1e-3, 2e-3, 1e-3, 50.0)
    json_path, png_path = write_report(result, sets, tmp_path)
    report = json.loads(json_path.read_text())
    assert report["fit"]["grid"]["kind"] == "tabulated_intensity"
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table_fit_refuses_what_the_table_cannot_predict():
    deposit = synthetic_set("profile", "deposit", {"d_s": 1e-3, "d_l": 2e-3, "L": 0.5,
                                                   "q": 1e-3},
                            x=np.linspace(0.05, 0.95, 5), uncertainty=0.02,
                            grid=segjax.Grid(num_x=24, num_z=12))
    with pytest.raises(ValueError, match=r"grid='table'.*deposit sets \['profile'\]"):
        segjax.fit([deposit], grid="table", progress=False)
    slow = synthetic_set("slow", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": 30.0},
                         sweep="q", x=[1e-5, 1e-4], uncertainty=0.01,
                         grid=segjax.Grid(num_x=24, num_z=12))
    with pytest.raises(ValueError, match=r"set 'slow' .*outside the table's domain: (lam|pe) "):
        segjax.fit([slow], grid="table", progress=False)
    with pytest.raises(ValueError, match="'table'"):
        segjax.fit([slow], grid="tables", progress=False)


@pytest.fixture(scope="module")
def table_posterior(table_fit):
    pytest.importorskip("blackjax")
    sets, result = table_fit
    return sample_posterior(sets, fit_result=result, num_chains=2, num_samples=300,
                            num_warmup=200, progress=False, seed=1)


def test_posterior_on_the_table_centres_on_the_data_with_the_laplace_spread(table_fit,
                                                                            table_posterior):
    """NUTS through the table: a table fit samples on the table (no grid asked for), the
    chains agree, and on these noise-free data, with a likelihood close to Gaussian in the
    log-constants, the draws centre on the true constants with about the Laplace spread."""
    _, result = table_fit
    posterior = table_posterior
    assert posterior.grid == result.grid and "tabulated intensity" in posterior.summary()
    assert posterior.record()["grid"]["kind"] == "tabulated_intensity"
    d = posterior.diagnostics
    assert np.nanmax(d.rhat) < 1.05 and d.divergences == 0
    free = list(posterior.free)
    sd = posterior.flat_log_draws[:, free].std(axis=0, ddof=1)
    laplace = np.sqrt(np.diag(posterior.laplace_covariance))
    np.testing.assert_allclose(sd, laplace, rtol=0.3)
    truth = np.log(np.asarray(TRUE))[free]
    assert np.all(np.abs(np.median(posterior.flat_log_draws[:, free], axis=0) - truth)
                  <= 3 * sd)


def test_posterior_on_the_table_is_cut_at_the_tables_edge(table_posterior):
    """Where a draw's (Λ, Pe) leave the table's domain the log-density is −inf (the model is
    NaN there), not a number of the spline's continuation."""
    import jax.numpy as jnp

    from segjax.fitting._loss import build_problem
    from segjax.fitting._posterior import Whitening, _log_density

    posterior = table_posterior
    sets = _table_sets()
    problem, _ = build_problem(sets, posterior.grid)
    free = list(posterior.free)
    embed = np.eye(5)[:, free]
    w = Whitening(base=jnp.zeros(5), embed=jnp.asarray(embed),
                  mu=jnp.asarray(posterior.laplace_mean),
                  scale=jnp.asarray(np.linalg.cholesky(posterior.laplace_covariance)),
                  prior_mean=jnp.asarray(posterior.prior.mean_log[free]),
                  prior_sd=jnp.asarray(posterior.prior.sd_log[free]))
    assert np.isfinite(float(_log_density(jnp.zeros(len(free)), problem, w, posterior.grid)))
    # C_D ten times smaller: Pe ten times larger, beyond 1e3 for the fastest fills
    theta = posterior.laplace_mean.copy()
    theta[free.index(3)] -= np.log(10.0)
    z = np.linalg.solve(np.linalg.cholesky(posterior.laplace_covariance),
                        theta - posterior.laplace_mean)
    lam, pe = segjax.dimensionless(*sets[0].control_parameters(),
                                   segjax.ScalingConstants(*np.exp(theta)))
    assert np.max(pe) > 1e3
    assert float(_log_density(jnp.asarray(z), problem, w, posterior.grid)) == -np.inf


def test_posterior_report_of_a_table_posterior(table_fit, table_posterior, tmp_path):
    """The report's I_d draws and v_r* at a case come off the table: v_r* at the fit's
    constants is the table's root, inside the draws' 90 % interval."""
    from segjax.fitting._posterior_report import write_posterior_report

    sets, _ = table_fit
    paths = write_posterior_report(table_posterior, sets, tmp_path,
                                   intensity_cases={"case": (1e-3, 2e-3, 1e-3, 0.5)})
    record = json.loads(paths[0].read_text())
    case = record["predictive"]["case"]
    low, high = case["I_d"]["interval_90"]
    assert low < case["I_d"]["median"] < high
    rate = case["critical_rise_velocity_m_per_s"]
    central = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, grid="table",
                                            constants=table_posterior.fit.constants)
    assert rate["delta_method"]["value"] == pytest.approx(float(central.value), rel=1e-9)
    low, high = rate["interval_90"]
    assert low < rate["median"] < high and low < float(central.value) < high
    assert rate["fraction_of_draws_without_crossing"] == 0.0
    with pytest.raises(ValueError, match="outside it at the fit's constants"):
        from segjax.fitting._predictive import intensity_draws
        intensity_draws(table_posterior, 1e-3, 2e-3, 1e-3, 50.0)


def test_mixing_map_of_a_table_posterior_reads_the_table(table_posterior):
    """P(I_d < 1/e) of a posterior on the table: every draw's I_d off the table."""
    from segjax.fitting import mixing_probability_map

    v_r, L = np.geomspace(2e-2, 6e-2, 4), np.array([0.5, 1.0])  # around v_r* (C_D = 0.02)
    m = mixing_probability_map(table_posterior, "v_r", v_r, "L", L, d_s=1e-3, d_l=2e-3,
                               draws=20, progress=False)
    vv, ll = np.meshgrid(v_r, L)
    values = []
    for theta in table_posterior.thinned(20):
        q = segjax.flow_rate_from_rise_velocity(vv, ll)
        lam, pe = segjax.dimensionless(1e-3, 2e-3, q, ll, segjax.ScalingConstants(*np.exp(theta)))
        values.append(np.asarray(segjax.tabulated_intensity(lam, pe)))
    expected = np.mean(np.stack(values) < segjax.MIXED_THRESHOLD, axis=0)
    np.testing.assert_array_equal(m.probability, expected)
    assert 0 < m.probability.mean() < 1


def test_posterior_on_the_table_is_cut_at_its_edge_and_the_warning_says_so():
    """Weak I_d data near Pe = 500 with only C_D free: the posterior reaches towards Pe =
    1e3, where the table ends. No draw lies beyond it (the log-density is −inf there), the
    trajectories that met the edge count as divergences, and the warning names the edge."""
    pytest.importorskip("blackjax")
    from segjax.fitting import PosteriorWarning

    template = synthetic_set("I", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": 0.5,
                                                "alpha_deg": 24.0},
                             sweep="v_r", x=np.geomspace(3e-2, 6e-2, 4), uncertainty=0.05,
                             constants=TRUE, grid=segjax.Grid(num_x=24, num_z=12))
    lam, pe = segjax.dimensionless(*template.control_parameters(), TRUE)
    data = dataclasses.replace(template, values=np.asarray(segjax.tabulated_intensity(lam, pe)))
    fixed = {"C_S": 1.0, "C_delta": 4.1, "beta_delta": 0.35, "beta_D": 1.42}
    with pytest.warns(PosteriorWarning, match="left its domain"):
        posterior = sample_posterior([data], grid="table", fixed=fixed, num_chains=2,
                                     num_samples=150, num_warmup=150, progress=False)
    assert posterior.diagnostics.divergences > 0
    c_d = np.exp(posterior.flat_log_draws[:, 3])
    largest_pe = np.max(pe) * TRUE.C_D / c_d.min()  # Pe ∝ 1/C_D at fixed other constants
    assert 800.0 < largest_pe <= 1e3  # the chains went up to the edge, not past it
