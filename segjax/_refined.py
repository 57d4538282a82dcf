"""I_d of given heaps to a tolerance, each with an estimate of its error.

:func:`segjax.intensity` solves on one grid and says, through ``SolveStatus.resolved`` and a
warning, where that grid may be off. :func:`refined_intensity` goes further for concrete
(Λ, Pe): each point is solved on ``grid`` and, unless its status says resolved, re-solved up
the ladder of ``segjax._refine`` (front stations with moving z nodes, 512 × 64 to
4096 × 512 by default, each grid the previous one doubled) until the estimate

    e_k = 2 |Δ_k|                      (three grids converging monotonically, observed order
                                        1 to 3; Δ_k = I_k − I_{k−1})
    e_k = 3 max(|Δ_k|, |Δ_{k−1}| / 8)   (otherwise)

is within the tolerance — the rule and the solves of refined phase maps, applied to points
instead of a map's grid. At the default tolerance of 1e-3 and at 3e-4 it was measured as a
bound (no accepted point of the 40 × 40 (Λ, Pe) plane off by more than the tolerance); below
3e-4 it is untested.

It runs on the host between compiled batch solves: the values are concrete and carry no
derivative through the choice of grid (for gradients inside ``jax.grad``, solve on one fixed
grid with :func:`segjax.intensity`); ``derivatives=True`` returns ∂I_d/∂Λ and ∂I_d/∂Pe of
each value on the grid that gave it, and ``derivative_tolerance`` refines those too, each with
an estimate (``segjax._refined_derivatives``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._constants import GRAVITY
from ._controls import make_setup
from ._grid import Grid
from ._kinematics import DEFAULT_HEAP_ANGLE_DEG
from ._limits import check_map
from ._phase import solve_points
from ._refine import accepted, check_ladder, default_ladder, refine_points
from ._refined_derivatives import derivatives_on, refined_with_derivatives
from ._solve import SolveStatus, check_feed, check_solvable
from ._validate import (
    check_bool,
    check_number,
    check_positive,
    check_range,
    check_species,
    concrete,
    point_shape,
)

REFINED_CHUNK_SIZE = 256
"""Points per compiled batch on the first grid (the ladder's rungs take fewer: see
``segjax._refine.rung_setup``)."""


class RefinedIntensity(NamedTuple):
    """I_d refined to a tolerance (NumPy arrays of the broadcast shape of (Λ, Pe)).

    Attributes:
        intensity: I_d from the finest grid each point needed.
        error: the estimated |I_d error| of that value (``segjax._refine.error_estimate``);
            NaN where the first grid resolved the point (its status accepted it).
        resolved: True where the value is accepted: the estimate is within ``tolerance``, or
            (tolerance ≥ 1e-3) the status of its grid says resolved; with
            ``derivative_tolerance``, the derivatives' estimates too. False only where even
            the ladder's top grid did not reach the tolerances.
        level: which grid gave each value: 0 the first grid, k the k-th grid of ``grids``.
        status: the :class:`segjax.SolveStatus` of the solve that gave each value.
        tolerance: the tolerance asked for.
        grids: the first grid, then the ladder (``grids[level]`` gave each value).
        d_lam, d_pe: with ``derivatives=True``, ∂I_d/∂Λ and ∂I_d/∂Pe of each value: forward
            mode through the march on the grid that gave it (not a derivative of the
            refinement, which is host-side). None otherwise.
        d_lam_error, d_pe_error: with ``derivative_tolerance``, the estimated errors of
            d_lam and d_pe (``segjax._refined_derivatives``; NaN where the status of the
            grid was trusted). None otherwise.
    """

    intensity: np.ndarray
    error: np.ndarray
    resolved: np.ndarray
    level: np.ndarray
    status: SolveStatus
    tolerance: float
    grids: tuple
    d_lam: np.ndarray | None = None
    d_pe: np.ndarray | None = None
    d_lam_error: np.ndarray | None = None
    d_pe_error: np.ndarray | None = None


def _concrete(name, value, function):
    """``value`` as a float array (``segjax._validate.concrete``); a tracer is refused."""
    array = concrete(value, name)
    if array is None:
        raise ValueError(f"{name} must be concrete ({function} runs on the host and is not "
                         "differentiable; under jit or grad use segjax.intensity or "
                         "segjax.solve on one grid)")
    return array


def check_refine_inputs(lam, pe, *, c0, species, tolerance, grid, ladder,
                        function="refined_intensity"):
    """The checked inputs of the refined solves: (Λ, Pe) broadcast, the signed flat Λ of the
    species' equation, the shape, the first grid and the ladder (ValueError naming the
    parameter otherwise)."""
    lam = _concrete("lam", lam, function)
    pe = _concrete("pe", pe, function)
    check_range("lam", lam, unit="(signed; negative = large-particle equation)")
    check_positive("pe", pe)
    check_number("c0", c0, low=0.0, high=1.0)
    check_species(species, lam)
    check_number("tolerance", tolerance, low=0.0, high=1.0)
    grid = Grid() if grid is None else grid
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a segjax.Grid; got {grid!r}")
    ladder = check_ladder(ladder, above=grid)
    check_solvable(lam, pe, grid, *ladder)  # before a climb that could only end in NaN
    check_feed(c0, grid, *ladder)
    point_shape(lam=lam, pe=pe)
    lam, pe = np.broadcast_arrays(lam, pe)
    signed = -lam.ravel() if species == "large" else lam.ravel()
    return lam, pe, signed, lam.shape, grid, ladder


def refined_intensity(lam, pe, *, c0=0.5, species="small", tolerance=1e-3,
                      grid: Grid | None = None, ladder=None, chunk_size=REFINED_CHUNK_SIZE,
                      devices=None, progress=False, derivatives=False,
                      derivative_tolerance=None) -> RefinedIntensity:
    """I_d at (Λ, Pe), each point on the coarsest grid that reaches ``tolerance``.

    Args:
        lam: segregation number Λ, a number or an array (signed, as in
            :func:`segjax.intensity`).
        pe: Péclet number Pe (> 0), broadcast with ``lam``.
        c0: feed concentration of the species solved for (the small particles unless
            ``species="large"`` or Λ < 0), a number in (0, 1).
        species: ``"small"`` or ``"large"``, as in :func:`segjax.intensity`.
        tolerance: the I_d error to reach, in (0, 1) (default 1e-3; the estimate was
            measured as a bound at 1e-3 and 3e-4).
        grid: the first grid (default ``Grid()``); points its status calls resolved are kept.
        ladder: the grids above it, each the previous one with num_x and num_z doubled
            (default: ``segjax._refine.default_ladder()``). A point climbs from the first
            rung with more x stations × z nodes than ``grid`` (``Grid.stiff()`` as the first
            grid: from 2048 × 256); rungs below that serve only its estimate.
        chunk_size: points per compiled batch on the first grid.
        devices: JAX devices the batches are sharded over (default: all). (With
            ``derivative_tolerance`` every solve carries tangents and runs in padded batches
            of up to 512 points on the default device; these two are then not used.)
        progress: show a progress bar per grid.
        derivatives: also return ∂I_d/∂Λ and ∂I_d/∂Pe of each value, on the grid that gave
            it (about 2–3 solves more per point). Measured on the ladder's grids against
            converged derivatives at (Λ, Pe) = (0.3, 200), (1, 300), (0.1, 1000), (3, 50),
            (30, 10): ∂I_d/∂Pe within 4.6 % on 512 × 64, 2.5 % on ``Grid.stiff()``, 0.4 % on
            2048 × 256 (the default grid: −60 % to −100 %: lost where its numerical
            diffusion replaces 1/Pe).
        derivative_tolerance: with it (a relative error in (0, 1), e.g. 0.02) the
            derivatives are refined as well: each point climbs the ladder until estimates of
            both derivatives' errors are within it (or, for derivatives near zero, within
            1e-4 in p ∂I_d/∂p; ``segjax._refined_derivatives``); ``resolved`` then requires
            this too. At a tolerance ≥ 2 % a grid's resolved status stands in for the
            estimates where the rising species is at least half of the feed (c0 ≤ 1/2 for
            Λ > 0; measured: within 1.5 %), not otherwise (up to 4.8 % off at c0 = 0.95).
            Implies ``derivatives=True``.

    Returns:
        :class:`RefinedIntensity`.

    Cost (2-core CPU, measured on the 40 × 40 (Λ, Pe) plane): ≈ 60 ms per point that climbs
    the ladder, plus the compilation of each grid it reaches (about 75 s for all six grids of
    the default ladder on a first call; once per process, or once with
    :func:`segjax.enable_compilation_cache`).

    Example:
        At (Λ, Pe) = (1, 300) the default grid is 5.5e-2 below the converged 0.72508; the
        refined value is within 1e-3 of it:

        >>> import segjax
        >>> r = segjax.refined_intensity(1.0, 300.0)  # doctest: +SKIP
        >>> abs(float(r.intensity) - 0.725080) < 1e-3, bool(r.resolved)  # doctest: +SKIP
        (True, True)
    """
    lam, pe, signed, shape, grid, ladder = check_refine_inputs(
        lam, pe, c0=c0, species=species, tolerance=tolerance, grid=grid,
        ladder=default_ladder() if ladder is None else ladder)
    check_bool("derivatives", derivatives)
    check_bool("progress", progress)
    if derivative_tolerance is not None:
        check_number("derivative_tolerance", derivative_tolerance, low=0.0, high=1.0)
        derivatives = True
    setup = make_setup(("lam", "pe"), {}, feed={}, alpha_deg=DEFAULT_HEAP_ANGLE_DEG,
                       constants=None, g=GRAVITY, c0=float(c0), grid=grid,
                       chunk_size=chunk_size, devices=devices)
    check_map(lam.size, setup.chunk_size, grid.num_x, grid.num_z)
    flat_pe = pe.ravel()
    extra = {}
    if derivative_tolerance is not None:  # I_d and derivatives climb together
        (level, value, error, status, d_lam, d_pe, e_lam, e_pe,
         resolved) = refined_with_derivatives(
            signed, flat_pe, float(c0), grid=grid, ladder=ladder, tolerance=tolerance,
            derivative_tolerance=float(derivative_tolerance), progress=progress)
        extra.update(d_lam_error=e_lam.reshape(shape), d_pe_error=e_pe.reshape(shape))
    else:
        value, status = solve_points(setup, signed, flat_pe, progress=progress,
                                     description=f"I_d on {grid.num_x} × {grid.num_z}")
        refined = refine_points(setup, signed, flat_pe, value, status, tolerance=tolerance,
                                ladder=ladder, solve=solve_points, progress=progress)
        level, value, error, status = (refined.level, refined.intensity, refined.error,
                                       refined.status)
        resolved = accepted(status.resolved, error, tolerance)
        if derivatives:  # on the grid that gave each value
            grids = (grid, *ladder)
            d_lam, d_pe = np.full(lam.size, np.nan), np.full(lam.size, np.nan)
            for k in np.unique(level):
                at = level == k
                _, _, d_lam[at], d_pe[at] = derivatives_on(grids[int(k)], signed[at],
                                                           flat_pe[at], float(c0))
    if derivatives:
        if species == "large":  # the solve saw −Λ
            d_lam = -d_lam
        extra.update(d_lam=d_lam.reshape(shape), d_pe=d_pe.reshape(shape))
    return RefinedIntensity(
        intensity=value.reshape(shape),
        error=error.reshape(shape),
        resolved=resolved.reshape(shape),
        level=level.reshape(shape),
        status=SolveStatus(*(np.reshape(a, shape) for a in status)),
        tolerance=float(tolerance), grids=(grid, *ladder), **extra)
