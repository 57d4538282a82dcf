"""The posterior of the scaling constants: NUTS (BlackJAX) on the fit's likelihood and a prior.

In the log-constants θ = ln(C_S, C_δ, β_δ, C_D, β_D) of the free constants,

    ln p(θ | y) = −ℓ(θ) + ln p(θ) + const,   ℓ(θ) = ½ Σ_i ((m_i(θ) − y_i)/σ_i)²

with ℓ the misfit of :func:`~segjax.fitting.fit` (``_loss``: the same observation sets, the same
Gaussian errors, the same ``fixed`` constants) and p(θ) the log-normal prior of ``_priors``.

How it samples. The fit runs first; its optimum θ* and Gauss–Newton matrix H give a Laplace
approximation N(μ, Q⁻¹), Q = H + P (P = diag(1/s_k²), the prior precision; μ is one Newton
step from θ* with the prior's gradient). NUTS then samples z with θ = μ + L z, L Lᵀ = Q⁻¹: in z
the posterior is close to N(0, I) even where the constants are correlated by orders of
magnitude, so the window adaptation (dense mass matrix, step size by dual averaging) starts
from a good metric and short trajectories suffice. Every chain adapts its own step size and
mass matrix; the chains are ``vmap``-ed, so each log-density gradient is one batched march
over chains × conditions. The gradient is reverse mode (``jax.grad``): on the shipped data
(21 solved conditions, 4 chains, 48 × 24) one batched gradient took 59 ms against 84 ms in
forward mode with five tangents (2-core CPU, shared; one run each in one process).

Grid. The likelihood is solved on ``POSTERIOR_GRID`` (48 × 24, no safeguard) by default: on
the shipped data it changes χ² at the paper's constants by ≈ 3.5 against a 192 × 96 grid (the
default 96 × 48 grid: ≈ 0.5; 32 × 16: ≈ 12), and a batched gradient costs 59 ms against
1.2 s on the default grid with its safeguard (same run as above) — more than the 4× of its
cells; not profiled, but under ``vmap`` a ``lax.cond`` becomes a select that runs both
branches, which would make the safeguard's backward-Euler retry run at every step. A grid
with ``safeguard=True`` is correct here, only slower.

Diagnostics (``_posterior_result.Diagnostics``): rank-normalised split R̂ and bulk/tail ESS
per constant (``blackjax.diagnostics``), divergent transitions, mean trajectory length. A
:class:`PosteriorWarning` names every check that fails: R̂ > ``RHAT_LIMIT``, bulk ESS below
``ESS_PER_CHAIN`` per chain, any divergence.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._constants import CONSTANT_NAMES
from .._grid import Grid
from .._table import model_or_grid
from .._validate import check_bool
from ._data import gather_sets
from ._loss import TabulatedModel, build_problem, loss
from ._optimize import IdentifiabilityWarning, check_seed, fit
from ._posterior_result import Posterior, blackjax_promotion, diagnose
from ._priors import resolve_priors
from ._result import FitResult

POSTERIOR_GRID = Grid(num_x=48, num_z=24, safeguard=False, grading="quadratic")
"""Default likelihood grid of :func:`sample_posterior` (see the module docstring); its stations
are shared by every heap (no pre-pass: the cheapest gradient per draw)."""

TRACE_COUNT = {"warmup": 0, "sample": 0}
"""Traces (compilations) of the sampler's jitted functions, for tests and benchmarks."""

BLOCK = 100
"""Draws per compiled sampling call (the host loop between them drives the progress bar)."""


class PosteriorWarning(UserWarning):
    """A sampler diagnostic failed: R̂ too large, too few effective draws, or divergences."""


def _blackjax():
    """BlackJAX, imported on first use (an optional dependency: ``segjax[bayes]``)."""
    try:
        import blackjax
    except ImportError as error:
        raise ImportError("sample_posterior needs BlackJAX, an optional dependency of segjax: "
                          "pip install 'segjax[bayes]' (or pip install 'blackjax>=1.7.1,<1.8')"
                          ) from error
    return blackjax


class Whitening(NamedTuple):
    """The affine map θ = base + E (mu + scale z) from the sampled z to all five log-constants
    (E embeds the free ones), and the prior over the free ones (a pytree of arrays)."""

    base: jnp.ndarray
    embed: jnp.ndarray
    mu: jnp.ndarray
    scale: jnp.ndarray
    prior_mean: jnp.ndarray
    prior_sd: jnp.ndarray


def _theta(z, w):
    return w.base + w.embed @ (w.mu + w.scale @ z)


def _log_density(z, problem, w, grid):
    """ln p(θ(z) | y) + const: −ℓ(θ) − ½ Σ ((θ_k − ln m_k)/s_k)² over the free constants."""
    theta = _theta(z, w)
    free = w.embed.T @ theta
    prior = -0.5 * jnp.sum(((free - w.prior_mean) / w.prior_sd) ** 2)
    value = -loss(theta, problem, grid) + prior
    return jnp.where(jnp.isfinite(value), value, -jnp.inf)


@functools.partial(jax.jit, static_argnames=("grid", "num_steps", "max_doublings", "target"))
def _warmup(keys, z0, problem, w, *, grid, num_steps, max_doublings, target):
    """Window adaptation of every chain (vmapped): final states and NUTS parameters."""
    TRACE_COUNT["warmup"] += 1
    blackjax = _blackjax()
    logdensity = functools.partial(_log_density, problem=problem, w=w, grid=grid)
    adaptation = blackjax.window_adaptation(
        blackjax.nuts, logdensity, is_mass_matrix_diagonal=False,
        target_acceptance_rate=target, max_num_doublings=max_doublings,
        adaptation_info_fn=blackjax.adaptation.base.get_filter_adapt_info_fn())

    def one(key, z):
        (state, parameters), _ = adaptation.run(key, z, num_steps=num_steps)
        return state, parameters

    with blackjax_promotion():
        return jax.vmap(one)(keys, z0)


@functools.partial(jax.jit, static_argnames=("grid", "num_steps", "max_doublings"))
def _sample_block(keys, states, parameters, problem, w, *, grid, num_steps, max_doublings):
    """``num_steps`` NUTS transitions of every chain (vmapped): the last states and, per
    draw, θ, divergence, integration steps, acceptance rate and log-density."""
    TRACE_COUNT["sample"] += 1
    blackjax = _blackjax()
    logdensity = functools.partial(_log_density, problem=problem, w=w, grid=grid)

    def one(key, state, params):
        kernel = blackjax.nuts(logdensity, step_size=params["step_size"],
                               inverse_mass_matrix=params["inverse_mass_matrix"],
                               max_num_doublings=max_doublings)

        def step(state, key):
            state, info = kernel.step(key, state)
            return state, (_theta(state.position, w), info.is_divergent,
                           info.num_integration_steps, info.acceptance_rate, state.logdensity)

        return jax.lax.scan(step, state, jax.random.split(key, num_steps))

    with blackjax_promotion():
        return jax.vmap(one)(keys, states, parameters)


def laplace(fit_result, prior):
    """(μ, Q⁻¹) over the free log-constants: Q = H + P at the fit's optimum, μ one Newton
    step from θ* with the prior's gradient (exact for a quadratic misfit)."""
    free = list(fit_result.free)
    H = fit_result.identifiability.gauss_newton
    P = np.diag(1.0 / prior.sd_log[free] ** 2)
    theta = fit_result.theta[free]
    covariance = np.linalg.inv(H + P)
    covariance = 0.5 * (covariance + covariance.T)
    mu = theta - covariance @ (P @ (theta - prior.mean_log[free]))
    return mu, covariance


def check_sampler(num_chains, num_samples, num_warmup, max_doublings=6, target=0.8):
    """ValueError naming the first sampler setting out of range (``sample_posterior``'s)."""
    for name, value, low in (("num_chains", num_chains, 1), ("num_samples", num_samples, 4),
                             ("num_warmup", num_warmup, 0), ("max_doublings", max_doublings, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
    if not (isinstance(target, float) and 0.0 < target < 1.0):
        raise ValueError(f"target_acceptance must be a number in (0, 1); got {target!r}")


def sample_posterior(observations, *, priors=None, num_chains: int = 4, num_samples: int = 1000,
                     num_warmup: int = 300, fixed=None, grid: Grid | None = None, seed: int = 0,
                     max_doublings: int = 6, target_acceptance: float = 0.8,
                     fit_result=None, progress: bool = True, check: bool = True) -> Posterior:
    """Draw from the posterior of the scaling constants given observation sets (NUTS).

    Args:
        observations: :class:`ObservationSet` objects, or paths of files or folders to load
            (as for :func:`fit`).
        priors: None (the default: log-normal around the paper's constants, log-width 1 —
            see ``_priors``), a :class:`LogNormalPrior`, or a mapping name → (median,
            log_width) replacing the default for those constants.
        num_chains: independent chains (batched into one march per gradient).
        num_samples: draws kept per chain.
        num_warmup: adaptation steps per chain (not kept).
        fixed: constants held, as in :func:`fit` (names, or name → value); they get no prior.
        grid: the discretisation of the likelihood (default :data:`POSTERIOR_GRID`; for a
            ``fit_result`` of ``fit(grid="table")``, the table), or ``"table"``: the model's
            I_d read off the tabulated intensity, as ``fit(grid="table")`` does (I_d, δ, D and
            |S| sets only; a gradient costs microseconds per condition instead of a march).
            The log-density is −inf where a draw's (Λ, Pe) leave the table's domain, so the
            posterior is cut at its edge: a trajectory that reaches it counts as a divergence,
            and the warning says so.
        seed: seed of the chains' starting points and of NUTS.
        max_doublings: NUTS tree depth limit (at most 2^max_doublings − 1 steps per draw).
        target_acceptance: the step-size adaptation's target acceptance rate.
        fit_result: a :class:`FitResult` of the same data, grid and ``fixed`` (else :func:`fit`
            runs first: the sampler starts from its Laplace approximation).
        progress: show progress bars.
        check: warn (:class:`PosteriorWarning`) when a diagnostic fails.

    Returns:
        :class:`Posterior`: the draws, the diagnostics, the prior and the fit.
    """
    blackjax = _blackjax()  # fail before any work when BlackJAX is missing
    target_acceptance = float(target_acceptance) if isinstance(target_acceptance, int) \
        else target_acceptance
    check_sampler(num_chains, num_samples, num_warmup, max_doublings, target_acceptance)
    check_seed(seed)  # -1 was taken (as fit refuses it)
    check_bool("check", check)  # "no" was taken as True
    check_bool("progress", progress)
    if fit_result is not None and not isinstance(fit_result, FitResult):
        raise ValueError("fit_result must be None or a FitResult of the same data (what "
                         f"segjax.fitting.fit returns); got {fit_result!r}")
    if grid is None:  # a table fit samples on its table; any other, on the posterior's grid
        grid = fit_result.grid if fit_result is not None and isinstance(
            fit_result.grid, TabulatedModel) else POSTERIOR_GRID
    grid = model_or_grid(grid)
    if not isinstance(grid, (Grid, TabulatedModel)):
        raise ValueError(f"grid must be a segjax.Grid or 'table'; got {grid!r}")
    tabulated = isinstance(grid, TabulatedModel)
    sets = gather_sets(observations)
    prior = resolve_priors(priors)
    started = time.perf_counter()
    if fit_result is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IdentifiabilityWarning)
            fit_result = fit(sets, fixed=fixed, grid="table" if tabulated else grid,
                             progress=progress)
    elif fit_result.grid != grid:
        raise ValueError(f"fit_result was computed on {fit_result.grid}, not on the sampling "
                         f"model {grid}: pass grid=fit_result.grid or refit")
    problem, layout = build_problem(sets, grid)
    free = list(fit_result.free)
    mu, covariance = laplace(fit_result, prior)
    embed = np.zeros((len(CONSTANT_NAMES), len(free)))
    embed[free, np.arange(len(free))] = 1.0
    base = np.array(fit_result.theta, float) * (1.0 - embed.sum(axis=1))
    w = Whitening(base=jnp.asarray(base), embed=jnp.asarray(embed), mu=jnp.asarray(mu),
                   scale=jnp.asarray(np.linalg.cholesky(covariance)),
                   prior_mean=jnp.asarray(prior.mean_log[free]),
                   prior_sd=jnp.asarray(prior.sd_log[free]))
    key = jax.random.key(seed)
    key, start_key, warm_key = jax.random.split(key, 3)
    z0 = jax.random.normal(start_key, (num_chains, len(free)))
    fit_seconds = time.perf_counter() - started

    started = time.perf_counter()
    options = dict(grid=grid, max_doublings=max_doublings)
    if num_warmup:
        states, parameters = _warmup(jax.random.split(warm_key, num_chains), z0, problem, w,
                                     num_steps=num_warmup, target=target_acceptance, **options)
    else:  # no adaptation: the Laplace metric and a unit step in z
        with blackjax_promotion():
            logdensity = functools.partial(_log_density, problem=problem, w=w, grid=grid)
            states = jax.vmap(lambda z: blackjax.nuts.init(z, logdensity))(z0)
        parameters = {"step_size": jnp.full((num_chains,), 0.5),
                      "inverse_mass_matrix": jnp.broadcast_to(jnp.eye(len(free)),
                                                              (num_chains,) + (len(free),) * 2)}
    jax.block_until_ready(states)
    warmup_seconds = time.perf_counter() - started

    started = time.perf_counter()
    blocks = math.ceil(num_samples / BLOCK)
    size = math.ceil(num_samples / blocks)
    pieces = []
    with tqdm(total=blocks * size, desc=f"NUTS ({num_chains} chains)", disable=not progress,
              leave=False) as bar:
        for _ in range(blocks):
            key, block_key = jax.random.split(key)
            states, record = _sample_block(jax.random.split(block_key, num_chains), states,
                                           parameters, problem, w, num_steps=size, **options)
            pieces.append(jax.device_get(record))
            bar.update(size)
    sample_seconds = time.perf_counter() - started
    theta, divergent, steps, acceptance, logdensity = (
        np.concatenate([p[i] for p in pieces], axis=1)[:, :num_samples] for i in range(5))
    diagnostics = diagnose(theta, free, divergent, steps, acceptance,
                           np.asarray(parameters["step_size"]))
    posterior = Posterior(
        log_draws=theta, log_density=logdensity, free=tuple(free), fixed=fit_result.fixed,
        prior=prior, fit=fit_result, diagnostics=diagnostics, grid=grid, seed=seed,
        num_warmup=num_warmup, observation_names=tuple(layout.names), laplace_mean=mu,
        laplace_covariance=covariance,
        seconds={"fit": fit_seconds, "warmup": warmup_seconds, "sampling": sample_seconds})
    if check and diagnostics.problems:
        edge = (" On the table a divergence is also a trajectory that left its domain (Λ in "
                "[1e-2, 1e2], Pe in [1, 1e3]), where the log-density is −inf: a posterior that "
                "reaches that far is cut there; sample on a grid (grid=segjax.Grid(...)) to "
                "see beyond it." if tabulated and diagnostics.divergences else "")
        warnings.warn("the posterior draws fail their checks: " + "; ".join(diagnostics.problems)
                      + ". Run longer chains (num_warmup, num_samples), raise "
                      "target_acceptance, or look at the prior and the data." + edge,
                      PosteriorWarning, stacklevel=2)
    return posterior
