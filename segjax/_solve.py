"""Public forward model: (Λ, Pe, c0) → deposit c(x, −1), I_d, and the field when asked.

:func:`solve` returns a :class:`Solution` (stations, quadrature weights, deposit, I_d, status,
and the field only with ``return_field=True``); :func:`intensity` returns I_d alone and
carries a single column through the march. Both compile once per grid (Λ, Pe and c0 are
array leaves), broadcast over array inputs, and pass ``jit``, ``vmap`` and ``grad``.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._flow import column_geometry
from ._front_table import tabulated_cluster
from ._grid import Grid
from ._intensity import (
    MIN_MINORITY_MEAN,
    intensity_from_moments,
    possible_intensity,
    quadrature_weights,
)
from ._limits import check_solve
from ._numerics import Column, Physics, cell_peclet, fitted_march, march
from ._numerics.batching import all_of_batch
from ._stations import (
    PREPASS_SCHEME,
    cluster,
    front_parameters,
    front_stations,
    prepass_grids,
    round_cluster,
)
from ._validate import (
    check_bool,
    check_number,
    check_range,
    check_species,
    concrete,
    point_shape,
)

DEPOSIT_JUMP_LIMIT = 0.09
"""The largest change of the deposit between consecutive deposit points of a resolved solve,
for a feed in which the rising species makes up at least half (c0 ≤ 1/2 for Λ > 0).

Cell Péclet ≤ 2 says that z resolves the layer; this says that x resolves a front on the bed.
Chosen from measurements (``benchmarks/plane.py``, ``benchmarks/physical_band.py``, default
grid): without it 10 of 1600 points of the 40 × 40 (Λ, Pe) plane and 4 of 96 random heaps of
the physical band were resolved yet off by more than 1e-3 (all with jumps 0.10–0.14). A limit
of 0.1 left (0.518, 51.8) at c0 = 1/2 resolved and off by 1.02e-3 (jump 0.099;
``benchmarks/feeds.py``) and the worst of the 40 × 40 plane at 9.96e-4: at 0.09 that plane's
worst resolved point is off by 8.8e-4, and 9 of its 674 resolved points lose the flag. A
smaller rising share needs a smaller limit: :func:`deposit_jump_limit`."""


SOLVABLE_LAM = {"float64": 1e12, "float32": 1e6}
"""The largest |Λ| a solve accepts, per dtype. Beyond it the march no longer keeps the deposit's
mass (measured on the default, fitted and stiff grids at Pe = 19.4: in float64 the mass error
is 2e-13 at 1e12, 1e-9 at 1e15, and from about 1e16 on Newton fails or, from 1e25, converges to
a deposit holding twice the fed grains; in float32 2e-7 at 1e6, NaN from 1e8). Nothing is lost:
I_d is saturated long before (0.9828 at every |Λ| from 1e4 to 1e12 at Pe = 19.4)."""

SOLVABLE_PE = {"float64": 1e-12, "float32": 1e-4}
"""The smallest Pe a solve accepts, per dtype (float64: NaN from 1e-14, on ``Grid.stiff()``
from 1e-13; float32: from 1e-5). Below it the heap is mixed to the last digit: I_d ∝ Pe², about
2e-26 at Pe = 1e-12 (Λ = 0.83)."""

SOLVABLE_FEED = {"float64": MIN_MINORITY_MEAN, "float32": 1e-16}
"""The smallest feed c0 a solve accepts, per dtype (float64: ``MIN_MINORITY_MEAN``, 1e-150, the
smallest mean share of a species that ``segjax.intensity_of_segregation`` accepts). For a trace
feed I_d ∝ c0 (1.33 c0 at (Λ, Pe) = (0.83, 19.4)); below it the squares of the deposit's
departures from c0 underflow (float64: I_d / c0 off by 1e-3 at c0 = 1e-152, by 30 % at 1e-153,
I_d = 0 from 1e-154 and NaN below the smallest normal number, 2.2e-308; float32: off by 4e-4 at
1e-17, by 13 % at 1e-18, 0 from 1e-19). The other end needs no limit: 1 − c0 ≥ 1.1e-16 whenever
c0 < 1 in float64, and I_d is right there (6.04 (1 − c0) at the same heap)."""


SECONDS_PER_NODE_STEP = 5e-8
"""The least time one z node of one column takes per x step: 49–110 ns measured on the 2-core
CPU for the default scheme, warm (96 × 48 in a batch of 1024: 49 ns; 4096 × 512 alone: 96 ns);
moving nodes and the fitted flux take more."""

LONG_SOLVE_SECONDS = 600.0
"""A solve whose least run time (``SECONDS_PER_NODE_STEP`` per node and step) exceeds this
warns before it starts: a mistyped grid size otherwise runs for hours without a word."""


def warn_if_long(grid: Grid, batch: int) -> None:
    """Warn when ``batch`` solves on ``grid`` will take at least ``LONG_SOLVE_SECONDS``."""
    steps = float(grid.num_x) * float(grid.num_z + 1) * batch
    least = steps * SECONDS_PER_NODE_STEP
    if least > LONG_SOLVE_SECONDS:
        hours = least / 3600.0
        warnings.warn(f"a solve of {batch} case(s) on a {grid.num_x} × {grid.num_z} grid is "
                      f"{steps:.2g} node steps: at least {hours:.3g} hours on a CPU core "
                      f"(≥ {SECONDS_PER_NODE_STEP * 1e9:.0f} ns each); Ctrl-C stops it",
                      stacklevel=4)


def computed_dtype(grid: Grid) -> str:
    """The dtype a solve on ``grid`` computes in: a float64 grid computes in float32 while
    JAX's 64-bit mode is off."""
    return jnp.zeros((), grid.dtype).dtype.name


DIFFUSION_DOMINATED_CELL_PECLET = 100.0
"""Above this cell Péclet number the capped flux's numerical diffusion exceeds 1/Pe some
50-fold, and the half-grid difference no longer bounds the error of I_d (both grids solve a
far more diffusive problem than the one asked). Measured over the stability atlas's 1600
points (default grid against 384 × 192) at feeds c0 = 0.1, 0.5, 0.9, 0.99: at unresolved
points off by more than 1e-4 the error reached 3.4, 5.2, 6.3 and 184 times |I_h − I_2h|
there (at most 2.1, 2.0, 5.2 and 295 at cell Péclet 2–100), and the warning's
3 |I_h − I_2h| stayed below 1e-3 at 2 (c0 = 0.9) and 6 (c0 = 0.99) points off by 1.0e-3 to
2.5e-3, all at cell Péclet 130–1050."""

DIFFUSION_DOMINATED_FACTOR = 30.0
"""Where the cell Péclet number exceeds ``DIFFUSION_DOMINATED_CELL_PECLET``, the warning
fires once 30 |I_h − I_2h| exceeds the tolerance (3 |I_h − I_2h| elsewhere): on the atlas
above, no point off by more than 1e-3 then goes unwarned, at the cost of 10–24 more warnings
(per 1600 points) where the 384 × 192 grid agrees within 1e-3 (itself far from resolved
there)."""


def rising_share(lam, c0):
    """r, the feed fraction of the species that rises: 1 − c0 for Λ ≥ 0 (c0 is the small,
    sinking species' feed), c0 for the large-particle equation (Λ < 0)."""
    return jnp.where(lam >= 0, 1.0 - c0, c0)


def deposit_jump_limit(lam, c0):
    """The deposit jump that a resolved solve may show, per point:
    ``DEPOSIT_JUMP_LIMIT`` · √min(1, 2 r), r the feed fraction of the rising species
    (:func:`rising_share`).

    Where the rising species is a minority its deposit, at the end wall, is a short stretch:
    at c0 = 0.8 and 0.9 the plane's default-grid points with jumps 0.073–0.098 (0.059–0.1)
    were resolved yet off by up to 1.4e-3 (2.1e-3) in I_d (22 and 44 of ~630 resolved points;
    ``benchmarks/status_derivatives.py --c0``); under √min(1, 2r) times 0.1 (0.063, 0.045)
    none was off by more than 1e-3. For r ≥ 1/2 it is ``DEPOSIT_JUMP_LIMIT``."""
    return DEPOSIT_JUMP_LIMIT * jnp.sqrt(jnp.minimum(1.0, 2.0 * rising_share(lam, c0)))


BOUND_LIMIT_RELATIVE = {"float64": 1e-6, "float32": 1e-3}
"""A resolved field stays within [0, 1] to this fraction of the rarer species' feed,
min(c0, 1 − c0), as well as to the grid's bound tolerance (the safeguard's, absolute): where
one species is a trace the absolute tolerance alone lets its deposit go negative by more than
the feed (at c0 = 1e-11, (Λ, Pe) = (30, 19.4) the default grid's deposit reached −3.4 c0 with
no step redone and I_d 17 % off). The relative limit binds only below c0 ≈ 5e-4 (float64) and
1e-2 (float32), so over the feeds of the benchmarks the flag is the safeguard's."""


def bound_limit(c0, grid: Grid):
    """``SolveStatus.bound_limit`` per point: the grid's bound tolerance, or
    ``BOUND_LIMIT_RELATIVE`` times min(c0, 1 − c0) where that is smaller."""
    c0 = jnp.asarray(c0)
    relative = BOUND_LIMIT_RELATIVE[computed_dtype(grid)] * jnp.minimum(c0, 1.0 - c0)
    return jnp.minimum(jnp.asarray(grid.tolerances()[0], c0.dtype), relative)


TRACE_COUNT = {"solve": 0}
"""Number of times the solver has been traced (compiled), for tests and benchmarks."""


class SolveStatus(NamedTuple):
    """What the solver knows about the quality of a solve.

    Attributes:
        fallback_steps: x steps that the safeguard redid with backward Euler (0 on smooth
            cases); each one is locally first order.
        bound_violation: max distance of the field outside [0, 1]; CN steps beyond 5e-10
            are redone by the safeguard.
        newton_increment: largest final Newton increment of any step (convergence).
        deposit_jump: largest change of the deposit c(x, −1) between consecutive deposit
            points: above ``DEPOSIT_JUMP_LIMIT`` a front on the bed crosses too few x
            stations.
        cell_peclet: max cell Péclet number of the flux's central part: Pe (|w| + |Λ| h) Δz
            for the capped flux (above 2 it adds numerical diffusion where the grid cannot
            resolve the layer), Pe |w| Δz for the fitted flux (exact for segregation at any
            cell Péclet number; its advection is central).
        converged: every step's Newton iteration met its tolerance (False, with NaN values,
            for a point outside the model's range that was traced past the input checks).
        deposit_jump_limit: the largest ``deposit_jump`` of a resolved solve at this point's
            feed (:func:`deposit_jump_limit`: ``DEPOSIT_JUMP_LIMIT`` where the rising species
            makes up at least half of the feed, less where it is a minority).
        bound_limit: the largest ``bound_violation`` of a resolved solve (:func:`bound_limit`):
            the grid's bound tolerance (``Grid.tolerances()``; 5e-10 in float64, 1e-5 in
            float32), the one the safeguard holds each Crank–Nicolson step to, and less where
            one species is a trace of the feed. It matters where no step is checked
            (``Grid(safeguard=False)``) and at such feeds.
        first_order: True where every x step is backward Euler (``scheme="backward_euler"``,
            with ``richardson=True`` too): its x error ~ C Δx is one the other checks do not
            see (at (Λ, Pe) = (0.83, 19.4) the 96 × 48 grid is off by 2.2e-2 with no step
            redone), so such a solve is never called resolved.
        tabulated: True where I_d was read off the tabulated intensity
            (:func:`segjax.tabulated_intensity`, a map's ``table=True``) instead of solved.
            Nothing was marched there: the numeric fields are NaN, ``fallback_steps`` 0 and
            ``converged`` True, and the point is resolved, the table being within 1e-3 of
            converged I_d over its whole domain (worst measured 7.1e-4).
    """

    fallback_steps: jnp.ndarray
    bound_violation: jnp.ndarray
    newton_increment: jnp.ndarray
    deposit_jump: jnp.ndarray
    cell_peclet: jnp.ndarray
    converged: jnp.ndarray
    deposit_jump_limit: jnp.ndarray
    bound_limit: jnp.ndarray
    first_order: jnp.ndarray | bool = False
    tabulated: jnp.ndarray | bool = False

    @property
    def resolved(self):
        """True where the grid resolved the solution: Newton converged, no step fell back
        to backward Euler, the field stayed in [0, 1] to ``bound_limit``, the cell Péclet
        number stayed ≤ 2 (no added diffusion), the deposit changed by at most
        ``deposit_jump_limit`` from one deposit point to the next (a front on the bed spread
        over ≳ 10 x stations), and the scheme is not first order throughout
        (``first_order``); or where the value was read off the table (``tabulated``)."""
        solved = (self.converged & (self.fallback_steps == 0) & (self.cell_peclet <= 2.0)
                  & (self.bound_violation <= self.bound_limit)
                  & (self.deposit_jump <= self.deposit_jump_limit)
                  & ~jnp.asarray(self.first_order, bool))
        return solved | jnp.asarray(self.tabulated, bool)


class Solution(NamedTuple):
    """Result of :func:`solve`. Arrays broadcast over the input shape ``...``.

    Attributes:
        x: deposit points x_n / L: the stations, shape (num_x + 1,), and for
            ``scheme="tr_bdf2"`` each step's stage point too, shape (2 num_x + 1,); with
            ``Grid(grading="front")`` each heap's own stations, ``...`` × (num_x + 1).
        z: nodes z / δ, shape (num_z + 1,); with ``Grid(z_grading="interface")`` and
            ``return_field=True`` each station's nodes, ``...`` × (num_x + 1, num_z + 1)
            (without the field, the uniform nodes the march starts from).
        weights: quadrature weights of the deposit points (Σ = 1), ``...`` × (len(x),).
        deposit: c(x_n, −1), the concentration frozen into the bed.
        intensity: Danckwerts' I_d, shape ``...``.
        status: :class:`SolveStatus`.
        field: c(x_n, z_i), shape ``...`` × (len(x), num_z + 1), or None.
    """

    x: jnp.ndarray
    z: jnp.ndarray
    weights: jnp.ndarray
    deposit: jnp.ndarray
    intensity: jnp.ndarray
    status: SolveStatus
    field: jnp.ndarray | None = None


def _solve_flat(lam, pe, c0, *, grid: Grid, output: str):
    """March a flat batch (B,) of (Λ, Pe, c0); outputs carry the batch axis first."""
    dtype = jnp.dtype(grid.dtype)
    geometry = column_geometry(grid.num_z)
    column = Column.from_geometry(geometry, dtype)
    physics = Physics(lam=lam.astype(dtype), inv_pe=(1.0 / pe).astype(dtype), c0=c0.astype(dtype))
    if grid.grading == "front":
        stations, phi = _front_stations(physics, grid)  # (num_x + 1, B) each
        dx = jnp.diff(stations, axis=0)
    else:
        stations = None
        phi = jnp.asarray(grid.distance_to_wall(), dtype)
        dx = jnp.asarray(np.diff(grid.x_stations()), dtype)
    _, newton_tol = grid.tolerances()
    fitted = grid.flux == "fitted"
    marcher = fitted_march if fitted else march
    first, second, status, stacked = marcher(physics, column, phi, dx, grid, output)
    # h is largest at the feed (1 − x = 1); on moving nodes the march measured every station.
    peclet = status.cell_peclet
    if peclet is None:
        peclet = cell_peclet(column.batch_last(), Physics(*(a[None] for a in physics)), 1.0,
                             segregation=not fitted)
    # Inputs outside the model's range that arrive traced (under jit, vmap or grad: not
    # inspectable on the host, ``_prepare``) give NaN and an unconverged, unresolved status
    # instead of a plausible number (c0 = 1.5 gave I_d = −1.44; Pe < 0 a value near Pe = ∞;
    # |Λ| = 1e30 a converged deposit that held twice the fed grains).
    computed = computed_dtype(grid)
    valid = solvable(lam, pe, computed) & (c0 > 0) & (c0 < 1)
    full_status = SolveStatus(*status[:4], cell_peclet=peclet,
                              converged=(status.newton_increment <= newton_tol) & valid,
                              deposit_jump_limit=deposit_jump_limit(physics.lam, physics.c0),
                              first_order=jnp.full(physics.lam.shape,
                                                   grid.scheme == "backward_euler"),
                              bound_limit=bound_limit(physics.c0, grid),
                              tabulated=jnp.zeros(physics.lam.shape, bool))
    # A factor NaN, not a selection: jnp.where would give such a point a zero derivative
    # (jax.grad at c0 = 1.5 was 0.0), which a fit or an optimiser takes for a flat optimum.
    poison = jnp.where(valid, 1.0, jnp.nan).astype(first.dtype)
    intensity = intensity_from_moments(first, second, physics.c0) * poison
    if output == "intensity":
        return intensity, full_status
    moved = ()  # each station's z nodes, where they move
    if fitted:
        values, weights = stacked  # (P − 1[, N_z + 1], B), (P, B)
        weights = weights.T
    else:
        values, theta, *moved = stacked  # (num_x[, N_z + 1], B), (num_x, B)
        weights = jax.vmap(quadrature_weights, in_axes=(None if dx.ndim == 1 else 1, 1))(
            dx, theta)
    if output == "deposit":
        bottom = values.T
    else:
        field = jnp.transpose(values, (2, 0, 1))  # (B, P − 1, N_z + 1)
        field = physics.c0[:, None, None] + jnp.concatenate(
            [jnp.zeros((field.shape[0], 1, field.shape[2]), dtype), field], axis=1)
        bottom = field[:, 1:, 0] - physics.c0[:, None]
    deposit = poison[:, None] * (physics.c0[:, None] + jnp.concatenate(
        [jnp.zeros((bottom.shape[0], 1), dtype), bottom], axis=1))
    nodes = None
    if moved:  # each station's nodes, (B, num_x + 1, N_z + 1)
        start = jnp.broadcast_to(jnp.asarray(geometry.z_nodes, dtype)[None, :, None],
                                 (1, grid.num_z + 1, physics.lam.shape[0]))
        nodes = jnp.transpose(jnp.concatenate([start, moved[0]]), (2, 0, 1))
    if output == "field":
        field = poison[:, None, None] * field
    return (intensity, full_status, weights, deposit, (field if output == "field" else None),
            None if stations is None else stations.T, nodes)


def prepass_front(physics: Physics, grid: Grid):
    """The front's (position, width, drop) measured on the two coarse pre-passes
    (``_stations.front_parameters``, not rounded), each (B,); no derivative."""
    lam, inv_pe, c0 = (jax.lax.stop_gradient(leaf) for leaf in physics)
    located = []
    for num_x, num_z in prepass_grids():
        prepass = dataclasses.replace(grid, num_x=num_x, num_z=num_z, grading="quadratic",
                                      z_grading="uniform", **PREPASS_SCHEME)
        _, _, _, deposit, _, _, _ = _solve_flat(lam, 1.0 / inv_pe, c0, grid=prepass,
                                                output="deposit")
        located += [jnp.asarray(prepass.x_stations(), deposit.dtype), deposit]
    return front_parameters(*located[:2], c0, *located[2:])


def _front_stations(physics: Physics, grid: Grid):
    """Stations that follow each heap's deposit front (``segjax._stations``): inside the
    table of ``segjax._front_table`` the cluster is read off it (smooth in the parameters,
    differentiated); outside, the pre-passes measure it (rounded, no derivative). The
    pre-passes run only where some heap of the batch lies outside the table."""
    *table, inside = tabulated_cluster(*physics)

    def measured():
        rounded = round_cluster(*cluster(*prepass_front(physics, grid)))
        return tuple(jnp.where(inside, a, b) for a, b in zip(table, rounded, strict=True))

    # all_of_batch: under a user's vmap too, one predicate for every mapped case, a cond.
    position, width, share = jax.lax.cond(all_of_batch(inside), lambda: tuple(table),
                                          measured)
    return front_stations(grid.num_x, position, width, share, physics.lam.dtype)


@functools.partial(jax.jit, static_argnames=("grid", "output"))
def _batched(lam, pe, c0, *, grid: Grid, output: str):
    TRACE_COUNT["solve"] += 1
    shape = jnp.broadcast_shapes(lam.shape, pe.shape, c0.shape)
    flat = [jnp.broadcast_to(a, shape).reshape(-1) for a in (lam, pe, c0)]
    out = _solve_flat(*flat, grid=grid, output=output)
    return jax.tree_util.tree_map(lambda a: a.reshape(shape + a.shape[1:]), out)


def _check_switches(tolerance, **switches):
    """The options of :func:`solve` and :func:`intensity`: the warning's tolerance in (0, 1),
    and switches that are True or False (a string such as "no" is truthy: refused)."""
    check_number("tolerance", tolerance, low=0.0, high=1.0)
    for name, value in switches.items():
        check_bool(name, value)


def _strictest_dtype(grids) -> str:
    """The computed dtype whose solvable range is the narrowest over ``grids``."""
    return "float32" if any(computed_dtype(g) == "float32" for g in grids) else "float64"


def solvable(lam, pe, dtype: str):
    """Per point, whether the march solves (Λ, Pe) in ``dtype`` (``SOLVABLE_LAM``,
    ``SOLVABLE_PE``; NaN is not): the one rule of :func:`check_solvable`, of the host-side
    :func:`unsolvable` and of the NaN that a traced point outside it gets."""
    return ((jnp.abs(lam) <= SOLVABLE_LAM[dtype]) & (pe >= SOLVABLE_PE[dtype])
            & jnp.isfinite(pe))


def unsolvable(lam, pe, *grids: Grid) -> np.ndarray:
    """Per point of concrete (Λ, Pe), whether it lies beyond what the march solves on one of
    ``grids`` (a NumPy mask of :func:`solvable`)."""
    return ~np.asarray(solvable(np.asarray(lam, float), np.asarray(pe, float),
                                _strictest_dtype(grids)))


def check_feed(c0, *grids: Grid):
    """A ValueError naming c0 where a concrete one lies outside [``SOLVABLE_FEED``, 1) for
    the computed dtype of every one of ``grids``."""
    dtype = _strictest_dtype(grids)
    check_range("c0", c0, low=SOLVABLE_FEED[dtype], high=1.0, low_open=False,
                unit=f"(a smaller feed has an I_d ∝ c0 whose square underflows in {dtype})")


def check_solvable(lam, pe, *grids: Grid):
    """A ValueError naming Λ or Pe where a concrete one lies beyond what the march solves in
    the computed dtype of every one of ``grids`` (``SOLVABLE_LAM``, ``SOLVABLE_PE``; the feed:
    :func:`check_feed`)."""
    dtype = _strictest_dtype(grids)
    check_range("lam", lam, low=-SOLVABLE_LAM[dtype], high=SOLVABLE_LAM[dtype], low_open=False,
                high_open=False, unit=f"(signed; negative = large-particle equation; beyond, a "
                                      f"{dtype} solve no longer conserves mass, and I_d is "
                                      "saturated long before)")
    check_range("pe", pe, low=SOLVABLE_PE[dtype], low_open=False,
                unit=f"(below, a {dtype} solve fails; the heap is mixed there, I_d ∝ Pe²)")


def _prepare(lam, pe, c0, species, grid, output="intensity"):
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a segjax.Grid; got {grid!r}")
    batch = int(np.prod(point_shape(lam=lam, pe=pe, c0=c0)))
    check_solve(grid.num_x, grid.num_z, batch, output)  # before anything is allocated
    warn_if_long(grid, batch)
    if grid.dtype == "float64" and not jax.config.jax_enable_x64:
        _warn_float32(grid)
    dtype = computed_dtype(grid)
    check_range("c0", c0, low=0.0, high=1.0)
    check_solvable(lam, pe, grid)
    check_feed(c0, grid)
    feed = concrete(c0, "c0")
    if feed is not None and dtype != "float64":
        rounded = np.asarray(feed, dtype=dtype)
        edge = (rounded <= 0) | (rounded >= 1)
        if np.any(edge):
            raise ValueError(f"c0 = {float(np.ravel(feed)[np.argmax(np.ravel(edge))]):.10g}"
                             f" rounds to 0 or 1 in {dtype}: solve it in float64 "
                             "(Grid(dtype='float64'), with JAX's 64-bit mode on)")
    check_species(species, lam)
    lam = jnp.asarray(lam, dtype=float)
    if species == "large":  # a traced negative Λ as well would solve the small equation: NaN
        lam = jnp.where(lam >= 0, -lam, jnp.nan)
    return lam, jnp.asarray(pe, dtype=float), jnp.asarray(c0, dtype=float)


def _has_half_grid(grid) -> bool:
    try:
        grid.coarsened()
    except ValueError:
        return False
    return True


@functools.cache
def _warn_float32(grid):
    warnings.warn("Grid(dtype='float64') computes in float32: JAX's 64-bit mode is off "
                  "(SEGJAX_ENABLE_X64=0 at import, or jax_enable_x64 disabled). Enable it with "
                  "jax.config.update('jax_enable_x64', True), or ask for "
                  "Grid(dtype='float32') to say what you get.", stacklevel=4)


def _advice(grid):
    """What the unresolved warning recommends for ``grid``."""
    if grid.status_is_conservative():
        return ("On front stations with moving z nodes as fine as segjax.Grid.stiff() the flag "
                "is conservative where Λ·Pe ≳ 100 (measured within ~1e-3 up to Λ·Pe = 1e6); "
                "larger num_x and num_z refine it.")
    if grid.grading == "front" and grid.z_grading == "interface":
        return ("On front stations with moving z nodes coarser than segjax.Grid.stiff() "
                "(1024 × 128) the error where Λ·Pe ≳ 100 was measured up to ~1e-2 (96 × 48: "
                "70 % of the (Λ, Pe) plane within 1e-3); segjax.Grid.stiff() is within ~1e-3 "
                "there.")
    return ("Use a finer grid: segjax.Grid.stiff() where Λ·Pe ≳ 100 (front stations and moving "
            "z nodes; within ~1e-3 up to Λ·Pe = 1e6), otherwise segjax.Grid.accurate() or "
            "segjax.Grid.for_tolerance(...).")


def _limits(limit) -> str:
    """'limit 0.09', or 'limits 0.0402–0.09' where a batch's feeds give several."""
    low, high = float(np.min(limit)), float(np.max(limit))
    return f"limit {low:.3g}" if low == high else f"limits {low:.3g}–{high:.3g}"


def warned(difference, resolved, cell_peclet, tolerance):
    """Per point, whether the unresolved warning reports it (NumPy arrays of one shape):
    unresolved, and 3 |I_h − I_2h| above ``tolerance`` (``difference`` = |I_h − I_2h|), or
    30 |I_h − I_2h| where the cell Péclet number exceeds ``DIFFUSION_DOMINATED_CELL_PECLET``.
    (An unconverged Newton iteration is warned about wherever it occurs.)"""
    factor = np.where(cell_peclet > DIFFUSION_DOMINATED_CELL_PECLET,
                      DIFFUSION_DOMINATED_FACTOR, 3.0)
    return ~resolved & (factor * difference > tolerance)


def _table_hint(lam, pe, c0, species, reported) -> str:
    """For an I_d-only call: the sentence that names :func:`segjax.tabulated_intensity`
    where some of the ``reported`` points (a mask of the broadcast shape) lie in the table's
    domain (|Λ|, Pe and the small species' feed; a negative Λ or ``species="large"`` means
    c0 is the large species' feed), else ''."""
    from ._table import (
        FEED_DOMAIN,
        LAM_DOMAIN,
        PE_DOMAIN,
        TABLE_TOLERANCE,
        solve_in_table_domain,
    )

    inside = solve_in_table_domain(lam, pe, c0, species) & reported
    if not np.any(inside):
        return ""
    return (f" For I_d alone, segjax.tabulated_intensity reads converged values off a table "
            f"(within {TABLE_TOLERANCE:g} over Λ ∈ [{LAM_DOMAIN[0]:g}, {LAM_DOMAIN[1]:g}], Pe ∈ "
            f"[{PE_DOMAIN[0]:g}, {PE_DOMAIN[1]:g}], c0 ∈ [{FEED_DOMAIN[0]:g}, "
            f"{FEED_DOMAIN[1]:g}]; {int(np.sum(inside))} of the {int(np.sum(reported))} "
            "case(s) above lie there) in microseconds, with derivatives; "
            "segjax.phase_map(..., table=True) maps with it.")


def _warn_if_unresolved(lam, pe, c0, species, grid, value, status, tolerance, coarse=None,
                        intensity_only=False):
    """Warn, with a Richardson estimate, where an unresolved solve may miss ``tolerance``.

    ``coarse``: I_d on ``grid.coarsened()`` where the caller has it (``richardson=True`` on a
    second-order scheme; an extrapolation in x alone warns by :func:`_warn_unestimated`);
    ``value`` is then I_d on ``grid`` itself, not the extrapolation, whose error at an
    unresolved point (first order: 2/3 |I_h − I_2h|) the estimate 3 |I_h − I_2h| bounds too.
    ``intensity_only``: the caller returns I_d alone (:func:`intensity`), so the warning also
    names the table of converged I_d where the points it reports lie in its domain."""
    resolved = concrete(status.resolved)
    if resolved is not None and not _has_half_grid(grid):
        resolved = np.zeros_like(resolved)  # a grid without a half grid resolves nothing
    # Under a transformation (grad, vmap, jit) the values are tracers even where the status
    # is concrete: no estimate can be computed, and the status is the caller's to read.
    if resolved is None or concrete(value) is None:
        return
    # Impossible values are warned about by themselves; the estimate is of the others.
    impossible = warn_if_impossible(lam, pe, grid, np.asarray(concrete(value)))
    resolved = resolved.astype(bool) | impossible
    if np.all(resolved):
        return
    possible = ~impossible
    try:
        half = grid.coarsened()
    except ValueError:  # no half grid: the grid is too coarse for an estimate
        half = None
    if half is None:
        warnings.warn(f"the grid (num_x={grid.num_x}, num_z={grid.num_z}) is too coarse to "
                      "resolve or to estimate its error; use a finer grid, e.g. "
                      "segjax.Grid()", stacklevel=3)
        return
    if coarse is None:
        coarse = intensity(lam, pe, c0=c0, species=species, grid=half, warn=False)
    # Resolved and second order, I_h − I ≈ (I_2h − I_h) / 3. Unresolved cases converge at
    # first order at best, and the stability atlas shows the half grid still outside the
    # asymptotic range there (true errors up to ~3.5× |I_h − I_2h|), hence the factor 3.
    difference = np.abs(np.asarray(value) - np.asarray(coarse))
    estimate = np.where(resolved, 0.0, 3.0 * difference)
    cell_peclet = concrete(status.cell_peclet)
    reported = warned(difference, resolved, cell_peclet, tolerance)
    if not np.any(reported) and np.all((concrete(status.converged) > 0) | impossible):
        return
    diffusive = reported & (cell_peclet > DIFFUSION_DOMINATED_CELL_PECLET)

    def of_possible(field):  # a status field at the cases whose I_d is possible
        return np.broadcast_to(np.asarray(concrete(field)), possible.shape)[possible]

    worst = int(np.argmax(estimate))
    hint = _table_hint(lam, pe, c0, species, reported) if intensity_only else ""
    dominated = (
        f" At {int(np.sum(diffusive))} case(s) the grid's numerical diffusion exceeds 1/Pe "
        f"more than {DIFFUSION_DOMINATED_CELL_PECLET / 2:g}-fold (cell Péclet above "
        f"{DIFFUSION_DOMINATED_CELL_PECLET:g}): there the half-grid difference can be far "
        "below the error (measured: up to 184 times), and I_d hardly depends on Pe."
        if np.any(diffusive) else "")
    warnings.warn(
        f"the grid (num_x={grid.num_x}, num_z={grid.num_z}) does not resolve "
        f"{int(np.sum(~resolved))} of {resolved.size} case(s): cell Péclet up to "
        f"{float(np.max(of_possible(status.cell_peclet))):.3g}, up to "
        f"{int(np.max(of_possible(status.fallback_steps)))} backward-Euler fallback steps, "
        f"{_bounds_clause(of_possible(status.bound_violation), of_possible(status.bound_limit))}"
        f"deposit jumps up to {float(np.max(of_possible(status.deposit_jump))):.3g} between x "
        f"stations ({_limits(of_possible(status.deposit_jump_limit))}), "
        f"Newton converged everywhere: {bool(np.all(of_possible(status.converged) > 0))}; "
        f"{_first_order_clause(status)}"
        f"estimated I_d error up to {float(estimate.ravel()[worst]):.2e} (3 × the difference "
        f"to the half grid; tolerance {tolerance:g}).{dominated} {_advice(grid)}{hint}",
        stacklevel=3,
    )


def warn_if_impossible(lam, pe, grid, value, stacklevel=4) -> np.ndarray:
    """Warn, naming the first such case, where I_d is NaN or outside [0, 1] (checked inputs
    are valid, so only a march whose columns left [0, 1] gives that); returns where. No
    half-grid estimate is made of those: a difference to such a value estimates nothing.
    ``stacklevel``: that of the user's call (4 from :func:`solve` and :func:`intensity`)."""
    bad = ~possible_intensity(value)
    if not np.any(bad):
        return bad
    at = np.unravel_index(int(np.flatnonzero(bad.ravel())[0]), bad.shape)
    lam_first = float(np.broadcast_to(np.asarray(lam, dtype=float), bad.shape)[at])
    pe_first = float(np.broadcast_to(np.asarray(pe, dtype=float), bad.shape)[at])
    cause = ("without the safeguard (Grid(safeguard=False)) Crank–Nicolson overshoots at sharp "
             "fronts and its columns leave [0, 1]; keep safeguard=True (the default), which "
             "redoes such steps with backward Euler" if not grid.safeguard else
             "the columns left [0, 1] even with the safeguard's retries; use a finer grid, "
             "e.g. segjax.Grid.stiff()")
    warnings.warn(f"I_d is NaN or outside [0, 1] at {int(np.sum(bad))} of {bad.size} case(s), "
                  f"the first I_d = {float(value[at]):.4g} at Λ = {lam_first:.4g}, Pe = "
                  f"{pe_first:.4g}: {cause}.", stacklevel=stacklevel)
    return bad


def _bounds_clause(violation, limit) -> str:
    """The warning's words for fields outside [0, 1] beyond ``SolveStatus.bound_limit``, or ''."""
    beyond = np.asarray(violation) > np.asarray(limit)
    if not np.any(beyond):
        return ""
    return (f"the field outside [0, 1] by up to {float(np.max(violation)):.2g} at "
            f"{int(np.sum(beyond))} case(s) (limit {float(np.min(limit)):.2g}), ")


def _first_order_clause(status) -> str:
    """The warning's words for a first-order scheme (``SolveStatus.first_order``), or ''."""
    first_order = concrete(jnp.asarray(status.first_order))
    if first_order is None or not np.any(first_order):
        return ""
    return ("every x step is backward Euler (scheme 'backward_euler', first order in x: "
            "never called resolved); ")


def solve(lam, pe, *, c0=0.5, species="small", grid: Grid | None = None, return_field=False,
          warn=True, tolerance=1e-3) -> Solution:
    """Solve the steady segregation problem of the bounded heap for given (Λ, Pe).

    Solves ∂x(u c) + ∂z [w c ∓ Λ h c(1 − c) − (1/Pe) ∂z c] = 0 on x ∈ [0, 1], z ∈ [−1, 0]
    with c(0, z) = c0 and zero segregation + diffusion flux at z = 0, −1 (docs/model.md); the
    method is described in ``segjax._numerics``.

    Args:
        lam: segregation number Λ = |S| L / δ² (dimensionless). Signed: a negative Λ solves
            the large-particle ('+') equation, the same as ``species="large"``. |Λ| ≤ 1e12
            (1e6 in float32; ``SOLVABLE_LAM``).
        pe: Péclet number Pe = 2 q δ / (D L) ≥ 1e-12 (1e-4 in float32; ``SOLVABLE_PE``).
        c0: feed concentration of the species solved for, in [1e-150, 1) (1e-16 in
            float32; ``SOLVABLE_FEED``: a trace feed's I_d ∝ c0 underflows below).
        species: ``"small"`` (c = c_s, default) or ``"large"`` (c = c_l = 1 − c_s; pass the
            large-particle feed fraction as c0).
        grid: the discretisation, :class:`Grid` (default: ``Grid.default()``).
        return_field: also return c on every (x, z) node (memory ∝ num_x · num_z).
        warn: for concrete inputs that the grid does not resolve (``status.resolved``),
            estimate the I_d error against the half grid and warn if it exceeds ``tolerance``
            or if Newton did not converge. Costs one coarse solve, only when unresolved.
        tolerance: the I_d error accepted silently (default 1e-3).

    Returns:
        :class:`Solution`; arrays carry the broadcast shape of (lam, pe, c0) in front.

    Example:
        The heap of the paper's Fig. 7 (1 mm and 2 mm beads, Λ ≈ 0.83, Pe ≈ 19.4); the
        deposit carries all the fed mass, c0 = 0.5:

        >>> import numpy as np
        >>> import segjax
        >>> solution = segjax.solve(0.83, 19.4)
        >>> round(float(solution.intensity), 2)
        0.48
        >>> round(float(np.sum(solution.weights * solution.deposit)), 12)
        0.5
    """
    grid = Grid() if grid is None else grid
    _check_switches(tolerance, return_field=return_field, warn=warn)
    output = "field" if return_field else "deposit"
    lam_, pe_, c0_ = _prepare(lam, pe, c0, species, grid, output)
    intensity, status, weights, deposit, field, stations, nodes = _batched(
        lam_, pe_, c0_, grid=grid, output=output)
    if warn:
        _warn_if_unresolved(lam, pe, c0, species, grid, intensity, status, tolerance)
    geometry = column_geometry(grid.num_z)
    dtype = jnp.dtype(grid.dtype)
    return Solution(
        x=jnp.asarray(grid.deposit_stations(), dtype) if stations is None else stations,
        z=jnp.asarray(geometry.z_nodes, dtype) if nodes is None else nodes,
        weights=weights,
        deposit=deposit,
        intensity=intensity,
        status=status,
        field=field,
    )


def intensity(lam, pe, *, c0=0.5, species="small", grid: Grid | None = None, return_status=False,
              warn=True, tolerance=1e-3, richardson=False):
    """Danckwerts' intensity of segregation I_d of the deposit, for given (Λ, Pe).

    The lean path of :func:`solve`: the march carries one column and two running sums
    (Σ w (c − c0), Σ w (c − c0)²), so memory does not grow with num_x.

    Args:
        lam, pe, c0, species, grid: as in :func:`solve`.
        return_status: also return the :class:`SolveStatus`.
        warn, tolerance: as in :func:`solve`.
        richardson: also solve on the half grid of ``grid.richardson_half()`` and return
            the extrapolation (2^p I_h − I_2h)/(2^p − 1), which removes the leading error
            term. Crank–Nicolson (the default) and TR-BDF2: half num_x and num_z (1/4 of the
            cost), p = 2; worth it where the grid resolves the solution
            (``status.resolved``), ~10–30× more accurate there; where steps fell back to
            first order it gains little (and the status says so). Backward Euler: half
            num_x only (1/2 of the cost), p = 1, which removes its x error at sharp fronts
            too: ``Grid(num_x=192, scheme="backward_euler", grading="front",
            z_grading="interface")`` extrapolated so is within 1e-3 at 93 % of the 40 × 40
            (Λ, Pe) plane of docs/measurements.md ("Backward Euler extrapolated in x"; the
            default grid: 52 %), but it has no error estimate: never ``status.resolved``
            (``first_order``), and with ``warn`` it says so instead of estimating.

    Returns:
        I_d with the broadcast shape of the inputs (and the status if asked).

    Example:
        Arrays are one batched solve; I_d grows with Λ and vanishes without segregation:

        >>> import numpy as np
        >>> import segjax
        >>> values = segjax.intensity(np.array([0.0, 0.5, 0.83]), 19.4)
        >>> tuple(round(float(v), 2) for v in values)
        (0.0, 0.26, 0.48)
    """
    grid = Grid() if grid is None else grid
    _check_switches(tolerance, return_status=return_status, warn=warn, richardson=richardson)
    lam_, pe_, c0_ = _prepare(lam, pe, c0, species, grid)
    value, status = _batched(lam_, pe_, c0_, grid=grid, output="intensity")
    fine, coarse = value, None
    if richardson:
        half, order = grid.richardson_half()
        coarse, coarse_status = _batched(lam_, pe_, c0_, grid=half, output="intensity")
        value = (2.0**order * value - coarse) / (2.0**order - 1.0)
        # Both grids must be resolved, except that the deposit-jump limit applies to the
        # grid asked for: the half grid's jump is twice as large wherever the front is
        # resolved, and the extrapolation removes the error it stands for.
        # (``first_order`` is the grid's own, like the scheme it stands for.)
        status = jax.tree_util.tree_map(
            lambda a, b: jnp.maximum(a, b) if a.dtype != jnp.bool_ else a & b,
            status, coarse_status)._replace(deposit_jump=status.deposit_jump,
                                            first_order=status.first_order)
        if order == 1:  # the x difference estimates neither the z error nor what is left
            if warn and concrete(value) is not None:
                _warn_unestimated(grid)
            return (value, status) if return_status else value
    if warn:
        _warn_if_unresolved(lam, pe, c0, species, grid, fine, status, tolerance, coarse,
                            intensity_only=True)
    return (value, status) if return_status else value


def _warn_unestimated(grid):
    """The warning of an extrapolation in x alone (``richardson=True`` on backward Euler)."""
    warnings.warn(
        f"richardson=True on the backward-Euler grid (num_x={grid.num_x}, num_z={grid.num_z}) "
        "extrapolates in x alone: the result has no error estimate (the difference to the half "
        "grid sees neither the z error nor what the extrapolation leaves; over the 40 × 40 "
        "(Λ, Pe) plane 3 × it was below the true error at 25 of 1600 points, up to 44-fold) and "
        "is never called resolved. Measured with Grid(num_x=192, scheme='backward_euler', "
        "grading='front', z_grading='interface'): within 1e-3 at 93 % of that plane, up to "
        "8.3e-3 off. For values to a tolerance: segjax.refined_intensity.", stacklevel=3)

