"""What the data determine: curvature at the optimum, its eigen-directions, error bars.

Near the optimum θ* of ℓ = ½ Σ r² (θ = log-constants), the Gauss–Newton matrix

    H = Jᵀ J,    J = ∂r/∂θ  (residuals in units of their uncertainties)

is the curvature of ℓ and, for Gaussian errors, the Fisher information: the covariance of the
estimate is Σ = H⁻¹ (times the reduced χ² when the stated uncertainties are only relative).
Its eigen-decomposition H = Σ_k λ_k v_k v_kᵀ says what is determined: along v_k the standard
error is 1/√λ_k (in log units, ≈ a relative error). A λ_k at rounding level (≤ rcond · λ_max)
is a direction the data cannot see at all — with concentrations only, v = (2, 1, 0, 3, 0)/√14
in (log C_S, log C_δ, log β_δ, log C_D, log β_D), because (C_S, C_δ, C_D) → (a² C_S, a C_δ,
a³ C_D) changes no concentration (``docs/model.md``). Constants with a component along such a
direction get an infinite standard error; the covariance is the pseudo-inverse on the rest.

A derived quantity g(θ) (I_d at a condition, a critical fill rate, ...) has, by the delta
method, var g = ∇gᵀ Σ ∇g. It is finite even on a ridge when ∇g ⟂ the undetermined
directions — as it is for I_d, which depends on the constants only through Λ and Pe.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._constants import CONSTANT_NAMES
from .._kinematics import dimensionless, kinematics
from .._solve import intensity
from .._table import check_table_domain, read_intensity
from .._validate import check_range
from ._loss import TabulatedModel, constants_from_log

LOG_NAMES = tuple(f"log {name}" for name in CONSTANT_NAMES)

RCOND = 1e-10
"""Eigenvalues below RCOND · λ_max are rounding: those directions are undetermined."""

POOR_LOG_ERROR = 0.25
"""A direction whose standard error exceeds this (in log units, ≈ ±25 %) is poorly determined."""


class Identifiability(NamedTuple):
    """Curvature analysis at the optimum, in the space of the free log-constants.

    Attributes:
        names: the free parameters, e.g. ``("log C_S", ..., "log beta_D")``.
        gauss_newton: H = JᵀJ, shape (n, n).
        eigenvalues: λ_k of H, ascending, shape (n,).
        eigenvectors: v_k as columns, shape (n, n) (sign: largest component positive).
        direction_errors: 1/√λ_k, the standard error along each v_k (log units; inf when
            undetermined).
        undetermined: the columns v_k with λ_k ≤ rcond · λ_max, shape (n, k0).
        poorly_determined: the columns v_k whose standard error exceeds ``POOR_LOG_ERROR``
            (undetermined ones included), shape (n, k1).
        rank: number of determined directions.
        covariance: Σ of the free log-constants, the pseudo-inverse on the determined
            subspace (scaled by ``scale``), shape (n, n).
        standard_errors: √Σ_ii, inf for a parameter with a component along an undetermined
            direction, shape (n,).
        correlations: Σ_ij / √(Σ_ii Σ_jj) (NaN where undetermined), shape (n, n).
        scale: the factor applied to H⁻¹ (1, or the reduced χ²).
    """

    names: tuple
    gauss_newton: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    direction_errors: np.ndarray
    undetermined: np.ndarray
    poorly_determined: np.ndarray
    rank: int
    covariance: np.ndarray
    standard_errors: np.ndarray
    correlations: np.ndarray
    scale: float

    @property
    def determined(self) -> bool:
        """True when every free parameter is determined by the data (full rank)."""
        return self.rank == len(self.names)


def describe_direction(vector, names) -> str:
    """A direction as text, e.g. ``"0.535 log C_S + 0.267 log C_delta + 0.802 log C_D"``."""
    vector = np.asarray(vector, float)
    terms = [(c, n) for c, n in zip(vector, names, strict=True) if abs(c) >= 5e-3]
    text = " ".join(f"{'-' if c < 0 else '+'} {abs(c):.3f} {n}" for c, n in terms)
    return text[2:] if text.startswith("+ ") else text


def analyze(jacobian, residuals, names, *, scale_by_chi2=False, rcond=RCOND,
            poor_log_error=POOR_LOG_ERROR) -> Identifiability:
    """Eigen-analysis and covariance from the residual Jacobian at the optimum.

    Args:
        jacobian: J = ∂r/∂θ_free, shape (P, n).
        residuals: r at the optimum, shape (P,).
        names: names of the n free parameters.
        scale_by_chi2: multiply H⁻¹ by χ²/(P − rank) (for uncertainties known only up to a
            common factor); by default the stated uncertainties are taken as absolute.
        rcond: relative eigenvalue threshold of the undetermined directions.
        poor_log_error: standard error (log units) above which a direction is poorly
            determined.
    """
    J = np.asarray(jacobian, float)
    r = np.asarray(residuals, float)
    H = J.T @ J
    eigenvalues, eigenvectors = np.linalg.eigh(0.5 * (H + H.T))
    flip = np.sign(eigenvectors[np.argmax(np.abs(eigenvectors), axis=0), np.arange(len(names))])
    eigenvectors = eigenvectors * np.where(flip == 0, 1.0, flip)
    largest = max(float(eigenvalues[-1]), 0.0)
    null = eigenvalues <= rcond * largest if largest > 0 else np.ones(len(names), bool)
    rank = int(np.sum(~null))
    chi2 = float(r @ r)
    dof = r.size - rank
    scale = chi2 / dof if (scale_by_chi2 and dof > 0) else 1.0
    with np.errstate(divide="ignore"):
        direction_errors = np.where(null, np.inf, 1.0 / np.sqrt(np.where(null, 1.0, eigenvalues)))
    kept = eigenvectors[:, ~null]
    covariance = scale * (kept / eigenvalues[~null]) @ kept.T
    leaks = np.max(np.abs(eigenvectors[:, null]), axis=1) if np.any(null) \
        else np.zeros(len(names))
    undetermined_parameter = leaks > 1e-6
    standard_errors = np.where(undetermined_parameter, np.inf, np.sqrt(np.diag(covariance)))
    with np.errstate(divide="ignore", invalid="ignore"):
        sd = np.sqrt(np.diag(covariance))
        correlations = covariance / np.outer(sd, sd)
    correlations[undetermined_parameter, :] = np.nan
    correlations[:, undetermined_parameter] = np.nan
    return Identifiability(
        names=tuple(names), gauss_newton=H, eigenvalues=eigenvalues, eigenvectors=eigenvectors,
        direction_errors=direction_errors, undetermined=eigenvectors[:, null],
        poorly_determined=eigenvectors[:, direction_errors > poor_log_error], rank=rank,
        covariance=covariance, standard_errors=standard_errors, correlations=correlations,
        scale=scale,
    )


def delta_method(gradient, identifiability: Identifiability, *, tolerance=1e-6):
    """Standard deviation of g from ∇g (shape (..., n) over the free log-constants).

    var g = ∇gᵀ Σ ∇g; infinite where ∇g has a component (relative to |∇g|) above
    ``tolerance`` along an undetermined direction.
    """
    G = np.asarray(gradient, float)
    variance = np.einsum("...i,ij,...j->...", G, identifiability.covariance, G)
    std = np.sqrt(np.maximum(variance, 0.0))
    if identifiability.undetermined.shape[1]:
        along = np.max(np.abs(G @ identifiability.undetermined), axis=-1)
        size = np.linalg.norm(G, axis=-1)
        std = np.where(along > tolerance * np.maximum(size, np.finfo(float).tiny), np.inf, std)
    return std


@functools.partial(jax.jit, static_argnames=("function",))
def _value_and_jacobian(theta, args, *, function):
    def wrapped(t):
        value = jnp.asarray(function(constants_from_log(t), *args))
        return value, value

    jacobian, value = jax.jacfwd(wrapped, has_aux=True)(theta)
    return value, jacobian


def propagate_uncertainty(result, function, *args):
    """Value and delta-method standard deviation of ``function(constants, *args)``.

        σ(g)² = ∇_θ gᵀ Σ ∇_θ g,   θ the fitted log-constants, Σ their covariance

    Args:
        result: a :class:`~segjax.fitting.FitResult` (its optimum and covariance are used).
        function: a differentiable map (:class:`ScalingConstants`, *args) → array (...). Pass
            a module-level function (it is a static argument: a new lambda compiles anew).
        args: array arguments (conditions, pytrees), passed through unchanged.

    Returns:
        ``(value, std)``, NumPy arrays of the output shape; std is inf where the output
        depends on a direction the data left undetermined.
    """
    value, jacobian = _value_and_jacobian(jnp.asarray(result.theta), args, function=function)
    gradient = np.asarray(jacobian)[..., list(result.free)]
    return np.asarray(value), delta_method(gradient, result.identifiability)


def _intensity_at(constants, d_s, d_l, q, L, c0, grid):
    lam, pe = dimensionless(d_s, d_l, q, L, constants)
    if isinstance(grid, TabulatedModel):
        return read_intensity(lam, pe, c0)
    return intensity(lam, pe, c0=c0, grid=grid, warn=False)


def intensity_uncertainty(result, d_s, d_l, q, L, *, c0=0.5, grid=None):
    """I_d at any condition with its standard deviation from the fit's covariance.

        σ(I_d)² = ∇_θ I_dᵀ Σ ∇_θ I_d   (delta method; θ = free log-constants)

    Args:
        result: a :class:`~segjax.fitting.FitResult`.
        d_s, d_l: particle diameters, m; q: 2D flow rate, m²/s; L: layer length, m (arrays
            broadcast).
        c0: feed concentration of the small particles.
        grid: the discretisation (default: the grid the fit used).

    Returns:
        ``(I_d, std)``, NumPy arrays of the broadcast shape.
    """
    from ._result import FitResult  # here: _result imports this module

    if not isinstance(result, FitResult):
        raise ValueError(f"result must be a FitResult (what segjax.fitting.fit returns); got "
                         f"{result!r}")
    grid = result.grid if grid is None else grid
    arrays = [jnp.asarray(a, dtype=float) for a in (d_s, d_l, q, L, c0)]
    _check_conditions(*arrays[:4])
    check_range("c0", arrays[4], low=0.0, high=1.0)  # open: NaN with σ = 0 before
    shape = jnp.broadcast_shapes(*(a.shape for a in arrays))
    flat = tuple(jnp.broadcast_to(a, shape).reshape(-1) for a in arrays)
    if isinstance(grid, TabulatedModel):  # the conditions inside the table, by name
        lam, pe = dimensionless(*flat[:4], result.constants)
        try:
            check_table_domain(np.asarray(lam), np.asarray(pe), np.asarray(flat[4]))
        except ValueError as error:
            raise ValueError(f"a condition is outside the table of the fit's model at the "
                             f"fitted constants: {error}") from None
    value, std = propagate_uncertainty(result, _INTENSITY[grid], *flat)
    return value.reshape(shape), std.reshape(shape)


class _IntensityFunctions(dict):
    """One hashable function per grid, so that a repeated query compiles once."""

    def __missing__(self, grid):
        def function(constants, d_s, d_l, q, L, c0):
            return _intensity_at(constants, d_s, d_l, q, L, c0, grid)

        self[grid] = function
        return function


_INTENSITY = _IntensityFunctions()


def _check_conditions(d_s, d_l, q, L):
    kinematics(d_s, d_l, q)  # validates sizes and q (ValueError naming the parameter)
    dimensionless(d_s, d_l, q, L)
