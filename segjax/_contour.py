"""Level curves of I_d, refined by root finds on the solver itself.

A contour read off a grid of I_d values is only as good as the interpolation between grid
points. Here a coarse :class:`~segjax._phase.PhaseMap` only brackets each crossing of
I_d = level along one axis, and every bracket is then closed by a root find on the solver,
all brackets (of all levels) batched together, until |I_d − level| ≤ tolerance.

The root find is the Illinois variant of regula falsi (a bracketing secant that halves the
stale end's value when one end is kept twice): it never leaves the bracket, like bisection,
and converges superlinearly without derivatives, so it runs on the map's own compiled chunk
solve. Along positive axes it works in ln(value), in which I_d is close to linear.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ._climb import estimate_grids
from ._controls import groups
from ._phase import PhaseMap, solve_points
from ._refine import MIN_RUNG_BATCH, accepted, error_estimate, rung_setup
from ._solve import SolveStatus
from ._validate import check_number, check_positive_int, check_range


class Contour(NamedTuple):
    """Points of the curve I_d = level in the plane of a :class:`PhaseMap`.

    Attributes:
        level: the level of I_d.
        x_name, y_name: the map's axes; x, y: the points, SI units, ordered along the axis
            that was held fixed for each root find.
        intensity: I_d at the points (from the final solve).
        resolved: the solver's status at the points (see ``segjax.SolveStatus.resolved``);
            on a refined map, for a point solved on a grid of its ladder, whether its
            estimated I_d error (``error``) is within the map's tolerance, as for the map's
            own points (``PhaseMap.resolved``).
        converged: |I_d − level| ≤ tolerance was reached.
        error: on a refined map, the estimated I_d error of each point solved on a grid of
            the ladder (from solves on the two grids below it, ``segjax._refine``), NaN for
            points on the map's own grid; None on a map without refinement.
    """

    level: float
    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    intensity: np.ndarray
    resolved: np.ndarray
    converged: np.ndarray
    error: np.ndarray | None = None


def _estimate_on_levels(m: PhaseMap, lam, pe, value, status, levels):
    """(error, resolved) at points solved on ladder rung ``levels`` (≥ 1) of a refined map:
    the estimate of ``segjax._refine.error_estimate`` from solves on the two grids below each
    rung (for the first rung, its half and quarter grids), and the acceptance rule of the map.
    NaN and the status where the level is 0."""
    below = estimate_grids(m.grids)  # index k + 1: rung k; k and k − 1: the two below it
    error = np.full(lam.shape, np.nan)
    for k in np.unique(levels[levels > 0]):
        k = int(k)
        where = levels == k
        setup = rung_setup(m.setup, m.grids[k - 1], k)
        lower, _ = solve_points(dataclasses.replace(setup, grid=below[k]), lam[where],
                                pe[where], min_batch=MIN_RUNG_BATCH)
        lowest = None
        if below[k - 1] is not None:
            lowest, _ = solve_points(dataclasses.replace(setup, grid=below[k - 1]), lam[where],
                                     pe[where], min_batch=MIN_RUNG_BATCH)
        error[where] = error_estimate(value[where], lower, lowest)
    return error, accepted(status, error, m.tolerance)


def _solve_on_levels(m: PhaseMap, lam, pe, levels):
    """I_d and status at the points, each solved on the grid of its ``levels`` entry: 0 the
    map's grid, k the k-th grid of a refined map's ladder."""
    if not m.grids:
        return solve_points(m.setup, lam, pe)
    value = np.empty(lam.shape)
    fields = None
    for k in np.unique(levels):
        where = levels == k
        if k == 0:
            part, status = solve_points(m.setup, lam[where], pe[where])
        else:
            part, status = solve_points(rung_setup(m.setup, m.grids[k - 1], int(k)),
                                        lam[where], pe[where], min_batch=MIN_RUNG_BATCH)
        if fields is None:
            fields = [np.empty(lam.shape, np.asarray(a).dtype) for a in status]
        value[where] = part
        for field, new in zip(fields, status, strict=True):
            field[where] = new
    return value, SolveStatus(*fields)


def intensity_contour(phase_map: PhaseMap, level, *, along="x", tolerance=1e-5,
                      max_iterations=60):
    """The curve I_d = ``level`` in the plane of ``phase_map``, refined by root finds.

    For each line of the map at fixed y (``along="x"``) or fixed x (``along="y"``), every
    sign change of I_d − level between neighbouring samples is closed by a bracketed root
    find on the solver (same grid, constants and fixed parameters as the map). Several
    levels are refined together, in one batch. On a refined map (``refine=True``) each root
    find runs on the finest grid that either end of its bracket needed.

    Args:
        phase_map: a map from :func:`phase_map`; its sampling must bracket the crossings.
        level: the level in (0, 1) (1/e: mixed ↔ segregated; 0.2: Fig. 11), or a sequence.
        along: the axis each root find moves along, ``"x"`` or ``"y"``.
        tolerance: required |I_d − level| at the returned points (default 1e-5).
        max_iterations: bound on the batched root-find iterations.

    Returns:
        a :class:`Contour` (a list of them for a sequence of levels); empty arrays where the
        map holds no crossing.
    """
    if not isinstance(phase_map, PhaseMap):
        raise ValueError("phase_map must be a segjax.PhaseMap (from segjax.phase_map); got "
                         f"{type(phase_map).__name__} {phase_map!r}")
    check_range("level", level, low=0.0, high=1.0)
    levels = np.atleast_1d(np.asarray(level, dtype=float))
    if levels.ndim != 1 or levels.size == 0:
        raise ValueError("level must be a number or a non-empty 1D sequence; got shape "
                         f"{np.shape(level)}")
    check_number("tolerance", tolerance, low=0.0, high=1.0)
    check_positive_int("max_iterations", max_iterations)
    if along not in ("x", "y"):
        raise ValueError(f"along must be 'x' or 'y'; got {along!r}")
    m = phase_map
    samples, lines = (m.x, m.y) if along == "x" else (m.y, m.x)
    moving, fixed = (m.x_name, m.y_name) if along == "x" else (m.y_name, m.x_name)
    values = m.intensity if along == "x" else m.intensity.T  # (lines, samples)
    logarithmic = bool(np.all(samples > 0))
    coordinate = np.log(samples) if logarithmic else samples

    brackets = []
    for k, target in enumerate(levels):
        residual = values - target
        above = residual > 0
        change = (above[:, :-1] != above[:, 1:]) & np.isfinite(residual[:, :-1]) \
            & np.isfinite(residual[:, 1:])
        line, i = np.nonzero(change)
        brackets.append((np.full(line.size, k), line, i, residual[line, i], residual[line, i + 1]))
    which, line, i, fa, fb = (np.concatenate(parts) for parts in zip(*brackets, strict=True))
    if m.grids:  # the finest grid that either end of each bracket needed
        grid_level = m.level if along == "x" else m.level.T
        rung = np.maximum(grid_level[line, i], grid_level[line, i + 1])
    else:
        rung = np.zeros(line.size, int)
    target = levels[which]
    a, b, other = coordinate[i], coordinate[i + 1], lines[line]
    root, value = np.full(a.size, np.nan), np.full(a.size, np.nan)
    resolved, converged = np.zeros(a.size, bool), np.zeros(a.size, bool)
    active = np.ones(a.size, bool)
    for _ in range(max_iterations):
        if not active.any():
            break
        # Every bracket is re-solved each pass, converged or not: the batch keeps one shape,
        # so the whole refinement runs on one compiled chunk size.
        with np.errstate(divide="ignore", invalid="ignore"):
            s = b - fb * (b - a) / (fb - fa)
        inside = np.isfinite(s) & (s > np.minimum(a, b)) & (s < np.maximum(a, b))
        s = np.where(active, np.where(inside, s, 0.5 * (a + b)), b)
        point = np.exp(s) if logarithmic else s
        lam, pe = groups(m.setup, {moving: point, fixed: other})
        intensity, status = _solve_on_levels(m, lam, pe, rung)
        f = intensity - target
        root = np.where(active, point, root)
        value = np.where(active, intensity, value)
        resolved = np.where(active, np.asarray(status.resolved), resolved)
        converged |= active & (np.abs(f) <= tolerance)
        # Illinois: when the new point has the sign of the last one, the kept end has been
        # kept twice and its value is halved, so the secant cannot stall on one side.
        flip = f * fb < 0
        a = np.where(active & flip, b, a)
        fa = np.where(active, np.where(flip, fb, 0.5 * fa), fa)
        b, fb = np.where(active, s, b), np.where(active, f, fb)
        width = np.abs(b - a) <= 1e-14 * (1.0 + np.abs(b))
        active &= ~converged & ~width & np.isfinite(f)
    error = None
    if m.grids:  # the refined map's rule at the points solved on its ladder
        solved = np.isfinite(root)
        lam, pe = np.full(root.shape, np.nan), np.full(root.shape, np.nan)
        if solved.any():
            lam[solved], pe[solved] = groups(m.setup, {moving: root[solved],
                                                       fixed: other[solved]})
        error, resolved = _estimate_on_levels(m, lam, pe, value, resolved,
                                              np.where(solved, rung, 0))
    xs, ys = (root, other) if along == "x" else (other, root)
    contours = [
        Contour(level=float(t), x_name=m.x_name, y_name=m.y_name, x=xs[which == k],
                y=ys[which == k], intensity=value[which == k], resolved=resolved[which == k],
                converged=converged[which == k],
                error=None if error is None else error[which == k])
        for k, t in enumerate(levels)
    ]
    return contours[0] if np.ndim(level) == 0 else contours
