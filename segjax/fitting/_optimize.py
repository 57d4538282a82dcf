"""The fit: minimise ℓ(θ) = ½ Σ r_i² over the log-constants with optax, then ask what is known.

    θ = log(C_S, C_δ, β_δ, C_D, β_D),   θ* = argmin ℓ(θ)   (``_loss``)

The optimiser is optax's Adam or L-BFGS (L-BFGS direction, a step clipped to ``MAX_STEP`` in
log units, and a backtracking Armijo line search on ℓ). Each step evaluates the residual
Jacobian J in forward mode (or ∇ℓ in reverse mode): ℓ = ½ rᵀr and ∇ℓ = Jᵀr. The loop runs on
the host (progress bar, history, stopping rule, line search) over two jitted functions that
compile once per grid and data shapes, not once per step, per fit or per value of the data:
the model's J (or ∇ℓ), and optax's update, which holds no model. The line search evaluates
its trials with the same compiled J, so the model is compiled once per fit, and an accepted
trial is the next step's evaluation.

Stopping rule: the Gauss–Newton decrement ½ ∇ℓᵀ H⁺ ∇ℓ (H = JᵀJ) — the decrease still
available, in units of χ² — falls below ``tolerance``; the estimate is then within
√(2 tolerance) standard errors of the optimum.

A ridge is never returned silently. When H has an undetermined direction (concentration data
alone: (2, 1, 0, 3, 0)/√14), the returned point is the one on the ridge nearest the initial
guess (the step from it is projected onto the determined subspace, which changes no residual),
the standard errors along the ridge are infinite, and an :class:`IdentifiabilityWarning` (or,
with ``on_ridge="raise"``, a ``ValueError``) names the direction and the remedies: δ, D or |S|
data, or ``fixed=...``.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import warnings
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from .._constants import CONSTANT_NAMES, ScalingConstants, check_constants
from .._grid import Grid
from .._kinematics import dimensionless
from .._table import check_table_domain, table_model
from .._validate import check_bool
from . import _grid_choice
from ._data import gather_sets
from ._grid_choice import REFINED, needed_levels
from ._identifiability import LOG_NAMES, analyze, describe_direction
from ._loss import GridGroups, build_problem, loss_and_gradient, residual_jacobian
from ._result import FitResult, build_result

TABLE = "table"
"""``fit(grid=TABLE)``: the model's I_d off :func:`segjax.tabulated_intensity`."""

OPTIMIZERS = ("lbfgs", "adam")
GRADIENTS = ("forward", "reverse")
MAX_STEP = 0.5
"""Largest L-BFGS step, in log units (a factor e^0.5 ≈ 1.65 on a constant)."""


class IdentifiabilityWarning(UserWarning):
    """The data leave a combination of the constants undetermined."""


@functools.cache
def make_optimizer(name: str, learning_rate: float | None = None):
    """The optax transformation for ``name`` (cached, so that it compiles once).

    For L-BFGS it gives the search direction only (L-BFGS, clipped to ``MAX_STEP``, scaled by
    −learning_rate); the step along it is chosen by :func:`_line_search` on the host.
    """
    if name == "adam":
        return optax.adam(0.05 if learning_rate is None else learning_rate)
    return optax.chain(
        optax.scale_by_lbfgs(memory_size=10),
        optax.clip_by_global_norm(MAX_STEP),
        optax.scale(-1.0 if learning_rate is None else -learning_rate),
    )


@functools.partial(jax.jit, static_argnames=("optimizer",))
def _update(theta, state, gradient, mask, *, optimizer):
    """One optax update on the log-constants: the proposed step (held ones, mask 0, get a
    zero gradient and a zero step) and the new state. It holds no model: nothing here
    compiles the march."""
    updates, state = optimizer.update(mask * gradient, state, theta)
    return mask * updates, state


ARMIJO = 1e-4
"""Sufficient decrease of the line search: accept α when ℓ(θ + α d) ≤ ℓ(θ) + ARMIJO α ∇ℓ·d."""
MAX_BACKTRACKS = 30
STALL_DECREMENT = 1e-3
"""Where the line search finds no decrease, the fit counts as converged if the Gauss–Newton
decrement is at most this (units of χ²: the estimate within √(2·10⁻³) ≈ 0.045 standard
errors of the optimum)."""


def _line_search(theta, value, g, direction, evaluate):
    """Backtracking Armijo search along ``direction`` from α = 1, halving α.

    Each trial is evaluated by ``evaluate`` (the fit's own compiled ℓ, ∇ℓ and J), and the
    accepted trial's evaluation is returned with it, so the next step needs none: the line
    search neither compiles a second copy of the model nor costs an extra solve when the
    full step is accepted (the usual case). A non-finite trial counts as too long a step.
    Returns ``(θ_new, evaluation, accepted)``; after ``MAX_BACKTRACKS`` halvings without
    sufficient decrease, the last trial with ``accepted`` False.
    """
    slope = float(np.dot(g, direction))
    if not slope < 0.0:  # not a descent direction (a stale curvature pair): use −∇ℓ
        direction = -g * (MAX_STEP / max(float(np.linalg.norm(g)), MAX_STEP))
        slope = float(np.dot(g, direction))
    alpha = 1.0
    for _ in range(MAX_BACKTRACKS):
        trial = theta + alpha * direction
        evaluation = evaluate(trial)
        if np.isfinite(evaluation[0]) and evaluation[0] <= value + ARMIJO * alpha * slope:
            return trial, evaluation, True
        alpha *= 0.5
    return trial, evaluation, False


def _fixed_spec(fixed, initial):
    if fixed is None:
        return {}
    if isinstance(fixed, str):
        fixed = (fixed,)
    items = fixed.items() if isinstance(fixed, Mapping) else ((n, None) for n in fixed)
    spec = {}
    for name, value in items:
        if name not in CONSTANT_NAMES:
            raise ValueError(f"fixed names a constant that does not exist: {name!r} "
                             f"(valid: {', '.join(CONSTANT_NAMES)})")
        value = getattr(initial, name) if value is None else value
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
                or not (np.isfinite(value) and value > 0):  # "x" ended in NumPy's isfinite
            raise ValueError(f"fixed[{name!r}] must be a finite number > 0; got {value!r}")
        spec[name] = float(value)
    if len(spec) == len(CONSTANT_NAMES):
        raise ValueError("fixed holds all five constants: nothing is left to fit")
    return spec


def _check_arguments(optimizer, gradient, max_steps, tolerance, restarts, learning_rate, on_ridge,
                     seed=0):
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {OPTIMIZERS}; got {optimizer!r}")
    if gradient not in GRADIENTS:
        raise ValueError(f"gradient must be one of {GRADIENTS}; got {gradient!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be an integer >= 1; got {max_steps!r}")
    if not (isinstance(tolerance, (int, float)) and tolerance > 0):
        raise ValueError(f"tolerance must be a number > 0 (units of chi2); got {tolerance!r}")
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 0:
        raise ValueError(f"restarts must be an integer >= 0; got {restarts!r}")
    if learning_rate is not None and not (isinstance(learning_rate, (int, float))
                                          and learning_rate > 0):
        raise ValueError(f"learning_rate must be a number > 0 or None; got {learning_rate!r}")
    if on_ridge not in ("warn", "raise"):
        raise ValueError(f"on_ridge must be 'warn' or 'raise'; got {on_ridge!r}")
    check_seed(seed)


def check_seed(seed):
    """ValueError unless ``seed`` is an integer >= 0 (``fit``'s and ``sample_posterior``'s)."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0; got {seed!r}")


def _decrement(J, g):
    """½ gᵀ (JᵀJ)⁺ g: the decrease of ℓ a Gauss–Newton step would still bring."""
    return 0.5 * float(g @ np.linalg.lstsq(J.T @ J, g, rcond=1e-12)[0])


def _evaluate(theta, problem, grid, gradient, free):
    """ℓ, ∇ℓ (5,) and, in forward mode, J restricted to the free columns (else None)."""
    if gradient == "forward":
        J, r, _ = (np.asarray(a) for a in residual_jacobian(theta, problem, grid=grid))
        return 0.5 * float(r @ r), J.T @ r, J[:, list(free)]
    value, g = loss_and_gradient(theta, problem, grid=grid)
    return float(value), np.asarray(g), None


def _run(theta, mask, problem, *, grid, free, optimizer, line_search, gradient, max_steps,
         tolerance, bar):
    """One optimisation from log-constants ``theta``; returns the point, history and flags."""
    # Strong dtypes: optax's initial state holds a weakly typed counter that its update
    # returns strongly typed, which would compile the jitted update a second time.
    state = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.asarray(a).dtype),
                                   optimizer.init(jnp.asarray(theta)))
    theta = np.asarray(theta, float)
    mask_np = np.asarray(mask)

    def evaluate(point):
        return _evaluate(jnp.asarray(point), problem, grid, gradient, free)

    history = {"loss": [], "gradient_norm": [], "theta": [], "stalled": False}
    converged = False
    value, g, J = evaluate(theta)
    for step in range(max_steps + 1):
        g = g * mask_np
        if not np.isfinite(value):
            raise FloatingPointError(f"the misfit is not finite at step {step} (constants "
                                     f"{np.exp(theta)}); try another initial "
                                     "guess or optimizer")
        history["loss"].append(value)
        history["gradient_norm"].append(float(np.linalg.norm(g)))
        history["theta"].append(theta)
        previous = history["loss"][-4:-1]
        if J is not None:
            converged = _decrement(J, g[list(free)]) <= tolerance
        else:
            converged = len(previous) == 3 and max(previous) - value <= tolerance
        if converged or step == max_steps:
            break
        # optax's L-BFGS adds int32 and int64 indices, which strict promotion refuses.
        with jax.numpy_dtype_promotion("standard"):
            direction, state = _update(jnp.asarray(theta), state, jnp.asarray(g), mask,
                                       optimizer=optimizer)
        direction = np.asarray(direction)
        if line_search:
            trial, evaluation, accepted = _line_search(theta, value, g, direction, evaluate)
            if not accepted:
                # No step along the direction lowers ℓ: it is flat to its resolution here
                # (rounding, or the grid's discrete choices: front stations and moving nodes
                # move in steps). Keep this point; it counts as converged where the decrease
                # still available is negligible against the statistical uncertainty.
                converged = J is not None and _decrement(J, g[list(free)]) <= STALL_DECREMENT
                history["stalled"] = True
                break
            theta, (value, g, J) = trial, evaluation
        else:
            theta = theta + direction
            value, g, J = evaluate(theta)
        bar.update(1)
        bar.set_postfix(loss=f"{value:.6g}")
    return theta, history, converged, step


def fit(observations, *, initial: ScalingConstants | None = None, fixed=None,
        optimizer: str = "lbfgs", learning_rate: float | None = None, max_steps: int = 200,
        tolerance: float = 1e-8, grid: Grid | str | None = None, gradient: str = "forward",
        seed: int = 0, restarts: int = 0, scale_by_chi2: bool = False, progress: bool = True,
        on_ridge: str = "warn") -> FitResult:
    """Fit the five scaling constants to observation sets by weighted least squares.

    Minimises ℓ(θ) = ½ Σ ((m_i(θ) − y_i)/σ_i)² over θ = log(constants) (see ``_loss``) and
    analyses the curvature at the optimum (see ``_identifiability``).

    Args:
        observations: :class:`ObservationSet` objects, or paths of files or folders to load.
        initial: starting constants (default: the paper's).
        fixed: constants held during the fit: names (held at ``initial``) or a mapping
            name → value, e.g. ``{"C_delta": 4.10}``.
        optimizer: ``"lbfgs"`` (default) or ``"adam"``.
        learning_rate: Adam's step (default 0.05, in log units); for L-BFGS a scale on the
            direction (default 1).
        max_steps: most optimiser steps.
        tolerance: stop when the Gauss–Newton decrement is below this (units of χ²); with
            ``gradient="reverse"`` (no J per step), when ℓ fell by less over 3 steps.
        grid: the discretisation of the forward model (default ``Grid()``), or
            ``"refined"``: each solved condition on the coarsest grid that gives it an
            estimated I_d error within 1e-3 and, where it has deposit observations, a
            deposit within 2e-3 in L1 (``Grid()`` where its status says resolved, else
            a rung of the refinement ladder, front stations with moving z nodes), chosen at
            the initial constants and checked at the optimum (``_grid_choice``;
            ``FitResult.condition_grids``). For data beyond the paper's band (Λ·Pe ≳ 30,
            Pe ≳ 200), where the default grid is off by up to 6e-2 and its ∂I_d/∂Pe can
            vanish. Or ``"table"``: I_d read off :func:`segjax.tabulated_intensity` (no
            solve; within 1e-3 of the converged I_d and its derivatives kept at any Pe), for
            I_d, δ, D and |S| data whose conditions lie in the table's domain (Λ ∈ [1e-2,
            1e2], Pe ∈ [1, 1e3], c0 ∈ [0.1, 0.9]) at the initial constants; deposit sets are
            refused. A trial step that leaves the domain is refused by the line search.
        gradient: ``"forward"`` (Jacobian by jacfwd, default) or ``"reverse"`` (jax.grad).
        seed: seed of the restarts' random initial guesses (the fit is deterministic).
        restarts: extra starts from initial · exp(N(0, 0.3²)); the best is kept.
        scale_by_chi2: scale the covariance by the reduced χ² (uncertainties known only up
            to a common factor); default: the stated uncertainties are absolute.
        progress: show a tqdm progress bar.
        on_ridge: ``"warn"`` (default) or ``"raise"`` when a direction is undetermined.

    Returns:
        :class:`FitResult`.

    Example:
        The measured δ, D and |S| of the shipped data determine all five constants (these
        kinds need no march, so this fit takes a second); with deposits or I_d alone the
        result would warn about the (a² C_S, a C_δ, a³ C_D) ridge instead.

        >>> import segjax
        >>> sets = [s for s in segjax.load_observations(segjax.fitting.shipped_data_dir())
        ...         if s.kind in ("delta", "D", "S")]
        >>> result = segjax.fit(sets, progress=False)
        >>> result.determined
        True
        >>> print(f"C_δ = {result.constants.C_delta:.2f}, β_δ = {result.constants.beta_delta:.2f}")
        C_δ = 4.13, β_δ = 0.35
    """
    _check_arguments(optimizer, gradient, max_steps, tolerance, restarts, learning_rate,
                     on_ridge, seed)
    check_bool("scale_by_chi2", scale_by_chi2)  # "yes" and "no" were both taken as True
    check_bool("progress", progress)
    choose = isinstance(grid, str)
    if choose and grid not in (REFINED, TABLE):
        raise ValueError(f"grid must be a segjax.Grid, None, {REFINED!r} or {TABLE!r}; "
                         f"got {grid!r}")
    tabulated = grid == TABLE
    grid = Grid() if grid is None or choose else grid
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a segjax.Grid, None, {REFINED!r} or {TABLE!r}; "
                         f"got {grid!r}")
    # all five > 0: the fit moves in their logarithms
    initial = ScalingConstants(*map(float, check_constants(initial, "initial",
                                                           positive=CONSTANT_NAMES)))
    sets = gather_sets(observations)
    spec = _fixed_spec(fixed, initial)
    start = ScalingConstants(*(spec.get(n, v) for n, v in zip(CONSTANT_NAMES, initial,
                                                                strict=True)))
    free = tuple(i for i, n in enumerate(CONSTANT_NAMES) if n not in spec)
    how = dict(initial=initial, spec=spec, start=start, free=free, optimizer=optimizer,
               learning_rate=learning_rate, max_steps=max_steps, tolerance=tolerance,
               gradient=gradient, seed=seed, restarts=restarts, scale_by_chi2=scale_by_chi2,
               progress=progress, on_ridge=on_ridge)
    if tabulated:
        return _fit_on_table(sets, how)
    if choose:
        return _fit_on_refined_grid(sets, how)
    return _fit_on_grid(sets, grid, **how)


def _fit_on_table(sets, how):
    """``fit(grid="table")``: the model's I_d off the table; its sets checked first (no
    deposits, every I_d condition inside the table's domain at the initial constants)."""
    deposits = [s.name for s in sets if s.kind == "deposit"]
    if deposits:
        raise ValueError(f"grid='table' reads I_d off a table and predicts no deposit; the "
                         f"deposit sets {deposits} need a segjax.Grid or grid='refined'")
    for s in (s for s in sets if s.kind == "intensity"):
        lam, pe = dimensionless(*s.control_parameters(), how["start"])
        try:
            check_table_domain(np.asarray(lam), np.asarray(pe), np.full(s.num_points, s.c0))
        except ValueError as error:
            raise ValueError(f"grid='table': set {s.name!r} at the initial constants is "
                             f"outside the table's domain: {error}") from None
    model = table_model()
    result = _fit_on_grid(sets, model, **how)
    return dataclasses.replace(result, grid_selection=f"I_d off {model} (no solve)")


def _fit_on_refined_grid(sets, how):
    """``fit(grid="refined")``: each solved condition on the grid it needs at the initial
    constants (``_grid_choice``), checked again at the optimum and, where a condition needs a
    finer one there, the fit run again. Warnings are those of the last fit only."""
    probe, _ = build_problem(sets, Grid())  # the solved conditions (any grid lists them)
    grids = _grid_choice.ladder_grids()
    levels, _ = needed_levels(probe, how["start"], grids, progress=how["progress"])
    while True:
        groups = GridGroups.from_levels(grids, levels)
        model_grid = groups if len(groups.grids) > 1 else groups.grids[0]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = _fit_on_grid(sets, model_grid, **how)
        again, unaccepted = needed_levels(probe, result.constants, grids,
                                          progress=how["progress"])
        if np.all(again <= levels):
            break
        levels = np.maximum(levels, again)
    for warning in caught:
        warnings.warn_explicit(warning.message, warning.category, warning.filename,
                               warning.lineno)
    counts = ", ".join(f"{len(m)} on {g.num_x} × {g.num_z}"
                       for g, m in zip(groups.grids, groups.members, strict=True))
    selection = (f"solved conditions {counts}: each on the coarsest grid that reached an "
                 "estimated I_d error within 1e-3 (and, with deposit data, a deposit within "
                 "2e-3 in L1) at the initial constants and at the optimum")
    if unaccepted:
        selection += (f"; {unaccepted} condition(s) did not reach these tolerances even on "
                      "the ladder's top grid")
        warnings.warn(f"{unaccepted} solved condition(s) did not reach an estimated I_d error "
                      "of 1e-3 (or deposit L1 error of 2e-3) on the ladder's finest grid at the "
                      "optimum: their residuals carry a model error", RuntimeWarning,
                      stacklevel=3)
    return dataclasses.replace(result, grid=groups.finest, grid_selection=selection,
                               condition_grids=tuple(grids[k] for k in levels),
                               unresolved_conditions=unaccepted)


PROJECTION_CHI2_RISE = 1e-4
"""The largest rise of χ² that moving an undetermined fit along its flat directions to the
point nearest the initial guess may cost (0.01 standard errors); above it the optimiser's own
point is returned (the direction is flat there, not a symmetry of the model)."""


def _fit_on_grid(sets, grid, *, initial, spec, start, free, optimizer, learning_rate,
                 max_steps, tolerance, gradient, seed, restarts, scale_by_chi2, progress,
                 on_ridge):
    problem, layout = build_problem(sets, grid)
    theta0 = np.log(np.array(start, float))
    mask = jnp.asarray([0.0 if n in spec else 1.0 for n in CONSTANT_NAMES])
    transform = make_optimizer(optimizer, learning_rate)
    rng = np.random.default_rng(seed)
    starts = [theta0] + [theta0 + np.asarray(mask) * rng.normal(0.0, 0.3, theta0.size)
                         for _ in range(restarts)]

    best = None
    with tqdm(total=max_steps * len(starts), desc=f"fit ({optimizer})", disable=not progress,
              leave=False) as bar:
        for guess in starts:
            run = _run(guess, mask, problem, grid=grid, free=free, optimizer=transform,
                       line_search=optimizer == "lbfgs", gradient=gradient, max_steps=max_steps,
                       tolerance=tolerance, bar=bar)
            if best is None or run[1]["loss"][-1] < best[1]["loss"][-1]:
                best = run
    theta, history, converged, steps = best
    theta = np.asarray(theta)

    names = tuple(LOG_NAMES[i] for i in free)
    J, r, unresolved = _jacobian_and_residuals(theta, problem, grid, free)
    ident = analyze(J, r, names, scale_by_chi2=scale_by_chi2)
    if not ident.determined:
        found = ident  # the analysis at the optimiser's point: what the message reports
        U = np.zeros((theta.size, ident.undetermined.shape[1]))
        U[list(free)] = ident.undetermined
        step = theta - theta0
        projected = theta0 + step - U @ (U.T @ step)
        J1, r1, unresolved1 = _jacobian_and_residuals(projected, problem, grid, free)
        chi2, chi2_projected = float(np.sum(r**2)), float(np.sum(r1**2))
        # Along an exact symmetry of the model (the (a² C_S, a C_δ, a³ C_D) ridge) the
        # projection changes no residual. A direction that is flat only at this point (data
        # in the wrong units, an unconverged fit) is no such symmetry: there the projection
        # raised χ² (from 114 to 199 in one case), so the optimiser's point is kept unless
        # the rise leaves it within 0.01 standard errors of the optimum (Δχ² ≤ 1e-4).
        on_symmetry = chi2_projected - chi2 <= max(PROJECTION_CHI2_RISE, tolerance)
        if on_symmetry:
            theta, J, r, unresolved = projected, J1, r1, unresolved1
            ident = analyze(J, r, names, scale_by_chi2=scale_by_chi2)
            if ident.determined:  # rounding can lift the null eigenvalue: keep the finding
                ident = found
        directions = "; ".join(describe_direction(U[list(free), k], names)
                               for k in range(U.shape[1]))
        returned = ("the point of the ridge nearest the initial guess" if on_symmetry else
                    f"the optimiser's point (moving it along the ridge to the initial guess "
                    f"would raise chi2 from {chi2:.6g} to {chi2_projected:.6g}: the direction "
                    "is flat here, not a symmetry of the model)")
        message = (f"the data determine only {found.rank} of the {len(free)} fitted "
                   f"combinations of the constants; undetermined: {directions}. Returned: "
                   f"{returned}, with infinite standard errors along it. Add delta, D or S "
                   "observations, or hold constants fixed (fixed={'C_delta': 4.10}; on the "
                   "command line --fix C_delta=4.10).")
        if on_ridge == "raise":
            raise ValueError(message)
        warnings.warn(message, IdentifiabilityWarning, stacklevel=3)
    if not converged and history["stalled"]:
        warnings.warn(f"the fit stopped after {steps} steps: the line search found no lower "
                      f"misfit (loss {history['loss'][-1]:.6g}) while a Gauss–Newton step "
                      "would still gain more than 1e-3 in chi2; try another initial guess, "
                      "restarts=..., or a finer grid", RuntimeWarning, stacklevel=3)
    elif not converged:
        warnings.warn(f"the fit did not converge in {max_steps} steps (loss "
                      f"{history['loss'][-1]:.6g}); raise max_steps (--max-steps)"
                      + ("" if optimizer == "lbfgs" else " or try optimizer='lbfgs'"),
                      RuntimeWarning, stacklevel=3)
    return build_result(theta, free, spec, J, r, ident, layout, problem, history,
                   initial=initial, optimizer=optimizer, gradient=gradient, steps=steps,
                   converged=converged, seed=seed, grid=grid, unresolved_conditions=unresolved,
                   solved_conditions=int(problem.solve_d_s.shape[0]))


def _jacobian_and_residuals(theta, problem, grid, free):
    J, r, resolved = (np.asarray(a) for a in residual_jacobian(jnp.asarray(theta), problem,
                                                                grid=grid))
    return J[:, list(free)], r, int(np.sum(~resolved.astype(bool)))
