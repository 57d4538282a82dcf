"""The discretisation: grid sizes, x grading, time-like scheme, iteration count, dtype.

Everything here is static (hashable): a change of grid compiles a new solver, a change of
Λ, Pe, c0 or the scaling constants does not.

Why the x grid is graded towards the feed and not the end wall: the uniform inlet column does
not satisfy the zero-flux conditions, so the deposit departs from c0 like √x. With x = ξ²
(ξ uniform) that departure is smooth in ξ and the march keeps its order. The end wall
(u → 0) is no singularity for the implicit march: its last step is a steady 1D solve.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from ._validate import check_choice, check_positive_int

SCHEMES = ("crank_nicolson", "backward_euler", "tr_bdf2")
FLUXES = ("capped", "fitted")
ADJOINTS = ("implicit", "unrolled")
_TOLERANCES = {"float64": (5e-10, 1e-6), "float32": (1e-5, 1e-3)}  # (bound, Newton)
GRADINGS = ("quadratic", "cosine", "uniform", "front")
Z_GRADINGS = ("uniform", "interface")
DTYPES = ("float64", "float32")
RETRY_CHUNK_COLUMNS = 32
"""Columns per chunk of the safeguard's retry (``Grid.retry_chunks`` None) from a batch of
``cyclic_reduction_min_batch`` columns up: on the 2-core CPU, over stiff heaps, chunks of 32
were 1.5–1.8× faster than 16 chunks at B = 48 to 144 and within 10 % of the best chunking
measured at B = 24 to 1600; in the paper's range, where few columns are redone, within 7 % of
16 chunks and 10 % of the best (``docs/measurements.md``)."""
FINEST_TOLERANCE = 1e-8
"""The smallest tolerance :meth:`Grid.for_tolerance` accepts (its grid: 28 800 × 14 400)."""
MIN_SCHEME_STEPS = 2
"""x steps a grid needs beyond its start-up steps; fewer leave I_d meaningless (one x step
gives I_d = 0 at every condition)."""


@dataclasses.dataclass(frozen=True)
class Grid:
    """Discretisation of the steady march (static: hashable, compiled into the solver).

    Attributes:
        num_x: number of steps in x (x stations: num_x + 1).
        num_z: number of intervals in z (nodes: num_z + 1).
        newton_iterations: fixed Newton iterations per step (3 leave ≲ 1e-12 in I_d).
        scheme: ``"crank_nicolson"`` (second order), ``"backward_euler"`` (first order,
            L-stable; bounded wherever its Newton iteration converges; never
            ``status.resolved``; with ``segjax.intensity(..., richardson=True)`` extrapolated
            in x, :meth:`richardson_half`) or ``"tr_bdf2"``
            (second order and L-stable, two implicit stages per step; only with
            ``flux="fitted"``).
        flux: the z flux. ``"capped"``: central, with numerical diffusion where the cell
            Péclet number exceeds 2 (it then replaces 1/Pe). ``"fitted"``: the exact two-point
            flux of the segregation–diffusion part (exact for the zero-flux state at any cell
            Péclet number, 1/Pe kept everywhere), face fluxes carried as unknowns; see
            ``segjax._numerics.fitted_flux``.
        safeguard: redo a step with backward Euler (and ``retry_iterations`` Newton
            iterations) when its column leaves [0, 1] by more than 5e-10 or its Newton
            iteration has not converged. This is what keeps sharp moving fronts (Λ·Pe ≳ 100)
            bounded; on smooth cases no step is redone. Each redone step is first order, and
            counted in ``status.fallback_steps``. Without it, Crank–Nicolson can overshoot
            (I_d > 1, or NaN) on stiff cases; with ``warn`` the solve then names such a
            case in a warning of its own. On moving z nodes a step whose column stayed
            in [0, 1] and whose Newton iteration alone had not converged is first continued
            by its own scheme (``newton_iterations`` more); only where that fails too is it
            redone by backward Euler.
        startup_steps: the first steps taken with backward Euler (Rannacher start-up): the
            uniform inlet column violates the boundary conditions, and CN would carry that
            incompatibility as an undamped oscillation. The x = ξ² steps there are O(num_x⁻²)
            long, so the order is kept.
        grading: ``"quadratic"`` (x = ξ², fine near the feed, shared by every heap; the
            default), ``"cosine"``, ``"uniform"``, or ``"front"``: the quadratic stations
            with a share moved to each heap's deposit front (``segjax._stations``; capped
            flux only), placed from a table of the front's position, width and drop
            (``segjax._front_table``; smooth in the parameters and differentiated) or,
            outside its domain, by two coarse pre-passes; each heap has stations of its
            own, returned in ``Solution.x``. More accurate wherever the deposit has a front,
            at more run and compile time (both measured in ``benchmarks/physical_band.py``,
            ``benchmarks/plane.py`` and ``docs/measurements.md``).
        dtype: ``"float64"`` (default) or ``"float32"``.
        bound_tolerance: the distance outside [0, 1] beyond which the safeguard rejects a
            Crank–Nicolson column (None: 5e-10 in float64, 1e-5 in float32).
        newton_tolerance: the last Newton increment beyond which a step counts as not
            converged, and is redone by the safeguard (None: 1e-6 in float64, 1e-3 in
            float32).
        retry_iterations: Newton iterations of a step redone by the safeguard
            (None: 2 · newton_iterations + 2).
        retry_chunks: the safeguard redoes the rejected columns of a batch gathered in
            chunks, only the chunks that hold one (:meth:`retry_chunk_columns`). None (the
            default): chunks of ``RETRY_CHUNK_COLUMNS`` = 32 columns (one chunk where B ≤ 32),
            or of one column where B is below ``cyclic_reduction_min_batch``, so that a
            chunk's tridiagonal solves are batched; an integer n: n chunks of ⌈B / n⌉ columns
            (16 was the rule before; at B = 64 to 144 it ran 1.5× slower on the 2-core CPU,
            ``docs/measurements.md``).
        cyclic_reduction_min_batch: batches of at least this many columns are solved by
            cyclic reduction, smaller ones by LAPACK's ``gtsv``, which compiles faster. On
            the 2-core CPU the whole batched march ran 1.6× (B = 16) to 2.7× (B = 1024)
            faster with the reduction than with ``gtsv``.
        adjoint: how derivatives of the march are computed. ``"implicit"`` (default): each
            step's new column is differentiated as the root of the residual it satisfies
            (implicit function theorem: one tridiagonal solve per step and direction); the
            exact derivative of the discrete solution, whatever the Newton iterations did.
            Where Newton has not converged (``status.converged`` False: only with
            ``safeguard=False`` on stiff cases, or if a retry fails too) it is the derivative
            of the root the iterate has not reached, not of the iterate. Second
            derivatives: forward over forward (``jax.jacfwd(jax.jacfwd(f))``) is exact
            too; forward over reverse (``jax.hessian``, ``jax.jvp`` of ``jax.grad``)
            works, its outer pass through the solver's converged iterations; reverse over
            reverse needs ``"unrolled"``.
            ``"unrolled"``: through the Newton iterations and the safeguard's retry, as
            computed (a cross-check; slower, more memory, and under ``jax.vmap`` its
            safeguard runs for every column at every step).
            With the fitted flux (``flux="fitted"``) each stage's root (v, F) is
            differentiated the same way, the face relations eliminated as in its Newton
            iteration.
        z_grading: ``"uniform"`` (the default: N_z equal intervals, the same at every
            station) or ``"interface"``: where uniform nodes do not resolve the layer (cell
            Péclet number above 2), each heap's nodes move from station to station to follow
            it, up to half of them placed by |∂c/∂z| of the current column
            (``segjax._numerics.moving_nodes``; capped flux only). The nodes are not
            differentiated: ``jax.grad`` is the derivative of the march on the nodes it
            used. With ``return_field=True``, ``Solution.z`` holds each station's nodes.
    """

    num_x: int = 96
    num_z: int = 48
    newton_iterations: int = 3
    scheme: str = "crank_nicolson"
    flux: str = "capped"
    safeguard: bool = True
    startup_steps: int = 2
    grading: str = "quadratic"
    dtype: str = "float64"
    bound_tolerance: float | None = None
    newton_tolerance: float | None = None
    retry_iterations: int | None = None
    retry_chunks: int | None = None
    cyclic_reduction_min_batch: int = 16
    adjoint: str = "implicit"
    z_grading: str = "uniform"

    def __post_init__(self):
        # NumPy scalars (np.int64(24), np.True_) as the Python values they stand for, so that
        # every field takes them alike and equal grids hash alike (a grid is a static key).
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.bool_):
                object.__setattr__(self, field.name, bool(value))
            elif isinstance(value, np.integer):
                object.__setattr__(self, field.name, int(value))
            elif isinstance(value, np.floating):
                object.__setattr__(self, field.name, float(value))
        if isinstance(self.startup_steps, bool) or not isinstance(self.startup_steps, int) \
                or self.startup_steps < 0:
            raise ValueError(f"startup_steps must be an integer >= 0; got {self.startup_steps!r}")
        least = {"num_x": (self.startup_steps + MIN_SCHEME_STEPS,
                           f" (the {self.startup_steps} backward-Euler start-up steps and "
                           f"{MIN_SCHEME_STEPS} of the scheme's own)"),
                 "num_z": (2, "")}
        for name, (low, why) in least.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}{why}; got {value!r}")
        check_positive_int("newton_iterations", self.newton_iterations)
        check_choice("scheme", self.scheme, SCHEMES)
        check_choice("flux", self.flux, FLUXES)
        if self.scheme == "tr_bdf2" and self.flux != "fitted":
            raise ValueError("scheme 'tr_bdf2' needs flux='fitted'; got "
                             f"flux={self.flux!r}")
        check_choice("grading", self.grading, GRADINGS)
        if self.grading == "front" and self.flux != "capped":
            raise ValueError("grading 'front' needs flux='capped'; got "
                             f"flux={self.flux!r}")
        check_choice("dtype", self.dtype, DTYPES)
        if not isinstance(self.safeguard, bool):
            raise ValueError(f"safeguard must be True or False; got {self.safeguard!r}")
        for name in ("bound_tolerance", "newton_tolerance"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool)
                                      or not isinstance(value, numbers.Real)
                                      or not 0 < value < 1):
                raise ValueError(f"{name} must be None or a number in (0, 1) (an absolute "
                                 f"distance in concentration); got {value!r}")
        if self.retry_iterations is not None:
            check_positive_int("retry_iterations", self.retry_iterations)
        if self.retry_chunks is not None:
            check_positive_int("retry_chunks", self.retry_chunks)
        check_positive_int("cyclic_reduction_min_batch", self.cyclic_reduction_min_batch)
        check_choice("adjoint", self.adjoint, ADJOINTS)
        check_choice("z_grading", self.z_grading, Z_GRADINGS)
        if self.z_grading == "interface" and self.flux != "capped":
            raise ValueError("z_grading 'interface' needs flux='capped'; got "
                             f"flux={self.flux!r}")

    def tolerances(self) -> tuple[float, float]:
        """(bound_tolerance, newton_tolerance) with the dtype's defaults filled in."""
        bound, newton = _TOLERANCES[self.dtype]
        return (bound if self.bound_tolerance is None else float(self.bound_tolerance),
                newton if self.newton_tolerance is None else float(self.newton_tolerance))

    def retry_newton_iterations(self) -> int:
        """Newton iterations of a step redone by the safeguard."""
        if self.retry_iterations is None:
            return 2 * self.newton_iterations + 2
        return self.retry_iterations

    def retry_chunk_columns(self, batch: int) -> int:
        """Columns per chunk in which the safeguard redoes the rejected columns of a batch of
        ``batch`` columns (see ``retry_chunks``)."""
        if self.retry_chunks is not None:
            return -(-batch // self.retry_chunks)
        if batch < self.cyclic_reduction_min_batch:
            return 1
        return min(batch, RETRY_CHUNK_COLUMNS)

    # -- presets ------------------------------------------------------------------------------
    @classmethod
    def default(cls) -> Grid:
        """The default grid, 96 × 48: |ΔI_d| ≤ 1e-3 over the paper's physical range
        (Λ·Pe ≈ 2–30; measured worst 8.7e-4 on a 68-point sample against 2048 × 384)."""
        return cls()

    @classmethod
    def accurate(cls) -> Grid:
        """A fine grid, 1024 × 384 (≈ 40× the default's cost).

        Alone it is within ~1e-5 of converged on smooth cases; with
        ``segjax.intensity(..., richardson=True)`` within ~1e-8 (at (Λ, Pe) = (0.83, 19.4):
        0.479965046 against 0.479965047 on 2048 × 768). Sharp fronts (Λ·Pe ≳ 1000) converge
        at first order only: at (10, 1000) this grid is 2.4e-3 below the converged I_d
        (use :meth:`sharp_fronts`). Its stations are the quadratic ones, shared by every
        heap (the numbers above were measured so; a reference for any heap).
        """
        return cls(num_x=1024, num_z=384, grading="quadratic")

    @classmethod
    def sharp_fronts(cls) -> Grid:
        """A grid for sharp fronts (Λ·Pe ~ 10³–10⁴), 8192 × 1024: ≈ 4 s per solve.

        Within 1e-3 of the converged I_d at the corners of Λ ≤ 10, Pe ≤ 1000 (worst 2.5e-4,
        at (10, 100), (3, 1000), (1, 1000) and (10, 10) ≤ 3.2e-5). At the stiffest corner,
        (Λ, Pe) = (10, 1000), it gives 0.99934 against 0.99959 converged: an error of 2.5e-4,
        measured against refinement to 65 536 × 8192 (``benchmarks/sharp_front_reference.py``;
        the error there is mostly in x, from the backward-Euler fallback steps, which vanish
        beyond num_x ≈ 3·10⁴). At (10, 100) it agrees with 4096 × 512 to 2e-5. Its
        stations are the quadratic ones, shared by every heap (measured so).
        """
        return cls(num_x=8192, num_z=1024, grading="quadratic")

    @classmethod
    def stiff(cls) -> Grid:
        """Strong segregation (Λ·Pe up to 10⁶), 1024 × 128: front stations, moving z nodes.

        Each heap's stations cluster around its deposit front (``grading="front"``) and its
        z nodes follow the layer's interface (``z_grading="interface"``). At 35–140× the
        default's cost it is within 1e-3 where the default is 2–6e-2 off and
        :meth:`accurate` (≈ 40×) up to 5.6e-3. Measured (``benchmarks/stiff_preset.py``,
        ``benchmarks/plane.py``; the numbers in ``benchmarks/results/stiff_preset.md``,
        ``plane_12.md``, ``plane_40.md``): at (Λ, Pe) = (100, 1e4) within 1e-3 of the
        converged value (refinement rises monotonically towards it and I_d ≤ 1) in well under
        100 ms per solve; within 1e-3 at the stiff corners of Λ ≤ 10, Pe ≤ 1000; over the
        (Λ, Pe) plane [1e-2, 1e2] × [1, 1e3] within 1e-3 of the reference at all but a few of
        1600 points (where the mixed layer below the interface wants more nodes), tens of ms
        per solve
        batched on a 2-core CPU. ``status.resolved`` stays False wherever
        Λ·Pe ≳ 100 (the interface is thinner than any node interval, and steps fall back to
        backward Euler): on this grid the flag is conservative, not a measure of the error.
        """
        return cls(num_x=1024, num_z=128, grading="front", z_grading="interface")

    def status_is_conservative(self) -> bool:
        """Whether this grid is :meth:`stiff`'s kind at least as fine as it (front stations,
        moving z nodes, Crank–Nicolson on the capped flux, num_x ≥ 1024 and num_z ≥ 128).

        On such a grid ``status.resolved`` is False wherever Λ·Pe ≳ 100 although the error there
        was measured within ~1e-3 (the refinement ladder's 1024 × 128, 2048 × 256 and 4096 × 512
        rungs over the (Λ, Pe) plane): the flag is conservative. On coarser grids of the same
        kind it is not (96 × 48: 70 % of that plane within 1e-3, up to 1.2e-2 off).
        """
        stiff = Grid.stiff()
        return (self.grading == stiff.grading and self.z_grading == stiff.z_grading
                and self.scheme == stiff.scheme and self.flux == stiff.flux
                and self.num_x >= stiff.num_x and self.num_z >= stiff.num_z)

    @classmethod
    def for_tolerance(cls, tolerance: float) -> Grid:
        """A grid whose I_d error on smooth cases is about ``tolerance`` without extrapolation.

        The scheme is second order in x and z; the default grid's error (≲ 9e-4) sets the
        constant: num ∝ sqrt(9e-4 / tolerance). Below ~1e-5 prefer a coarser grid with
        ``richardson=True``. Cases with unresolved fronts converge at first order (their
        status says so) and need more.

        Raises:
            ValueError: ``tolerance`` outside [1e-8, 1) (``FINEST_TOLERANCE``: below it the
                grid, 28 800 × 14 400 at 1e-8, grows past any useful run time; extrapolate
                a coarser grid with ``richardson=True`` instead).
        """
        if isinstance(tolerance, bool) or not isinstance(tolerance, numbers.Real) \
                or not 0 < tolerance < 1:
            raise ValueError(f"tolerance must be a number in (0, 1); got {tolerance!r}")
        if tolerance < FINEST_TOLERANCE:
            refine = math.sqrt(9e-4 / tolerance)
            raise ValueError(
                f"tolerance must be at least {FINEST_TOLERANCE:g} for Grid.for_tolerance; got "
                f"{tolerance:g}, which would need {math.ceil(96 * refine)} × "
                f"{math.ceil(48 * refine)}, {refine ** 2:.3g} times the default grid's work "
                "per solve. For smaller errors on a smooth case, extrapolate a coarser grid: "
                "segjax.intensity(..., richardson=True)")
        refine = max(1.0, math.sqrt(9e-4 / tolerance))
        return cls(num_x=int(math.ceil(96 * refine)), num_z=int(math.ceil(48 * refine)))

    def coarsened(self) -> Grid:
        """The same scheme on half the resolution (for Richardson error estimates).

        Raises:
            ValueError: the half grid would be below the scheme's minimum (then no error
                estimate exists: the grid is too coarse to mean anything).
        """
        return self._halved(num_z=True, purpose="an error estimate")

    def _halved(self, *, num_z: bool, purpose: str) -> Grid:
        """Half num_x (and half num_z if ``num_z``); ValueError below the scheme's minimum."""
        half_x, half_z = self.num_x // 2, (self.num_z // 2 if num_z else self.num_z)
        if half_x < self.startup_steps + MIN_SCHEME_STEPS or half_z < 2:
            raise ValueError(
                f"the grid {self.num_x} × {self.num_z} has no half grid for {purpose} "
                f"(it needs num_x >= {2 * (self.startup_steps + MIN_SCHEME_STEPS)}"
                + (" and num_z >= 4)" if num_z else ")"))
        return dataclasses.replace(self, num_x=half_x, num_z=half_z)

    def richardson_half(self) -> tuple[Grid, int]:
        """The half grid that ``segjax.intensity(..., richardson=True)`` extrapolates against,
        and the order p of the error it removes: I ≈ (2^p I_h − I_2h) / (2^p − 1).

        Crank–Nicolson and TR-BDF2 are second order in x and z: the half grid halves both and
        p = 2 (the grid of :meth:`coarsened`). Backward Euler is first order in x and second in
        z: the half grid halves num_x only and p = 1, which removes the x error and leaves the z
        error as it is (halving z too would double it). Every backward-Euler step is of one
        scheme, its retries included, so its x error keeps the form C Δx even where fronts
        are sharp — unlike Crank–Nicolson's, whose steps fall back to backward Euler there
        and mix two orders.

        Raises:
            ValueError: the half grid would be below the scheme's minimum.
        """
        if self.scheme != "backward_euler":
            return self._halved(num_z=True, purpose="an extrapolation"), 2
        return self._halved(num_z=False, purpose="an extrapolation"), 1

    # -- derived arrays (NumPy float64, made at trace time) -----------------------------------
    def x_stations(self) -> np.ndarray:
        """The num_x + 1 stations 0 = x_0 < … < x_N = 1 (shared by every heap)."""
        self._check_shared_stations()
        xi = np.linspace(0.0, 1.0, self.num_x + 1)
        if self.grading == "quadratic":
            return xi**2
        if self.grading == "cosine":
            return 1.0 - np.cos(0.5 * np.pi * xi)
        return xi

    def _check_shared_stations(self):
        if self.grading == "front":
            raise ValueError("grading 'front' gives each heap stations of its own: they are "
                             "in Solution.x of segjax.solve, not a property of the grid")

    def deposit_stations(self) -> np.ndarray:
        """The points at which the deposit is returned: the stations, and for ``tr_bdf2``
        also each step's stage point x + γΔx between them (2 num_x + 1 points)."""
        x = self.x_stations()
        if self.scheme != "tr_bdf2":
            return x
        stage = x[:-1] + (2.0 - np.sqrt(2.0)) * np.diff(x)
        return np.insert(x, np.arange(1, x.size), stage)

    def distance_to_wall(self) -> np.ndarray:
        """1 − x at the stations, computed without cancellation near x = 1."""
        self._check_shared_stations()
        xi = np.linspace(0.0, 1.0, self.num_x + 1)
        if self.grading == "quadratic":
            return (1.0 - xi) * (1.0 + xi)
        if self.grading == "cosine":
            return np.cos(0.5 * np.pi * xi)
        return 1.0 - xi
