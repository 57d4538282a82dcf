"""The outcome of a fit: constants, their errors and correlations, residuals and history.

Standard errors come from the curvature at the optimum (``_identifiability``): in log-constants
θ = log c the covariance is Σ = (JᵀJ)⁺, and for the constants themselves, to first order,
σ(c_k) = c_k σ(θ_k) and cov(c) = diag(c) Σ diag(c).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._constants import CONSTANT_NAMES, ScalingConstants
from .._grid import Grid
from ._identifiability import Identifiability, describe_direction


@dataclasses.dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit`.

    Attributes:
        constants: the fitted :class:`ScalingConstants`.
        standard_errors: their standard errors (same units; 0 for a fixed constant, inf for
            one along an undetermined direction).
        correlations: correlation matrix of the five log-constants (NaN rows for fixed or
            undetermined ones), shape (5, 5).
        covariance: covariance of the five log-constants (zero rows for fixed ones).
        loss: final ℓ = ½ χ².
        chi2, dof, reduced_chi2: χ² = Σ r², P − rank, and χ²/dof.
        residuals: per observation set, (m_i − y_i)/σ_i at the optimum.
        predictions: per observation set, the model values m_i (SI units).
        history: ``"loss"`` (n,), ``"gradient_norm"`` (n,), ``"constants"`` (n, 5) per step.
        identifiability: the curvature analysis (:class:`Identifiability`).
        theta: the five log-constants at the optimum.
        free: indices of the fitted constants; fixed: names of the held ones.
        initial: the starting constants; optimizer, gradient, steps, converged, seed: how it ran.
        grid: the discretisation the model was solved on (with ``grid="table"``, a
            ``TabulatedModel`` naming the table's solver fingerprint: nothing was solved).
        observation_names: the sets, in the order of the residual vector.
        unresolved_conditions, solved_conditions: of the conditions solved by the march, how
            many the grid did not resolve at the optimum (``SolveStatus.resolved``: cell
            Péclet > 2, a backward-Euler fallback, a deposit jump above its limit between x
            stations, or Newton not converged) — a finer grid should then be checked. With
            ``grid="refined"``: how many did not reach the refinement's tolerances (estimated
            I_d error 1e-3, deposit 2e-3 in L1) at the optimum even on the ladder's top grid
            — the status of those grids is conservative where Λ·Pe ≳ 100, and the
            refinement's estimate is what vouches there.
        grid_selection: with ``grid="refined"``, how the grids were chosen; with
            ``grid="table"``, that I_d came off the table (None where the grid was given).
        condition_grids: with ``grid="refined"``, the grid of each solved condition (deposit
            sets first, then each I_d point, in the order of the observation sets); ``grid``
            is then the finest of them. None where the grid was given.
    """

    constants: ScalingConstants
    standard_errors: ScalingConstants
    correlations: np.ndarray
    covariance: np.ndarray
    loss: float
    chi2: float
    dof: int
    reduced_chi2: float
    residuals: dict
    predictions: dict
    history: dict
    identifiability: Identifiability
    theta: np.ndarray
    free: tuple
    fixed: tuple
    initial: ScalingConstants
    optimizer: str
    gradient: str
    steps: int
    converged: bool
    seed: int
    grid: Grid
    observation_names: tuple
    unresolved_conditions: int = 0
    solved_conditions: int = 0
    grid_selection: str | None = None
    condition_grids: tuple | None = None

    @property
    def covariance_of_constants(self) -> np.ndarray:
        """Covariance of the constants themselves, diag(c) Σ diag(c) (first order)."""
        c = np.array(self.constants)
        return self.covariance * np.outer(c, c)

    @property
    def determined(self) -> bool:
        """True when the data determine every fitted constant."""
        return self.identifiability.determined

    def summary(self) -> str:
        """A few lines: constants ± standard errors, χ², the poorly determined directions."""
        lines = [f"fit ({self.optimizer}, {self.steps} steps, "
                 f"{'converged' if self.converged else 'NOT converged'}): "
                 f"chi2 = {self.chi2:.4g}, dof = {self.dof}, chi2/dof = "
                 + (f"{self.reduced_chi2:.3g}" if self.dof > 0 else
                    "undefined (as many determined combinations as data)")]
        for name, value, error in zip(CONSTANT_NAMES, self.constants, self.standard_errors,
                                      strict=True):
            note = " (fixed)" if name in self.fixed else ""
            lines.append(f"  {name:10s} = {value:.6g} ± {error:.3g}{note}")
        if self.grid_selection is not None:
            lines.append(f"  grid: {self.grid_selection}")
        elif self.unresolved_conditions:
            lines.append(f"  note: the grid ({self.grid.num_x}x{self.grid.num_z}) does not "
                         f"resolve {self.unresolved_conditions} of {self.solved_conditions} "
                         "solved conditions at the optimum; check with a finer grid")
        ident = self.identifiability
        for k in range(ident.poorly_determined.shape[1]):
            lines.append("  poorly determined: "
                         + describe_direction(ident.poorly_determined[:, k], ident.names))
        return "\n".join(lines)


def build_result(theta_all, free, spec, J, r, ident, layout, problem, history, **how):
    constants = np.exp(theta_all)
    n = len(CONSTANT_NAMES)
    covariance = np.zeros((n, n))
    covariance[np.ix_(free, free)] = ident.covariance
    correlations = np.full((n, n), np.nan)
    correlations[np.ix_(free, free)] = ident.correlations
    log_errors = np.zeros(n)
    log_errors[list(free)] = ident.standard_errors
    chi2 = float(r @ r)
    dof = int(r.size - ident.rank)
    sigma, observed = np.asarray(problem.sigma), np.asarray(problem.observed)
    full_history = np.array(history["theta"])
    return FitResult(
        constants=ScalingConstants(*map(float, constants)),
        standard_errors=ScalingConstants(*map(float, constants * log_errors)),
        correlations=correlations, covariance=covariance, loss=0.5 * chi2, chi2=chi2, dof=dof,
        reduced_chi2=chi2 / dof if dof > 0 else float("nan"),
        residuals={name: r[s] for name, s in zip(layout.names, layout.slices, strict=True)},
        predictions={name: observed[s] + sigma[s] * r[s]
                     for name, s in zip(layout.names, layout.slices, strict=True)},
        history={"loss": np.array(history["loss"]),
                 "gradient_norm": np.array(history["gradient_norm"]),
                 "constants": np.exp(full_history)},
        identifiability=ident, theta=theta_all, free=tuple(free), fixed=tuple(spec),
        observation_names=tuple(layout.names), **how,
    )
