"""Posterior predictive: what the draws of the constants say about deposits, I_d and the
critical fill rate, and the probability that a fill comes out mixed.

For a prediction g (a deposit c(x, −1), I_d at a condition, the critical rise velocity v_r*)
the posterior predictive distribution of the *model* value is that of g(θ_j) over draws θ_j of
the posterior; bands are its quantiles (observation noise not added). Where the delta method
gives g(θ*) ± √(∇gᵀ Σ ∇g), the draws need no linearisation and no finite covariance: on a
ridge the draws spread along it as the prior allows, and a g that does not depend on the ridge
(I_d: only through Λ and Pe) stays sharp.

The mixing probability of a fill at control parameters u is

    P(mixed | y) = P(I_d(u; θ) < level | y) ≈ (1/n) Σ_j 1[I_d(u; θ_j) < level],

with Monte-Carlo standard error √(P(1 − P)/n) for n (thinned, nearly independent) draws.
:func:`mixing_probability_map` evaluates it over two control parameters: the draws × points
(Λ, Pe) go to the phase map's chunked, sharded solver (``segjax._phase.solve_points``), so
the map compiles once per grid and chunk size and runs across devices (and, under
``jax.distributed``, across hosts) as a phase map does.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._constants import GRAVITY, ScalingConstants
from .._controls import MapAxes, axis_values, groups, make_setup
from .._critical import critical_rise_velocity
from .._grid import Grid
from .._intensity import MIXED_THRESHOLD
from .._kinematics import DEFAULT_HEAP_ANGLE_DEG, dimensionless
from .._phase import DEFAULT_CHUNK_SIZE, solve_points
from .._solve import intensity as solve_intensity
from .._table import check_table_domain, model_or_grid, read_intensity
from .._validate import check_range
from ._data import ObservationSet
from ._loss import TabulatedModel, build_problem, constants_from_log, predictions
from ._report import _curve, _intensity_template

DRAW_CHUNK = 32
"""Draws evaluated per compiled call of the predictive curves (the last chunk is padded)."""

BAND = (0.05, 0.5, 0.95)
"""Default quantiles of a predictive band: the median and the central 90 %."""

@functools.partial(jax.jit, static_argnames=("grid",))
def _curves_chunk(thetas, problem, *, grid):
    return jax.vmap(lambda t: predictions(constants_from_log(t), problem, grid))(thetas)


@functools.partial(jax.jit, static_argnames=("grid",))
def _intensity_chunk(thetas, d_s, d_l, q, L, c0, *, grid):

    def one(theta):
        lam, pe = dimensionless(d_s, d_l, q, L, constants_from_log(theta))
        if isinstance(grid, TabulatedModel):  # NaN where a draw leaves the table's domain
            return read_intensity(lam, pe, c0)
        return solve_intensity(lam, pe, c0=c0, grid=grid, warn=False)

    return jax.vmap(one)(thetas)


def _over_draws(function, thetas, *args, **options):
    """``function`` on chunks of DRAW_CHUNK draws (padded with the last), concatenated."""
    n = thetas.shape[0]
    padded = np.concatenate([thetas, np.repeat(thetas[-1:], -n % DRAW_CHUNK, axis=0)])
    pieces = [np.asarray(function(jnp.asarray(padded[k:k + DRAW_CHUNK]), *args, **options))
              for k in range(0, padded.shape[0], DRAW_CHUNK)]
    return np.concatenate(pieces)[:n]


def predictive_curves(posterior, sets: list[ObservationSet], *, draws: int = 200,
                      probabilities=BAND, intensity_cases: dict | None = None):
    """Predictive bands of the model on dense curves for each set, and I_d draws at cases.

    Args:
        posterior: a :class:`Posterior`.
        sets: observation sets (their conditions; the curves run over x/L or the sweep).
        draws: posterior draws used (evenly thinned).
        probabilities: the quantiles of each band.
        intensity_cases: name → (d_s, d_l, q, L) (SI) for I_d draws.

    Returns:
        ``(curves, cases)``: name → (x, quantiles (len(probabilities), n)) per set (x is None
        for a single number), and name → the I_d of every draw, shape (draws,).
    """
    check_range("probabilities", probabilities, low=0.0, high=1.0, low_open=False,
                high_open=False, unit="(quantiles)")
    cases = intensity_cases or {}
    templates = [_curve(s) for s in sets]
    extra = [_intensity_template(f"case:{name}", *map(float, condition))
             for name, condition in cases.items()]
    problem, layout = build_problem(templates + extra, posterior.grid)
    values = _over_draws(_curves_chunk, posterior.thinned(draws), problem, grid=posterior.grid)
    where = dict(zip(layout.names, layout.slices, strict=True))
    curves = {t.name: (t.x, np.quantile(values[:, where[t.name]], probabilities, axis=0))
              for t in templates}
    found = {name: values[:, where[f"case:{name}"]][:, 0] for name in cases}
    return curves, found


def outside_table(posterior, d_s, d_l, q, L, c0=0.5) -> str | None:
    """Why conditions (SI) lie outside the table's domain at the posterior fit's constants
    (``check_table_domain``'s message), or None where they lie inside."""
    lam, pe = dimensionless(d_s, d_l, q, L, posterior.fit.constants)
    try:
        check_table_domain(np.asarray(lam), np.asarray(pe), np.asarray(c0))
    except ValueError as error:
        return str(error)
    return None


def intensity_draws(posterior, d_s, d_l, q, L, *, c0=0.5, draws: int = 200,
                    grid: Grid | None = None) -> np.ndarray:
    """I_d at conditions (d_s, d_l in m, q in m²/s, L in m; broadcast) for each of ``draws``
    posterior draws: shape (draws, *broadcast shape). Default grid: the posterior's (for a
    posterior on the table, I_d off the table: the conditions must lie in its domain at the
    fit's constants, and a draw that leaves it gives NaN there)."""
    grid = posterior.grid if grid is None else grid
    arrays = [np.asarray(a, float) for a in (d_s, d_l, q, L, c0)]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    flat = [jnp.asarray(np.broadcast_to(a, shape).ravel()) for a in arrays]
    dimensionless(*flat[:4])  # checks the conditions (ValueError naming the parameter)
    if isinstance(grid, TabulatedModel) and (outside := outside_table(posterior, *flat)):
        raise ValueError(f"the posterior's model is the table and these conditions lie "
                         f"outside it at the fit's constants: {outside}; pass "
                         "grid=segjax.Grid(...) to solve them")
    values = _over_draws(_intensity_chunk, posterior.thinned(draws), *flat, grid=grid)
    return values.reshape((-1,) + shape)


class CriticalRateDistribution(NamedTuple):
    """The posterior distribution of v_r* (m/s) at each condition, against the delta method.

    Attributes:
        samples: v_r* per draw, shape (draws, ...); NaN where I_d does not cross the level.
        median, lower, upper: the posterior median and central 90 % interval of the draws
            that cross the level (conditional on a crossing: see ``no_crossing``).
        delta_value, delta_lower, delta_upper: v_r* at the fit's optimum and its delta-method
            band value · exp(∓1.645 σ(ln v_r*)), the same 90 % (Gaussian in ln v_r*).
        no_crossing: the fraction of draws whose I_d does not cross the level within the
            bracket (NaN samples), shape ``...``; where it is not 0 the quantiles above are
            those of the other draws only.
    """

    samples: np.ndarray
    median: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    delta_value: np.ndarray
    delta_lower: np.ndarray
    delta_upper: np.ndarray
    no_crossing: np.ndarray


def critical_rate_distribution(posterior, d_s, d_l, L, level=MIXED_THRESHOLD, *, draws: int = 200,
                               grid: Grid | None = None, **options) -> CriticalRateDistribution:
    """Distribution of :func:`segjax.critical_rise_velocity` over posterior draws.

    All draws × conditions are solved as one batch of root finds (the constants are array
    leaves of the solver: one compilation). ``options`` go to ``critical_rise_velocity``
    (alpha_deg, c0, bracket, tolerance, ...). Default grid: the posterior's (for a posterior
    on the table, root finds on the table: ``critical_rise_velocity(..., grid="table")``).
    """
    grid = posterior.grid if grid is None else grid
    arrays = [np.asarray(a, float) for a in (d_s, d_l, L, level)]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    flat = [np.broadcast_to(a, shape).ravel() for a in arrays]
    thetas = posterior.thinned(draws)
    n, m = thetas.shape[0], flat[0].size
    constants = ScalingConstants(*np.repeat(np.exp(thetas), m, axis=0).T)
    tiled = [np.tile(a, n) for a in flat]
    rate = critical_rise_velocity(*tiled, constants=constants, grid=grid, **options)
    samples = rate.value.reshape((n,) + shape)
    fit = posterior.fit
    central = critical_rise_velocity(*flat, constants=fit.constants, grid=grid,
                                     covariance=fit.covariance, covariance_space="log",
                                     **options)
    z = 1.6448536269514722
    sigma = np.log(central.upper / central.value)
    with np.errstate(all="ignore"):
        median, lower, upper = (np.nanquantile(samples, p, axis=0) for p in (0.5, 0.05, 0.95))
    return CriticalRateDistribution(
        samples=samples, median=median, lower=lower, upper=upper,
        delta_value=central.value.reshape(shape),
        delta_lower=(central.value * np.exp(-z * sigma)).reshape(shape),
        delta_upper=(central.value * np.exp(z * sigma)).reshape(shape),
        no_crossing=np.mean(np.isnan(samples), axis=0))


@dataclasses.dataclass(frozen=True)
class MixingMap(MapAxes):
    """P(I_d < level) over two control parameters. Arrays have shape (len(y), len(x)).

    Attributes:
        x_name, y_name, x, y: the axes (names of ``segjax.phase_map``; SI values).
        probability: the posterior probability that the fill is mixed, P(I_d < level).
        standard_error: its Monte-Carlo error √(P(1 − P)/n).
        intensity: I_d quantiles (5 %, 50 %, 95 %) over the draws, shape (3, len(y), len(x)).
        level: the I_d level; num_draws: n.
    """

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    probability: np.ndarray
    standard_error: np.ndarray
    intensity: np.ndarray
    level: float
    num_draws: int



def mixing_probability_map(posterior, x_name: str, x_values, y_name: str, y_values, *,
                           level=MIXED_THRESHOLD, draws: int = 100, d_s=None, d_l=None,
                           d_mean=None, R=None, v_r=None, q=None, m_dot=None, L=None, rho=None,
                           f=None, T=None, W=None, alpha_deg=DEFAULT_HEAP_ANGLE_DEG, g=GRAVITY,
                           c0=0.5, grid: Grid | str | None = None, chunk_size=DEFAULT_CHUNK_SIZE,
                           devices=None, progress=True) -> MixingMap:
    """The probability that a fill is mixed, P(I_d < level | data), over two parameters.

    The axes and fixed parameters are those of :func:`segjax.phase_map` (e.g. ``"v_r"`` and
    ``"L"`` with ``d_s``, ``d_l`` fixed). Every draw's constants map every point to (Λ, Pe);
    the draws × points are solved in chunks of ``chunk_size``, sharded over ``devices``.
    Default grid: ``Grid()`` (the forward model's, with the safeguard that keeps sharp fronts
    bounded), or for a posterior on the table ``"table"``: I_d read off the tabulated
    intensity where a draw puts a point inside its domain, solved on ``Grid()`` elsewhere
    (``segjax.phase_map(..., table=True)``).
    """
    if not (isinstance(level, (int, float)) and 0.0 < level < 1.0):
        raise ValueError(f"level must be a number in (0, 1); got {level!r}")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"draws must be an integer >= 1; got {draws!r}")
    fixed = dict(d_s=d_s, d_l=d_l, d_mean=d_mean, R=R, v_r=v_r, q=q, m_dot=m_dot, L=L)
    table = isinstance(posterior.grid if grid is None else model_or_grid(grid), TabulatedModel)
    setup = make_setup((x_name, y_name), fixed, feed=dict(rho=rho, f=f, T=T, W=W),
                       alpha_deg=alpha_deg, constants=None, g=g, c0=c0,
                       grid=Grid() if grid is None or table else grid, chunk_size=chunk_size,
                       devices=devices)
    setup = dataclasses.replace(setup, table=table)
    x, y = axis_values(x_name, x_values), axis_values(y_name, y_values)
    xx, yy = np.meshgrid(x, y)
    thetas = posterior.thinned(draws)
    lam, pe = zip(*(groups(dataclasses.replace(setup, constants=constants_from_log(t)),
                           {x_name: xx, y_name: yy}) for t in np.asarray(thetas)), strict=True)
    values, _ = solve_points(setup, np.stack(lam), np.stack(pe), progress=progress,
                             description=f"P(mixed)({x_name}, {y_name})")
    values = values.reshape((thetas.shape[0],) + xx.shape)
    probability = np.mean(values < level, axis=0)
    n = thetas.shape[0]
    return MixingMap(x_name=x_name, y_name=y_name, x=x, y=y, probability=probability,
                     standard_error=np.sqrt(probability * (1.0 - probability) / n),
                     intensity=np.quantile(values, BAND, axis=0), level=float(level),
                     num_draws=n)
