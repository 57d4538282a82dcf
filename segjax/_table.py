"""I_d read off a table of converged solves: the (Λ, Pe) plane at a cost of microseconds.

At a given feed c0, Danckwerts' intensity of the deposit depends on (Λ, Pe) alone, and the
five scaling constants reach it only through them (``segjax._kinematics``). It is smooth in
log10 Λ, log10 Pe and c0, so it can be solved once, accurately, on a lattice and read off an
interpolant afterwards. The table shipped in ``segjax/data/intensity_table.npz`` holds I_d of
``Grid.stiff()`` solves extrapolated against their half grid (``richardson=True``) at nodes
1/16 decade apart in Λ over [10^-2.125, 10^2.125] and 1/8 decade apart in Pe over
[10^-0.25, 10^3.25] (the plane and two spacings on each side; Λ is the finer axis because
where the rising species is a minority, I_d turns sharply towards 1 at Λ ≈ 1–3) and at 25
feeds uniform in logit c0 = ln(c0 / (1 − c0)) over [0.1, 0.9] (closest where I_d bends
fastest in c0, towards either end); ``benchmarks/make_table.py`` makes it.

The interpolant is the tensor product of interpolating cubic splines with not-a-knot ends in
(u, v, w) = (log10 Λ, log10 Pe, logit c0): on the uniform nodes, a sum of cubic B-splines

    I(u, v, w) = Σ_ijk a_ijk B((u − u_0)/h_u − i) B((v − v_0)/h_v − j) B((w − w_0)/h_w − k),

whose coefficients a make I pass through every node and the third derivative continuous at
the second and last-but-one node of each axis. It is twice continuously differentiable, so
``jax.grad`` in Λ, Pe, c0, and through :func:`segjax.dimensionless` in the five constants, is
the derivative of a smooth function, not of a solver's steps. Its domain is the plane the
table was measured on, Λ ∈ [1e-2, 1e2], Pe ∈ [1, 1e3], c0 ∈ [0.1, 0.9]; outside it
:func:`segjax.intensity` solves.
"""

from __future__ import annotations

import dataclasses
import functools
from importlib import resources
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._spline import TensorSpline, logit
from ._validate import SPECIES, check_choice, check_range, point_shape

TABLE_FILE = "intensity_table.npz"
"""The table's file in ``segjax/data``."""

LAM_DOMAIN = (1e-2, 1e2)
PE_DOMAIN = (1.0, 1e3)
FEED_DOMAIN = (0.1, 0.9)
"""Where :func:`tabulated_intensity` answers (the plane its accuracy was measured on; the
lattice reaches two spacings beyond it in Λ and Pe so that the ends act outside)."""

TABLE_TOLERANCE = 1e-3
"""The I_d error the table is measured to hold over its domain (worst 7.1e-4 against
converged solves on the 40 × 40 plane at c0 = 0.5, 1.9e-4 against fresh solves at 192
random (Λ, Pe, c0)): what a map reading it (``table=True``) may promise."""


class IntensityTable(NamedTuple):
    """The shipped table: its spline and what made it."""

    spline: TensorSpline
    log_lam: np.ndarray
    log_pe: np.ndarray
    c0: np.ndarray
    intensity: np.ndarray
    fingerprint: str
    """The solver fingerprint (``benchmarks/_fingerprint.py``) of the solves at the nodes."""


@functools.lru_cache(maxsize=1)
def intensity_table() -> IntensityTable:
    """The table of ``segjax/data/intensity_table.npz`` and its spline (read once)."""
    with resources.files("segjax").joinpath("data", TABLE_FILE).open("rb") as handle:
        data = dict(np.load(handle))
    axes = (data["log_lam"], data["log_pe"], logit(data["c0"]))
    spline = TensorSpline.interpolating(axes, data["intensity"])
    # On the device once (not copied there at every call), and concrete even where the first
    # call is inside a trace (jit, grad): a traced array cached here would leak.
    with jax.ensure_compile_time_eval():
        spline = spline._replace(starts=jnp.asarray(spline.starts),
                                 steps=jnp.asarray(spline.steps),
                                 coefficients=jnp.asarray(spline.coefficients))
    return IntensityTable(spline=spline,
                          log_lam=data["log_lam"], log_pe=data["log_pe"], c0=data["c0"],
                          intensity=data["intensity"], fingerprint=str(data["fingerprint"]))


@dataclasses.dataclass(frozen=True)
class TabulatedModel:
    """The model of ``grid="table"`` (fits, posteriors, critical rates): I_d read off the
    shipped table of converged solves (:func:`segjax.tabulated_intensity`) instead of solved;
    it predicts no deposit. ``fingerprint`` is the table's solver fingerprint (static,
    hashable: compiled into the model like a grid)."""

    fingerprint: str
    kind: str = "tabulated_intensity"

    def __str__(self) -> str:
        return f"the tabulated intensity (table {self.fingerprint})"


def table_model() -> TabulatedModel:
    """The :class:`TabulatedModel` of the shipped table."""
    return TabulatedModel(fingerprint=intensity_table().fingerprint)


def model_or_grid(grid):
    """``grid`` as given, or for ``grid="table"`` the :class:`TabulatedModel` of the table."""
    return table_model() if isinstance(grid, str) and grid == "table" else grid


def check_table_domain(lam, pe, c0):
    """A ValueError naming the first of Λ, Pe, c0 (concrete) outside the table's domain."""
    check_range("lam", lam, low=LAM_DOMAIN[0], high=LAM_DOMAIN[1], low_open=False,
                high_open=False)
    check_range("pe", pe, low=PE_DOMAIN[0], high=PE_DOMAIN[1], low_open=False, high_open=False)
    check_range("c0", c0, low=FEED_DOMAIN[0], high=FEED_DOMAIN[1], low_open=False,
                high_open=False)


def tabulated_intensity(lam, pe, *, c0=0.5, species="small"):
    """I_d of the deposit read off the table of converged solves (microseconds per point).

    Danckwerts' intensity I_d = σ² / (c̄ (1 − c̄)) of the deposit, as :func:`segjax.intensity`
    returns it, but from a tensor-product cubic spline through I_d of ``Grid.stiff()`` solves
    extrapolated against their half grid (``segjax._table``). Against converged references
    at c0 = 0.5 it is within 1e-3 over the whole plane (worst measured 7.1e-4) and its
    derivatives in Λ and Pe within 2.6 % (99 % of the points within 2 %), where the default
    grid's solve is within 1e-3 at about half of it and loses ∂I_d/∂Pe at high Pe; at random
    (Λ, Pe, c0) it is within 2e-4 of the solves it interpolates (docs/measurements.md, "The
    tabulated intensity"). It returns no status: its measured accuracy holds over the domain.
    Differentiable (``jax.grad``, ``jax.jacfwd``) and vectorised; the whole batch is one
    compiled program of the spline, not of the march.

    Args:
        lam: Λ in [1e-2, 1e2] (dimensionless segregation number).
        pe: Pe in [1, 1e3] (Péclet number).
        c0: the feed's volume fraction of ``species``, in [0.1, 0.9].
        species: "small" or "large", as in :func:`segjax.solve` (the same heap's I_d: the
            large species' feed c0 is the small one's 1 − c0).

    Returns:
        I_d with the broadcast shape of the inputs. Concrete inputs outside the domain raise
        a ValueError naming the parameter; traced ones (under ``jit``, ``grad``) give NaN
        there.

    Example:
        >>> import segjax
        >>> round(float(segjax.tabulated_intensity(1.0, 300.0)), 3)  # converged: 0.72508
        0.725
    """
    check_choice("species", species, SPECIES)
    check_table_domain(lam, pe, c0)
    point_shape(lam=lam, pe=pe, c0=c0)  # inputs that do not broadcast, by name
    return _read(lam, pe, c0, intensity_table().spline, large=species == "large")


def read_intensity(lam, pe, c0):
    """I_d off the table (traced or not), with no checks: NaN outside the domain. For models
    built inside a transformation (the fit's residuals); c0 is the small species' feed."""
    return _read(lam, pe, c0, intensity_table().spline, large=False)


@functools.partial(jax.jit, static_argnames=("large",))
def _read(lam, pe, c0, spline, *, large):
    """The spline at the broadcast points (one compiled program per shape and species; the
    large species' feed c0 is the small one's 1 − c0)."""
    lam, pe, c0 = jnp.broadcast_arrays(*(jnp.asarray(v, float) for v in (lam, pe, c0)))
    c0 = 1.0 - c0 if large else c0
    points = jnp.stack([jnp.log10(lam), jnp.log10(pe), logit(c0)], axis=-1)
    flat = points.reshape(-1, 3)
    values = jax.vmap(spline)(flat).reshape(lam.shape)
    return jnp.where(_inside(lam, pe, c0), values, jnp.nan)


def _inside(lam, pe, c0):
    """The domain as a mask (NumPy or JAX arrays of one shape; small species' c0)."""
    return ((lam >= LAM_DOMAIN[0]) & (lam <= LAM_DOMAIN[1]) & (pe >= PE_DOMAIN[0])
            & (pe <= PE_DOMAIN[1]) & (c0 >= FEED_DOMAIN[0]) & (c0 <= FEED_DOMAIN[1]))


def in_table_domain(lam, pe, c0) -> np.ndarray:
    """True where (Λ, Pe, c0) (concrete, small species) lie in the table's domain."""
    return _inside(*np.broadcast_arrays(*(np.asarray(v, float) for v in (lam, pe, c0))))


def solve_in_table_domain(lam, pe, c0, species="small") -> np.ndarray:
    """:func:`in_table_domain` for the arguments of a solve (concrete): |Λ|, Pe and the feed
    c0 of the species solved for, which is the large species' where Λ < 0 or
    ``species="large"`` (the table's c0 is then 1 − c0)."""
    lam, pe, c0 = np.broadcast_arrays(*(np.asarray(v, float) for v in (lam, pe, c0)))
    large = (lam < 0) | (species == "large")
    return in_table_domain(np.abs(lam), pe, np.where(large, 1.0 - c0, c0))


MIN_READ_BATCH = 256
"""Smallest batch :func:`tabulated_points` pads a read to (batches are padded to powers of
two from it, so that maps and root finds of any size compile a handful of programs)."""


def tabulated_points(lam, pe, c0) -> np.ndarray:
    """I_d (NumPy, flat) off the table at flat arrays of (Λ, Pe) inside its domain and one
    feed ``c0`` of the small species; the batch padded to a power of two."""
    lam, pe = np.ravel(np.asarray(lam, float)), np.ravel(np.asarray(pe, float))
    n = lam.size
    if n == 0:
        return np.empty(0)
    size = max(MIN_READ_BATCH, 1 << max(n - 1, 0).bit_length())
    padded = [np.pad(a, (0, size - n), mode="edge") for a in (lam, pe)]
    values = _read(*padded, np.full(size, float(c0)), intensity_table().spline, large=False)
    return np.asarray(values)[:n]
