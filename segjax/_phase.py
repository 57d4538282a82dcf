"""Phase maps: I_d over a grid of two control parameters, batched, chunked and sharded.

A phase map evaluates Danckwerts' intensity I_d (eq. 12) at every point of a grid in two of

    v_r (m/s), q (m²/s), ṁ (kg/s)          fill rate (one of the three)
    L (m)                                  flowing-layer length
    d_s, d_l, d̄ = (d_s + d_l)/2 (m), R     mixture (two of the four)

with the others fixed, or directly over (Λ, Pe). The control parameters go through the
scaling laws to (Λ, Pe) on the host (``segjax._controls``: eqs. 4, 8–10), and the points
are solved in chunks of a fixed size by the lean march, which carries one column of state per
point (memory independent of num_x).

Why chunks of a fixed size: the solver compiles once per input shape, so a map of any size
is cut into chunks of ``chunk_size`` points and the last one is padded (with copies of a real
point, so the padding cannot fail); a map of ten or ten million points compiles once, and the
device holds one chunk at a time. Batches smaller than a chunk (contour refinement) are padded
to one of at most four sizes chunk_size / 2^k, k = 0…3, none below ``MIN_BATCH`` unless the
chunk itself is smaller, so the number of compilations stays bounded.

Why shard_map and not automatic partitioning: each chunk is split along its batch axis over
all devices of a 1D mesh, and each device marches its own columns; the safeguard's "any column
rejected" test then stays local to a device instead of becoming a collective at every x step.
Results do not depend on the number of devices (each column is marched independently). With
several processes (``jax.distributed.initialize``) every process passes the same host arrays,
keeps its addressable shards, and the results are gathered back to all of them. On a machine
without accelerators, ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` (set before jax
is imported) gives N CPU devices, and the map then runs on N cores.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from ._constants import GRAVITY, ScalingConstants
from ._controls import MapAxes, Setup, axis_values, groups, make_setup
from ._grid import Grid
from ._intensity import possible_intensity
from ._kinematics import DEFAULT_HEAP_ANGLE_DEG
from ._limits import check_map
from ._refine import accepted, check_ladder, default_ladder, refine_points
from ._solve import SolveStatus, check_feed, check_solvable, unsolvable, warn_if_impossible
from ._solve import intensity as solve_intensity
from ._table import TABLE_TOLERANCE, in_table_domain, tabulated_points
from ._validate import check_bool, check_number

DEFAULT_CHUNK_SIZE = 1024
"""Points solved per compiled call (rounded up to a multiple of the number of devices). On the
2-core CPU a 10⁴-point map ran in 2.8–3.5 s with 1024 against 5.2–5.5 s with 256 on one
device, and in 1.5–1.6 s against 1.6–2.0 s over two (benchmarks/bench_phase.py, two runs
each); on an accelerator, pass 10⁴ or more."""

MIN_BATCH = 128
"""Smallest batch a small request is padded to when the chunk is larger (see _batch_size)."""


# -- batched evaluation ----------------------------------------------------------------------
@functools.lru_cache(maxsize=32)
def _chunk_solver(grid: Grid, devices: tuple):
    """The compiled chunk solve of ``grid``, batch axis sharded over ``devices``."""
    mesh = Mesh(np.array(devices), ("batch",))
    spec = PartitionSpec("batch")

    def local(lam, pe, c0):
        return solve_intensity(lam, pe, c0=c0, grid=grid, return_status=True, warn=False)

    # check_vma=False: the march's lax.cond mixes per-device and replicated values (θ of the
    # step), which the varying-axis check rejects although every device computes its own.
    solver = jax.jit(jax.shard_map(local, mesh=mesh, in_specs=(spec, spec, spec),
                                   out_specs=spec, check_vma=False))
    return solver, NamedSharding(mesh, spec)


def _batch_size(n: int, chunk: int, num_devices: int, min_batch: int = MIN_BATCH) -> int:
    """Compiled batch size for ``n`` points: a full chunk, or for small ``n`` the chunk halved
    up to three times, never below ``min_batch`` (:data:`MIN_BATCH`: below it a solve on the
    default grid costs less than a compilation, so small batches share one shape)."""
    size = chunk
    for _ in range(3):
        half = size // 2
        if half < max(n, min_batch) or half % num_devices:
            break
        size = half
    return size


def _to_devices(host: np.ndarray, sharding: NamedSharding):
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def _to_host(tree):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)


def solve_points(setup: Setup, lam: np.ndarray, pe: np.ndarray, *, progress=False,
                 description="I_d", min_batch=MIN_BATCH):
    """I_d and :class:`SolveStatus` (NumPy, flat) at flat arrays of (Λ, Pe), chunk by chunk.

    The points are solved in order of Λ: the columns that the safeguard redoes are the
    large-Λ ones, and grouped into the same chunks they leave the others' chunks without
    retries. Each column is marched on its own, so the order changes no result. With
    ``setup.table`` the points inside the table's domain are read off it
    (:func:`tabulated_points`, status ``tabulated``) and only the others are solved.
    """
    if setup.table:
        return _table_or_solve(setup, lam, pe, progress=progress, description=description,
                               min_batch=min_batch)
    order = np.argsort(np.ravel(lam), kind="stable")
    lam, pe = np.ravel(lam)[order], np.ravel(pe)[order]
    n = lam.size
    num_devices = len(setup.devices)
    chunk = -(-setup.chunk_size // num_devices) * num_devices
    size = _batch_size(n, chunk, num_devices, min_batch)
    solver, sharding = _chunk_solver(setup.grid, setup.devices)
    padded = -(-n // size) * size
    # Padding repeats the last point: a real, valid case that cannot fail, and that triggers
    # no safeguard retry that the point itself, in the same chunk, does not already trigger.
    inputs = [np.pad(np.asarray(a, float), (0, padded - n), mode="edge") for a in (lam, pe)]
    inputs.append(np.full(padded, setup.c0))
    pieces = []
    pending = None
    # Shown for one chunk too: it names the grid being compiled and solved, which can take
    # tens of seconds on a finer rung (a refined map was silent for 42 s).
    with tqdm(total=n, desc=description, unit="pt", disable=not progress,
              leave=False) as bar:
        for start in range(0, padded, size):
            # Dispatch chunk k + 1 before waiting for chunk k: the host prepares while it runs.
            result = solver(*(_to_devices(a[start:start + size], sharding) for a in inputs))
            if pending is not None:
                pieces.append(_to_host(pending))
                bar.update(size)
            pending = result
        pieces.append(_to_host(pending))
        bar.update(n - bar.n)
    def unsort(*parts):
        values = np.concatenate(parts)[:n]
        restored = np.empty_like(values)
        restored[order] = values
        return restored

    intensity, status = jax.tree_util.tree_map(unsort, *pieces)
    return intensity, SolveStatus(*status)


def _table_or_solve(setup: Setup, lam, pe, **options):
    """:func:`solve_points` with the points inside the table's domain read off the table."""
    lam, pe = np.ravel(np.asarray(lam, float)), np.ravel(np.asarray(pe, float))
    inside = in_table_domain(lam, pe, setup.c0)
    if not inside.any():
        return solve_points(dataclasses.replace(setup, table=False), lam, pe, **options)
    n = lam.size
    # Nothing was marched at a tabulated point: no step redone, no measure of a march.
    fields = dict(fallback_steps=np.zeros(n, np.int32), bound_violation=np.full(n, np.nan),
                  newton_increment=np.full(n, np.nan), deposit_jump=np.full(n, np.nan),
                  cell_peclet=np.full(n, np.nan), converged=np.ones(n, bool),
                  deposit_jump_limit=np.full(n, np.nan), bound_limit=np.full(n, np.nan),
                  first_order=np.zeros(n, bool), tabulated=inside.copy())
    intensity = np.full(n, np.nan)
    intensity[inside] = tabulated_points(lam[inside], pe[inside], setup.c0)
    if not inside.all():
        outside = ~inside
        value, status = solve_points(dataclasses.replace(setup, table=False), lam[outside],
                                     pe[outside], **options)
        intensity[outside] = value
        for name, part in status._asdict().items():
            part = np.asarray(part)
            field = fields[name]
            if field.dtype != part.dtype:
                field = fields[name] = field.astype(np.result_type(field, part))
            field[outside] = part
    return intensity, SolveStatus(**fields)


# -- the public map --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class PhaseMap(MapAxes):
    """I_d over a grid of two parameters. Arrays have shape (len(y), len(x)) (row = y).

    Attributes:
        x_name, y_name: the axes, names of ``segjax._controls.AXES`` (SI units; ``x_label``
            and ``y_label`` give 'description (unit)').
        x, y: axis values, SI.
        intensity: I_d at each point.
        lam, pe: (Λ, Pe) at each point.
        status: :class:`segjax.SolveStatus` of each point (NumPy arrays).
        setup: the fixed parameters, constants and grid, to evaluate further points.
        error: with ``refine=True``, the estimated I_d error of each point that left the
            map's grid (``segjax._refine.error_estimate``: about 2 or 3 × |I_k − I_{k−1}|
            between neighbouring grids of the ladder); NaN where the map's grid resolved the
            point. None without refinement.
        level: with ``refine=True``, which grid gave each value: 0 the map's grid, k the
            k-th grid of ``grids``. None without refinement.
        tolerance: the tolerance of the refinement (None without).
        grids: the refinement ladder (empty without).
    """

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    intensity: np.ndarray
    lam: np.ndarray
    pe: np.ndarray
    status: SolveStatus
    setup: Setup = dataclasses.field(repr=False)
    error: np.ndarray | None = None
    level: np.ndarray | None = None
    tolerance: float | None = None
    grids: tuple = ()

    @property
    def resolved(self) -> np.ndarray:
        """``SolveStatus.resolved`` of the grid that gave each value (Newton converged, no
        safeguard fallback, cell Péclet ≤ 2, no deposit jump; or read off the table,
        ``status.tabulated``); with refinement, True where the estimated error is within the
        tolerance, or (tolerance ≥ 1e-3, which the status was measured to bound) where that
        status is."""
        if self.error is None:
            return np.asarray(self.status.resolved, bool)
        return accepted(self.status.resolved, self.error, self.tolerance)

    @property
    def valid(self) -> np.ndarray:
        """True where I_d is resolved and possible: finite and in [0, 1]
        (``possible_intensity``)."""
        return self.resolved & possible_intensity(self.intensity)


def _check_solvable_points(lam, pe, names, axes, grids):
    """``check_solvable`` over a map's points; for a map over control parameters the error
    names the first point whose (Λ, Pe) the march cannot solve."""
    try:
        check_solvable(lam, pe, *grids)
    except ValueError as error:
        if set(names) == {"lam", "pe"}:
            raise
        lam_, pe_ = np.ravel(lam), np.ravel(pe)
        bad = unsolvable(lam_, pe_, *grids)
        at = int(np.flatnonzero(bad)[0]) if bad.any() else 0
        where = ", ".join(f"{n} = {float(np.ravel(a)[at]):g}" for n, a in zip(names, axes,
                                                                              strict=True))
        raise ValueError(f"the control parameters at {where} give (Λ, Pe) = "
                         f"({lam_[at]:g}, {pe_[at]:g}), which the march cannot solve: {error}"
                         ) from None


def phase_map(x_name: str, x_values, y_name: str, y_values, *, d_s=None, d_l=None, d_mean=None,
              R=None, v_r=None, q=None, m_dot=None, L=None, rho=None, f=None, T=None, W=None,
              alpha_deg=DEFAULT_HEAP_ANGLE_DEG, constants: ScalingConstants | None = None,
              g=GRAVITY, c0=0.5, grid: Grid | None = None, chunk_size=DEFAULT_CHUNK_SIZE,
              devices=None, progress=True, refine=False, tolerance=1e-3,
              ladder=None, table=False) -> PhaseMap:
    """Danckwerts' I_d over the grid ``x_values × y_values`` of two parameters.

    Each point goes control parameters → q = v_r L cos α (or q = ṁ L cos α / (ρ f T W)) →
    (|S|, δ, D) (eqs. 8–10) → Λ = |S| L / δ², Pe = 2 q δ / (D L) → steady march → I_d. The
    map is solved in compiled chunks of ``chunk_size`` points, sharded over ``devices``.

    Args:
        x_name, y_name: the axes, two of ``v_r, q, m_dot, L, d_s, d_l, d_mean, R`` or the
            pair ``lam, pe`` (see ``segjax._controls.AXES``).
        x_values, y_values: 1D arrays of axis values, SI units (m/s, m²/s, kg/s, m, –).
        d_s, d_l, d_mean, R: the mixture: diameters (m) and R = d_l/d_s; the axes and these
            must give exactly two of the four.
        v_r, q, m_dot: the fill rate, m/s, m²/s or kg/s; exactly one, as an axis or fixed.
        L: flowing-layer length, m (an axis or fixed).
        rho, f, T, W: for a mass feed: density (kg/m³), solid fraction, gap and bin width (m).
        alpha_deg: heap angle α in degrees (default 24°, ``DEFAULT_HEAP_ANGLE_DEG``).
        constants: scaling constants (the paper's by default); g: gravity, m/s².
        c0: feed concentration of small particles.
        grid: the discretisation (``segjax.Grid()`` by default).
        chunk_size: points per compiled call; memory holds one chunk.
        devices: JAX devices to shard over (default: all, ``jax.devices()``).
        progress: show a progress bar when the map takes more than one chunk.
        refine: re-solve the points that ``grid`` does not resolve on a ladder of finer
            grids until their estimated I_d error is within ``tolerance``
            (``segjax._refine``; by default 512 × 64, ``Grid.stiff()``, 2048 × 256 and
            4096 × 512, front stations with moving z nodes, float64 with the safeguard,
            whatever dtype and fields ``grid`` has: pass ``ladder`` for others). Measured
            on the 40 × 40 (Λ, Pe) plane, one core of a 2-core CPU: 935 of 1600 points
            refined in 39 s (≈ 41 ms per refined point; 85 s with compilation;
            ``benchmarks/results/refinement_40.md``).
        tolerance: the I_d error that refinement aims for (default 1e-3).
        ladder: the refinement's grids, each the previous one with num_x and num_z doubled;
            points climb from the first rung with more x stations × z nodes than ``grid``.
        table: read I_d off the tabulated intensity (:func:`segjax.tabulated_intensity`)
            at the points inside its domain (Λ ∈ [1e-2, 1e2], Pe ∈ [1, 1e3], c0 ∈ [0.1,
            0.9]): within 1e-3 of converged I_d there (worst measured 7.1e-4), where
            ``grid`` is unresolved at about half of that plane. The points outside it are
            solved on ``grid`` (and refined with ``refine``); ``status.tabulated`` says
            which were read. With ``refine``, ``tolerance`` must be at least 1e-3.
            Measured on the 40 × 40 (Λ, Pe) plane, 2-core CPU: 0.39 s on a first call and
            4 ms on a second, every point resolved and within 1e-3 of the converged
            references, against 77 s and 26 s with ``refine=True`` on the default grid
            (``benchmarks/results/phase_table.md``).

    Returns:
        :class:`PhaseMap`; its ``status``/``resolved`` say where the grid is insufficient
        (with ``refine``, where no grid of the ladder reached the tolerance).

    Example:
        I_d of 1 mm / 2 mm beads over five rise velocities and two layer lengths (rows: y,
        columns: x), on the coarse grid of quick figures; I_d falls as v_r rises:

        >>> import numpy as np, segjax
        >>> v_r = np.geomspace(1e-4, 1e-2, 5)                        # 0.1–10 mm/s
        >>> m = segjax.phase_map("v_r", v_r, "L", [0.5, 2.0], d_s=1e-3, d_l=2e-3,
        ...                      grid=segjax.Grid(num_x=48, num_z=24), progress=False)
        >>> m.intensity.shape
        (2, 5)
        >>> bool(np.all(np.diff(m.intensity, axis=1) < 0))
        True
        >>> bool(np.all((m.intensity >= 0) & (m.intensity <= 1)))
        True
    """
    axes = (x_name, y_name)
    fixed = dict(d_s=d_s, d_l=d_l, d_mean=d_mean, R=R, v_r=v_r, q=q, m_dot=m_dot, L=L)
    setup = make_setup(axes, fixed, feed=dict(rho=rho, f=f, T=T, W=W), alpha_deg=alpha_deg,
                       constants=constants, g=g, c0=c0, grid=grid, chunk_size=chunk_size,
                       devices=devices)
    x = axis_values(x_name, x_values)
    y = axis_values(y_name, y_values)
    check_map(x.size * y.size, setup.chunk_size, setup.grid.num_x, setup.grid.num_z)
    xx, yy = np.meshgrid(x, y)
    lam, pe = groups(setup, {x_name: xx, y_name: yy})
    check_bool("refine", refine)
    check_bool("progress", progress)
    check_number("tolerance", tolerance, low=0.0, high=1.0)
    check_bool("table", table)
    if table:
        if refine and tolerance < TABLE_TOLERANCE:
            raise ValueError(f"tolerance={tolerance:g} is below the {TABLE_TOLERANCE:g} the "
                             "tabulated intensity is measured to hold (table=True): pass "
                             "table=False to refine every point on the ladder")
        setup = dataclasses.replace(setup, table=True)
    if refine:
        ladder = check_ladder(default_ladder() if ladder is None else ladder, above=setup.grid)
    _check_solvable_points(lam, pe, (x_name, y_name), (xx, yy),
                           (setup.grid, *(ladder if refine else ())))
    check_feed(setup.c0, setup.grid, *(ladder if refine else ()))
    intensity, status = solve_points(setup, lam, pe, progress=progress,
                                     description=f"I_d({x_name}, {y_name})")
    shape = xx.shape
    extra = {}
    if refine:
        refined = refine_points(setup, lam.ravel(), pe.ravel(), intensity, status,
                                tolerance=tolerance, ladder=ladder, solve=solve_points,
                                progress=progress)
        intensity, status = refined.intensity, refined.status
        extra = dict(error=refined.error.reshape(shape), level=refined.level.reshape(shape),
                     tolerance=refined.tolerance, grids=refined.grids)
    warn_if_impossible(lam, pe, setup.grid, np.reshape(intensity, shape), stacklevel=3)
    return PhaseMap(
        x_name=x_name, y_name=y_name, x=x, y=y,
        intensity=intensity.reshape(shape), lam=lam, pe=pe,
        status=SolveStatus(*(np.reshape(a, shape) for a in status)), setup=setup, **extra,
    )
