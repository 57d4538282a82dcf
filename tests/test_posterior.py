"""The posterior as evidence: on well-determined data it agrees with the fit's optimum and
delta-method covariance within Monte-Carlo error; along the ridge of concentration data it is
the prior restricted to the ridge; predictive draws agree with the delta method where that is
linear, and with each other across code paths; one replicate of the calibration benchmark.

Small sizes throughout (a 16 × 8 grid for the data and the likelihood, 4 chains × 100–200
draws); ``benchmarks/coverage.py`` and ``benchmarks/bench_posterior.py`` run the full sizes.
"""

import importlib.util
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import segjax
from segjax import ScalingConstants
from segjax.fitting import (
    LogNormalPrior,
    PosteriorWarning,
    _posterior,
    critical_rate_distribution,
    default_priors,
    intensity_draws,
    intensity_uncertainty,
    mixing_probability_map,
    predictive_curves,
    sample_posterior,
    synthetic_set,
)
from segjax.fitting._priors import resolve_priors

pytest.importorskip("blackjax")

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "coverage.py"
sys.path.insert(0, str(_PATH.parent))
_SPEC = importlib.util.spec_from_file_location("coverage_benchmark", _PATH)
coverage = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(coverage)

GRID = coverage.GRID
TRUE = ScalingConstants(*(np.array(segjax.PAPER_CONSTANTS) * [1.05, 0.95, 1.04, 0.93, 1.03]))
RIDGE = np.array([2.0, 1.0, 0.0, 3.0, 0.0]) / math.sqrt(14.0)
SIZES = dict(num_chains=4, num_samples=200, num_warmup=100, grid=GRID, progress=False)


@pytest.fixture(scope="module")
def determined():
    """Deposits + δ, D, |S| (all five determined), the default prior (log-width 1)."""
    sets = coverage.replicate_sets(TRUE, np.random.default_rng(5))
    with warnings.catch_warnings():
        warnings.simplefilter("error", PosteriorWarning)
        traces = dict(_posterior.TRACE_COUNT)
        post = sample_posterior(sets, seed=1, **SIZES)
    return sets, post, {k: _posterior.TRACE_COUNT[k] - traces[k] for k in traces}


def test_determined_posterior_matches_optimum_and_delta_method(determined):
    _, post, _ = determined
    fit = post.fit
    assert fit.determined and post.diagnostics.passed
    sd = np.sqrt(np.diag(fit.covariance))
    ess = post.diagnostics.ess_bulk
    # Means: within 4 Monte-Carlo standard errors (sd/√ESS) of the optimum (the width-1 prior
    # moves the mean by < 1 % of sd here).
    np.testing.assert_array_less(np.abs(post.log_mean - fit.theta), 4.0 * sd / np.sqrt(ess))
    # Standard deviations: relative MC error 1/√(2 ESS); 5 % allowed for the misfit's
    # departure from a quadratic over ±3 sd.
    ratio = np.sqrt(np.diag(post.log_covariance)) / sd
    np.testing.assert_array_less(np.abs(ratio - 1.0), 4.0 / np.sqrt(2.0 * ess) + 0.05)
    corr = post.log_covariance / np.outer(*(2 * [np.sqrt(np.diag(post.log_covariance))]))
    np.testing.assert_allclose(corr, fit.correlations, atol=0.15)


def test_sampling_compiles_once_per_shape(determined):
    _, post, traces = determined
    assert post.num_samples == 200  # two blocks of 100 draws ...
    assert traces == {"warmup": 1, "sample": 1}  # ... one compilation


def test_intensity_draws_agree_with_the_delta_method(determined):
    _, post, _ = determined
    d_s, d_l, q, L = 1e-3, np.array([1.5e-3, 2e-3]), 1.2e-3, 0.5
    draws = intensity_draws(post, d_s, d_l, q, L, draws=400)
    value, std = intensity_uncertainty(post.fit, d_s, d_l, q, L)
    assert draws.shape == (400, 2)
    np.testing.assert_allclose(np.median(draws, axis=0), value, atol=0.5 * std.max())
    np.testing.assert_allclose(draws.std(axis=0), std, rtol=0.25)


def test_predictive_bands_hold_the_draws_and_match_the_fit(determined):
    sets, post, _ = determined
    curves, cases = predictive_curves(post, sets[:2], draws=200, probabilities=(0.05, 0.5, 0.95),
                                      intensity_cases={"fig7": (1e-3, 2e-3, 8.2e-4, 0.5)})
    x, band = curves[sets[0].name]
    assert band.shape == (3, x.size) and np.all(np.diff(band, axis=0) >= 0)
    model = post.fit.predictions[sets[0].name]
    median_at_data = np.interp(sets[0].x, x, band[1])
    np.testing.assert_allclose(median_at_data, model, atol=0.01)
    assert cases["fig7"].shape == (200,) and np.all((cases["fig7"] > 0) & (cases["fig7"] < 1))


def test_critical_rate_distribution_against_its_delta_band(determined):
    _, post, _ = determined
    rate = critical_rate_distribution(post, 1e-3, 2e-3, 0.5, draws=64)
    assert rate.samples.shape == (64,) and np.all(np.isfinite(rate.samples))
    # Batched root finds over the draws equal a root find at one draw's constants.
    one = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, constants=post.constants(0),
                                        grid=GRID)
    np.testing.assert_allclose(rate.samples[0], one.value, rtol=1e-6)
    np.testing.assert_allclose(rate.median, rate.delta_value, rtol=0.05)
    posterior_width = math.log(rate.upper / rate.lower)
    delta_width = math.log(rate.delta_upper / rate.delta_lower)
    assert 0.7 < posterior_width / delta_width < 1.4
    assert float(rate.no_crossing) == 0.0
    # A level that only some draws reach: the share that does not is counted, and the
    # quantiles are those of the others (the report said nothing of the rest).
    level = float(np.quantile(_intensity_at_edge(post), 0.5))
    partial = critical_rate_distribution(post, 1e-3, 2e-3, 0.5, level=level, draws=64,
                                         bracket=(1e-6, 1e-4))
    share = float(partial.no_crossing)
    assert 0.0 < share < 1.0
    np.testing.assert_allclose(share, np.mean(np.isnan(partial.samples)), rtol=0, atol=0)
    assert np.isfinite(partial.median)


def _intensity_at_edge(post):
    """I_d at v_r = 1e-4 m/s (the bracket's upper end above) for each of 64 draws."""
    thetas = post.thinned(64)
    q = float(segjax.flow_rate_from_rise_velocity(1e-4, 0.5))
    constants = segjax.ScalingConstants(*np.exp(thetas).T)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, q, 0.5, constants=constants)
    return np.asarray(segjax.intensity(lam, pe, grid=GRID, warn=False))


def test_mixing_probability_map_counts_the_draws(determined):
    _, post, _ = determined
    v_r = np.geomspace(2e-4, 2e-2, 5)
    L = np.array([0.3, 1.0])
    mixing = mixing_probability_map(post, "v_r", v_r, "L", L, d_s=1e-3, d_l=2e-3, draws=40,
                                    grid=GRID, chunk_size=256, progress=False)
    assert mixing.probability.shape == (2, 5)
    # The same draws by another code path: I_d at q = v_r L cos α, counted below the level.
    q = segjax.flow_rate_from_rise_velocity(v_r[None, :], L[:, None])
    draws = intensity_draws(post, 1e-3, 2e-3, q, L[:, None], draws=40)
    np.testing.assert_allclose(mixing.probability, np.mean(draws < 1 / math.e, axis=0))
    assert np.all(np.diff(mixing.intensity[1], axis=1) < 0)  # faster filling mixes more
    assert mixing.probability[0, 0] < 0.5 < mixing.probability[0, -1]


# -- the ridge of concentration data -----------------------------------------------------------
@pytest.fixture(scope="module")
def ridge():
    """Deposits alone (four profiles) and a prior narrower on C_S than on the others."""
    rng = np.random.default_rng(11)
    conditions = [(1.0e-3, 1.5e-3, 1.2e-3, 0.50), (1.0e-3, 2.0e-3, 2.0e-3, 0.50),
                  (1.5e-3, 2.5e-3, 3.0e-3, 0.40), (2.0e-3, 3.0e-3, 1.5e-3, 0.30)]
    sets = [synthetic_set(f"deposit{k}", "deposit",
                          dict(zip(("d_s", "d_l", "q", "L"), c, strict=True)),
                          x=np.linspace(0.03, 0.97, 20), uncertainty=0.02, constants=TRUE,
                          rng=rng, grid=GRID) for k, c in enumerate(conditions)]
    priors = {"C_S": (0.26, 0.5)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        post = sample_posterior(sets, priors=priors, seed=2, **SIZES)
    return post


@pytest.mark.slow  # a second compilation of the sampler (other shapes): ~1–3 min
def test_along_the_ridge_the_posterior_is_the_prior(ridge):
    post = ridge
    assert not post.fit.determined
    prior = post.prior
    P = np.diag(1.0 / prior.sd_log ** 2)
    theta = post.flat_log_draws
    t = theta @ RIDGE
    others = np.linalg.svd(np.eye(5) - np.outer(RIDGE, RIDGE))[0][:, :4]
    w = theta @ others
    # Given the determined combinations w, the ridge coordinate t is the prior restricted to
    # the line: Gaussian, sd 1/√(vᵀPv) (0.734 here; the prior's marginal sd along v: 0.886).
    design = np.column_stack([np.ones_like(t), w - w.mean(axis=0)])
    coefficients, *_ = np.linalg.lstsq(design, t, rcond=None)
    residual_sd = np.std(t - design @ coefficients, ddof=5)
    expected = (RIDGE @ P @ RIDGE) ** -0.5
    ess = np.nanmin(post.diagnostics.ess_bulk)
    assert abs(residual_sd / expected - 1.0) < 4.0 / math.sqrt(2.0 * ess)
    marginal = math.sqrt(RIDGE @ np.diag(prior.sd_log ** 2) @ RIDGE)
    assert abs(residual_sd - expected) < abs(residual_sd - marginal)


@pytest.mark.slow
def test_ridge_report_says_the_prior_decides(ridge):
    text = ridge.summary()
    assert "the data say nothing along it" in text and "follows the prior" in text
    (check,) = [d for d in ridge.prior_dominated() if not np.isfinite(d.data_sd)]
    assert abs(abs(check.direction @ RIDGE) - 1.0) < 1e-3
    assert check.prior_share == 1.0


# -- one replicate of the calibration benchmark ------------------------------------------------
@pytest.mark.slow  # 11 s; the suite's budget (benchmarks/bench_posterior.py runs many)
def test_one_calibration_replicate(determined):
    covered, rank, post = coverage.replicate(3, draws=100, warmup=100)
    assert covered.shape == (2, 5) and rank.shape == (5,)
    low90, high90 = post.interval(0.9).T
    low50, high50 = post.interval(0.5).T
    # Coverage and rank say the same thing (a quantile of the draws is a rank).
    np.testing.assert_array_equal(covered[1], (rank >= 0.05 - 1e-9) & (rank <= 0.95 + 1e-9))
    np.testing.assert_array_equal(covered[0], (rank >= 0.25 - 1e-9) & (rank <= 0.75 + 1e-9))
    assert np.all(covered[0] <= covered[1])  # the 50 % interval lies inside the 90 % one
    assert np.all((low90 <= low50) & (high50 <= high90))
    assert np.all((rank > 0.0) & (rank < 1.0))  # the truth is inside the posterior's range


# -- priors and arguments -----------------------------------------------------------------------
def test_default_prior_is_the_papers_constants_with_width_one():
    prior = default_priors()
    assert tuple(prior.median) == tuple(segjax.PAPER_CONSTANTS)
    np.testing.assert_array_equal(prior.sd_log, 1.0)
    low, high = prior.interval(0.95)[0]
    np.testing.assert_allclose([low, high], 0.26 * np.exp([-1.959964, 1.959964]), rtol=1e-6)
    mixed = resolve_priors({"C_delta": (4.0, 0.1)})
    assert mixed.median.C_delta == 4.0 and mixed.log_width.C_delta == 0.1
    assert mixed.log_width.C_S == 1.0
    assert resolve_priors(mixed) == mixed


@pytest.mark.parametrize("priors, words", [
    ({"C_s": (0.26, 1.0)}, "C_s"), ({"C_S": (-1.0, 1.0)}, "median"),
    ({"C_S": (0.26, 0.0)}, "log_width"), ({"C_S": 0.26}, "pair"), ([1, 2], "mapping"),
    (LogNormalPrior(segjax.PAPER_CONSTANTS, ScalingConstants(1, 1, 1, 1, float("nan"))),
     "beta_D")])
def test_bad_priors_name_the_constant(priors, words):
    with pytest.raises(ValueError, match=words):
        resolve_priors(priors)


@pytest.mark.parametrize("bad, words", [({"num_chains": 0}, "num_chains"),
                                        ({"num_samples": 2}, "num_samples"),
                                        ({"max_doublings": 0}, "max_doublings"),
                                        ({"target_acceptance": 1.5}, "target_acceptance"),
                                        ({"grid": "fine"}, "grid")])
def test_bad_arguments_fail_before_any_work(bad, words):
    with pytest.raises(ValueError, match=words):
        sample_posterior([], **bad)


def test_missing_blackjax_gives_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "blackjax", None)
    with pytest.raises(ImportError, match=r"segjax\[bayes\]"):
        sample_posterior([])

