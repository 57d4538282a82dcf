"""Priors of the five scaling constants: independent log-normals, stated and checkable.

Each constant c_k gets a log-normal prior: ln c_k ~ N(ln m_k, s_k²), with median m_k and
log-width s_k (the standard deviation of ln c_k, so that c_k lies within m_k · e^{∓s_k} with
68 % probability and within m_k · e^{∓1.96 s_k} with 95 %). In the sampled log-constants
θ = ln c the log-density is

    ln p(θ) = −½ Σ_k ((θ_k − ln m_k)/s_k)² + const.

The default (:func:`default_priors`) is weakly informative: medians at the paper's values
(C_S = 0.26, C_δ = 4.10, β_δ = 0.35, C_D = 0.055, β_D = 1.42) and s_k = 1 for every constant,
i.e. a factor e ≈ 2.7 either way at one standard deviation and a factor ≈ 7 at two. It keeps
a constant physical (positive, within an order of magnitude of the DEM calibration) and is
wide against what any data set of a few profiles determines (|S|, δ or D data fix their
constants to a few per cent). Along a direction that the data do not see at all — the ridge
(C_S, C_δ, C_D) → (a² C_S, a C_δ, a³ C_D) of concentration data — the posterior is this
prior restricted to the ridge, and the posterior report says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from statistics import NormalDist
from typing import NamedTuple

import numpy as np

from .._constants import CONSTANT_NAMES, PAPER_CONSTANTS, ScalingConstants

DEFAULT_LOG_WIDTH = 1.0
"""s_k of the default prior: one standard deviation of ln c_k (a factor e ≈ 2.7)."""


class LogNormalPrior(NamedTuple):
    """Independent log-normal priors: ln c_k ~ N(ln median_k, log_width_k²).

    Attributes:
        median: the prior medians, a :class:`ScalingConstants` (dimensionless).
        log_width: standard deviations of ln c_k, a :class:`ScalingConstants` of numbers > 0.
    """

    median: ScalingConstants
    log_width: ScalingConstants

    @property
    def mean_log(self) -> np.ndarray:
        """ln median_k, shape (5,)."""
        return np.log(np.array(self.median, float))

    @property
    def sd_log(self) -> np.ndarray:
        """s_k, shape (5,)."""
        return np.array(self.log_width, float)

    def interval(self, probability: float = 0.9) -> np.ndarray:
        """The central prior interval of each constant, shape (5, 2)."""
        z = NormalDist().inv_cdf(0.5 + 0.5 * probability)
        return np.exp(self.mean_log[:, None] + np.outer(self.sd_log, [-z, z]))

    def describe(self) -> str:
        """One line per constant: median and width."""
        return "\n".join(f"  {n:10s} ~ LogNormal(median {m:.4g}, log-width {s:.3g})"
                         for n, m, s in zip(CONSTANT_NAMES, self.median, self.log_width,
                                            strict=True))


def default_priors(log_width: float = DEFAULT_LOG_WIDTH) -> LogNormalPrior:
    """The default prior: medians at the paper's constants, log-width ``log_width`` (all)."""
    _check_width("log_width", log_width)
    return LogNormalPrior(PAPER_CONSTANTS, ScalingConstants(*(float(log_width),) * 5))


def resolve_priors(priors) -> LogNormalPrior:
    """A :class:`LogNormalPrior` from ``priors``:

    - None: :func:`default_priors`;
    - a :class:`LogNormalPrior`: as given (checked);
    - a mapping name → (median, log_width) for some constants, e.g.
      ``{"C_delta": (4.1, 0.1)}``: those replace the defaults, the others keep them.

    Raises:
        ValueError: naming the constant and the value, for an unknown name, a median that is
            not a finite number > 0 or a width that is not a finite number > 0.
    """
    if priors is None:
        return default_priors()
    if isinstance(priors, LogNormalPrior):
        items = zip(CONSTANT_NAMES, zip(priors.median, priors.log_width, strict=True),
                    strict=True)
    elif isinstance(priors, Mapping):
        items = priors.items()
    else:
        raise ValueError("priors must be None, a LogNormalPrior or a mapping name → (median, "
                         f"log_width); got {priors!r}")
    base = default_priors()
    median, width = dict(base.median._asdict()), dict(base.log_width._asdict())
    for name, spec in items:
        if name not in CONSTANT_NAMES:
            raise ValueError(f"priors names a constant that does not exist: {name!r} "
                             f"(valid: {', '.join(CONSTANT_NAMES)})")
        try:
            m, s = (float(v) for v in spec)
        except (TypeError, ValueError) as error:
            raise ValueError(f"priors[{name!r}] must be a pair (median, log_width); "
                             f"got {spec!r}") from error
        if not (math.isfinite(m) and m > 0):
            raise ValueError(f"priors[{name!r}] median must be a finite number > 0; got {m!r}")
        _check_width(f"priors[{name!r}] log_width", s)
        median[name], width[name] = m, s
    return LogNormalPrior(ScalingConstants(**median), ScalingConstants(**width))


def _check_width(what, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be a finite number > 0 (a standard deviation of ln c); "
                         f"got {value!r}")
