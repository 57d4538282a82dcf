"""The outcome of :func:`sample_posterior`: draws, diagnostics, and what the prior decides.

Summaries are over the pooled draws of all chains, in log-constants θ = ln c (where the
posterior of well-determined data is close to Gaussian) and in the constants themselves.
Monte-Carlo error of a posterior mean: sd / √ESS.

Which directions the data decide and which the prior does: along each eigen-direction v_k of
the fit's Gauss–Newton matrix H (data precision λ_k), the prior adds precision π_k = vᵀ P v
(P = diag(1/s²)), and its share of the total is π_k / (λ_k + π_k). On the ridge of
concentration data (λ = 0) that share is 1: the posterior along the ridge *is* the prior
restricted to it, with standard deviation 1/√π. :meth:`Posterior.prior_dominated` lists these
directions with the posterior's own standard deviation along them, for the report to say so.
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import NamedTuple

import jax
import numpy as np

from .._constants import CONSTANT_NAMES, ScalingConstants
from .._grid import Grid
from .._validate import check_positive_int
from ._identifiability import LOG_NAMES, describe_direction
from ._priors import LogNormalPrior
from ._result import FitResult

RHAT_LIMIT = 1.01
"""Largest acceptable rank-normalised split R̂ (Vehtari et al. 2021)."""

ESS_PER_CHAIN = 100
"""Smallest acceptable bulk effective sample size, per chain."""

PRIOR_SHARE = 0.5
"""A direction whose prior share of the posterior precision exceeds this is prior-dominated."""


@contextlib.contextmanager
def blackjax_promotion():
    """BlackJAX mixes Python ints with bools and ranks: trace it under JAX's standard
    promotion rules even where the caller made them strict (segjax's own code is strict-safe)."""
    with jax.numpy_dtype_promotion("standard"), jax.numpy_rank_promotion("allow"):
        yield


class Diagnostics(NamedTuple):
    """Sampler checks, per constant in ``CONSTANT_NAMES`` order (NaN for a fixed one).

    Attributes:
        rhat: rank-normalised split R̂ (NaN with one chain).
        ess_bulk, ess_tail: bulk and tail effective sample sizes.
        divergences: divergent transitions among the kept draws (all chains).
        mean_steps: mean leapfrog steps per draw (the cost of a draw, in gradients).
        acceptance: mean acceptance rate.
        step_size: adapted step size per chain (in the whitened coordinates).
        problems: one sentence per failed check (empty when all pass).
    """

    rhat: np.ndarray
    ess_bulk: np.ndarray
    ess_tail: np.ndarray
    divergences: int
    mean_steps: float
    acceptance: float
    step_size: np.ndarray
    problems: tuple

    @property
    def passed(self) -> bool:
        return not self.problems

    def table(self) -> str:
        """A text table: one row per constant, then the chain-level numbers."""
        lines = [f"  {'constant':10s} {'R-hat':>7s} {'ESS bulk':>9s} {'ESS tail':>9s}"]
        for name, r, b, t in zip(CONSTANT_NAMES, self.rhat, self.ess_bulk, self.ess_tail,
                                 strict=True):
            if np.isnan(b):
                lines.append(f"  {name:10s} {'(fixed)':>7s}")
            else:
                lines.append(f"  {name:10s} {r:7.4f} {b:9.0f} {t:9.0f}")
        lines.append(f"  divergences {self.divergences}, mean leapfrog steps per draw "
                     f"{self.mean_steps:.2f}, acceptance {self.acceptance:.2f}")
        lines.append("  checks: " + ("passed" if self.passed else "FAILED: "
                                     + "; ".join(self.problems)))
        return "\n".join(lines)


def diagnose(theta, free, divergent, steps, acceptance, step_size) -> Diagnostics:
    """R̂, ESS and divergences of draws θ (chains, samples, 5) over the ``free`` columns."""
    from blackjax import diagnostics as bd  # optional dependency, present when sampling ran

    chains, samples, n = theta.shape
    rhat, bulk, tail = (np.full(n, np.nan) for _ in range(3))
    x = theta[:, :, list(free)]
    with blackjax_promotion():
        bulk[list(free)] = np.asarray(bd.ess_bulk(x))
        tail[list(free)] = np.asarray(bd.ess_tail(x))
        if chains >= 2:
            rhat[list(free)] = np.asarray(bd.rhat(x))
    problems = []
    if chains < 2:
        problems.append("R-hat needs at least 2 chains")
    elif np.nanmax(rhat) > RHAT_LIMIT:
        worst = int(np.nanargmax(rhat))
        problems.append(f"R-hat of {CONSTANT_NAMES[worst]} is {rhat[worst]:.3f} > {RHAT_LIMIT}")
    if np.nanmin(bulk) < ESS_PER_CHAIN * chains:
        worst = int(np.nanargmin(bulk))
        problems.append(f"bulk ESS of {CONSTANT_NAMES[worst]} is {bulk[worst]:.0f} < "
                        f"{ESS_PER_CHAIN} per chain ({ESS_PER_CHAIN * chains})")
    divergences = int(np.sum(divergent))
    if divergences:
        problems.append(f"{divergences} divergent transitions of {chains * samples}")
    return Diagnostics(rhat=rhat, ess_bulk=bulk, ess_tail=tail, divergences=divergences,
                       mean_steps=float(np.mean(steps)), acceptance=float(np.mean(acceptance)),
                       step_size=np.asarray(step_size, float), problems=tuple(problems))


class DirectionCheck(NamedTuple):
    """What decides the posterior along one eigen-direction v of the fit's H."""

    direction: np.ndarray  # v over the free log-constants
    text: str
    data_sd: float  # 1/√λ (inf on the ridge)
    prior_sd: float  # 1/√(vᵀPv): the prior restricted to the line
    posterior_sd: float  # of vᵀθ over the draws
    prior_share: float  # π / (λ + π)


def _model_label(grid) -> str:
    """'grid 48x24' for a grid, 'the tabulated intensity (table …)' for the table."""
    return f"grid {grid.num_x}x{grid.num_z}" if isinstance(grid, Grid) else str(grid)


@dataclasses.dataclass(frozen=True)
class Posterior:
    """Outcome of :func:`sample_posterior`.

    Attributes:
        log_draws: θ = ln c of every draw, shape (chains, samples, 5) (fixed ones constant).
        log_density: ln p(θ | y) + const of every draw, shape (chains, samples).
        free, fixed: indices of the sampled constants, names of the held ones.
        prior: the :class:`LogNormalPrior`.
        fit: the :class:`FitResult` the sampler started from (optimum, delta method).
        diagnostics: :class:`Diagnostics`.
        grid: the likelihood's discretisation (a ``Grid``, or the ``TabulatedModel`` of
            ``grid="table"``); seed, num_warmup: how it ran.
        observation_names: the sets.
        laplace_mean, laplace_covariance: the Gaussian approximation the chains started from
            (free log-constants).
        seconds: wall time of the fit, the warm-up (compilation included) and the sampling.
    """

    log_draws: np.ndarray
    log_density: np.ndarray
    free: tuple
    fixed: tuple
    prior: LogNormalPrior
    fit: FitResult
    diagnostics: Diagnostics
    grid: Grid
    seed: int
    num_warmup: int
    observation_names: tuple
    laplace_mean: np.ndarray
    laplace_covariance: np.ndarray
    seconds: dict

    @property
    def num_chains(self) -> int:
        return int(self.log_draws.shape[0])

    @property
    def num_samples(self) -> int:
        return int(self.log_draws.shape[1])

    @property
    def flat_log_draws(self) -> np.ndarray:
        """θ of all draws, chains pooled, shape (chains · samples, 5)."""
        return self.log_draws.reshape(-1, self.log_draws.shape[-1])

    @property
    def draws(self) -> np.ndarray:
        """The constants of all draws, chains pooled, shape (chains · samples, 5)."""
        return np.exp(self.flat_log_draws)

    def constants(self, index: int) -> ScalingConstants:
        """The constants of pooled draw ``index``."""
        return ScalingConstants(*map(float, self.draws[index]))

    @property
    def log_mean(self) -> np.ndarray:
        return self.flat_log_draws.mean(axis=0)

    @property
    def log_covariance(self) -> np.ndarray:
        return np.cov(self.flat_log_draws, rowvar=False)

    @property
    def mean_standard_error(self) -> np.ndarray:
        """Monte-Carlo standard error of :attr:`log_mean`: sd / √ESS_bulk (0 when fixed)."""
        sd = self.flat_log_draws.std(axis=0, ddof=1)
        return np.where(np.isnan(self.diagnostics.ess_bulk), 0.0,
                        sd / np.sqrt(np.nan_to_num(self.diagnostics.ess_bulk, nan=1.0)))

    def interval(self, probability: float = 0.9) -> np.ndarray:
        """Central credible interval of each constant, shape (5, 2)."""
        if not 0.0 < probability < 1.0:
            raise ValueError(f"probability must be in (0, 1); got {probability!r}")
        tail = 0.5 * (1.0 - probability)
        return np.quantile(self.draws, [tail, 1.0 - tail], axis=0).T

    def thinned(self, count: int) -> np.ndarray:
        """``count`` pooled draws of θ, evenly spaced (all of them when fewer), (count, 5)."""
        check_positive_int("draws", count)
        flat = self.flat_log_draws
        index = np.unique(np.linspace(0, flat.shape[0] - 1, min(count, flat.shape[0]))
                          .round().astype(int))
        return flat[index]

    def directions(self) -> list[DirectionCheck]:
        """Along each eigen-direction of the fit's H: data, prior and posterior spread."""
        ident = self.fit.identifiability
        free = list(self.free)
        P = np.diag(1.0 / self.prior.sd_log[free] ** 2)
        x = self.flat_log_draws[:, free]
        checks = []
        for k in range(ident.eigenvectors.shape[1]):
            v = ident.eigenvectors[:, k]
            lam = max(float(ident.eigenvalues[k]), 0.0) if np.isfinite(
                ident.direction_errors[k]) else 0.0
            pi = float(v @ P @ v)
            checks.append(DirectionCheck(
                direction=v, text=describe_direction(v, ident.names),
                data_sd=float(ident.direction_errors[k]), prior_sd=pi ** -0.5,
                posterior_sd=float(np.std(x @ v, ddof=1)), prior_share=pi / (lam + pi)))
        return checks

    def prior_dominated(self) -> list[DirectionCheck]:
        """The directions where the prior, not the data, sets the posterior."""
        return [d for d in self.directions() if d.prior_share > PRIOR_SHARE]

    def summary(self) -> str:
        """Posterior means, 90 % intervals, the optimum, diagnostics and prior-set directions."""
        d = self.diagnostics
        lines = [f"posterior (NUTS, {self.num_chains} chains × {self.num_samples} draws after "
                 f"{self.num_warmup} warm-up, {_model_label(self.grid)})"]
        low, high = self.interval(0.9).T
        mean = np.exp(self.log_mean)
        for k, name in enumerate(CONSTANT_NAMES):
            if name in self.fixed:
                lines.append(f"  {name:10s} = {mean[k]:.6g} (fixed)")
                continue
            lines.append(f"  {name:10s} median {np.median(self.draws[:, k]):.5g}, 90% "
                         f"[{low[k]:.5g}, {high[k]:.5g}]; fit {self.fit.constants[k]:.5g} ± "
                         f"{self.fit.standard_errors[k]:.3g}")
        # sample_posterior refuses a fit on another grid: the fit column is the sampler's
        lines.append(f"  ('fit': the optimum and its standard errors on the sampler's "
                     f"model, {_model_label(self.grid)})")
        lines.append("diagnostics:")
        lines.append(d.table())
        for check in self.prior_dominated():
            what = "the data say nothing along it" if not np.isfinite(check.data_sd) else \
                f"the data alone give sd {check.data_sd:.3g}"
            lines.append(f"  prior-dominated: {check.text} — {what}; posterior sd "
                         f"{check.posterior_sd:.3g} vs the prior's {check.prior_sd:.3g} along "
                         f"it (prior share {check.prior_share:.2f}): there the posterior "
                         "follows the prior")
        return "\n".join(lines)

    def record(self) -> dict:
        """A JSON-ready summary (no draws)."""
        low, high = self.interval(0.9).T
        low50, high50 = self.interval(0.5).T
        d = self.diagnostics
        return {
            "constants": {name: {
                "fixed": name in self.fixed, "median": float(np.median(self.draws[:, k])),
                "mean_log": float(self.log_mean[k]), "interval_50": [low50[k], high50[k]],
                "interval_90": [low[k], high[k]], "prior_median": self.prior.median[k],
                "prior_log_width": self.prior.log_width[k], "fit": self.fit.constants[k],
                "fit_standard_error": self.fit.standard_errors[k]}
                for k, name in enumerate(CONSTANT_NAMES)},
            "log_covariance": self.log_covariance, "names": list(LOG_NAMES),
            "diagnostics": {"rhat": d.rhat, "ess_bulk": d.ess_bulk, "ess_tail": d.ess_tail,
                            "divergences": d.divergences, "mean_steps": d.mean_steps,
                            "acceptance": d.acceptance, "step_size": d.step_size,
                            "passed": d.passed, "problems": list(d.problems)},
            "prior_dominated": [{"direction": c.text, "posterior_sd": c.posterior_sd,
                                 "prior_sd": c.prior_sd, "data_sd": c.data_sd,
                                 "prior_share": c.prior_share} for c in self.prior_dominated()],
            "num_chains": self.num_chains, "num_samples": self.num_samples,
            "num_warmup": self.num_warmup,
            "grid": ([self.grid.num_x, self.grid.num_z] if isinstance(self.grid, Grid)
                     else dataclasses.asdict(self.grid)),
            "seed": self.seed, "seconds": self.seconds,
        }
