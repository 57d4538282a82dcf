"""Control parameters of a map: which two vary, which are fixed, and their (Λ, Pe).

A map point is fixed by a fill rate (one of v_r in m/s, q in m²/s, ṁ in kg/s), the
flowing-layer length L (m) and a mixture (two of d_s, d_l, d̄ = (d_s + d_l)/2 in m and
R = d_l/d_s), or directly by (Λ, Pe). The control parameters go through

    q = v_r L cos α = ṁ L cos α / (ρ f T W)                                 (eq. 4)
    |S| = C_S d_s ln R,  δ = C_δ d̄ Q^β_δ,  D = C_D sqrt(g d̄³)(d̄/δ)² Q^β_D   (eqs. 8–10)
    Λ = |S| L / δ²,      Pe = 2 q δ / (D L)

on the host, with the core's checks (``segjax.dimensionless``), so bad input fails here with
a ValueError that names the parameter, before anything is compiled.
"""

from __future__ import annotations

import dataclasses
import warnings

import jax
import numpy as np

from ._constants import ScalingConstants, check_constants
from ._grid import Grid
from ._kinematics import dimensionless, flow_rate_from_mass_feed, flow_rate_from_rise_velocity
from ._validate import (
    array_shape,
    check_number,
    check_positive,
    check_positive_int,
    check_range,
    concrete,
)

AXES = {
    "v_r": ("rise velocity $v_r$", "m/s"),
    "q": ("flow rate $q$", "m$^2$/s"),
    "m_dot": (r"mass feed $\dot m$", "kg/s"),
    "L": ("flowing-layer length $L$", "m"),
    "d_s": ("small diameter $d_s$", "m"),
    "d_l": ("large diameter $d_l$", "m"),
    "d_mean": (r"mean diameter $\bar d$", "m"),
    "R": ("size ratio $R = d_l/d_s$", "–"),
    "lam": (r"segregation number $\Lambda$", "–"),
    "pe": ("Péclet number Pe", "–"),
}
"""Parameters a map can run over: name → (description, SI unit)."""

SIZE_NAMES = ("d_s", "d_l", "d_mean", "R")
FLOW_NAMES = ("v_r", "q", "m_dot")
FEED_NAMES = ("rho", "f", "T", "W")


def axis_label(name: str) -> str:
    """'description (unit)' of a map parameter, for plot axes."""
    description, unit = AXES[name]
    return f"{description} ({unit})"


class MapAxes:
    """``x_label`` and ``y_label`` of a map whose ``x_name``, ``y_name`` name parameters of
    :data:`AXES` ('description (unit)', for plot axes)."""

    @property
    def x_label(self) -> str:
        return axis_label(self.x_name)

    @property
    def y_label(self) -> str:
        return axis_label(self.y_name)


@dataclasses.dataclass(frozen=True)
class Setup:
    """Everything but the two axes: fixed parameters, constants, grid, chunking, devices."""

    fixed: tuple  # ((name, value), ...) of the fixed control parameters, SI
    feed: tuple  # ((name, value), ...) of rho, f, T, W for a mass feed
    alpha_deg: float
    constants: ScalingConstants
    g: float
    c0: float
    grid: Grid
    chunk_size: int
    devices: tuple
    table: bool = False  # read I_d off the tabulated intensity inside its domain


def groups(setup: Setup, values: dict):
    """(Λ, Pe) as NumPy arrays at the points ``values`` (name → array, broadcast together)."""
    if set(values) & {"lam", "pe"}:
        lam, pe = values["lam"], values["pe"]
        check_range("lam", lam, low=0.0, low_open=False)
        check_positive("pe", pe)
        return np.broadcast_arrays(np.asarray(lam, float), np.asarray(pe, float))
    every = dict(setup.fixed) | {k: np.asarray(v, float) for k, v in values.items()}
    d_s, d_l = _mixture(every)
    L = every["L"]
    flow = next(name for name in FLOW_NAMES if name in every)
    if flow == "q":
        q = every["q"]
        check_positive("q", q, "m^2/s")
    elif flow == "v_r":
        q = flow_rate_from_rise_velocity(every["v_r"], L, setup.alpha_deg)
    else:
        q = flow_rate_from_mass_feed(every["m_dot"], L, **dict(setup.feed),
                                     alpha_deg=setup.alpha_deg)
    lam, pe = dimensionless(d_s, d_l, q, L, setup.constants, setup.g)
    return np.broadcast_arrays(np.asarray(lam), np.asarray(pe))


def _mixture(every: dict):
    """(d_s, d_l) from the two of (d_s, d_l, d̄, R) that are given."""
    for name in SIZE_NAMES:
        if name in every:
            if name == "R":
                check_range("R", every[name], low=1.0, low_open=False)
            else:
                check_positive(name, every[name], "m")
    given = {name: every[name] for name in SIZE_NAMES if name in every}
    if "d_s" in given and "d_l" in given:
        return given["d_s"], given["d_l"]
    if "d_s" in given:
        d_s = given["d_s"]
        return d_s, (d_s * given["R"] if "R" in given else 2.0 * given["d_mean"] - d_s)
    if "d_l" in given:
        d_l = given["d_l"]
        return (d_l / given["R"] if "R" in given else 2.0 * given["d_mean"] - d_l), d_l
    d_s = 2.0 * given["d_mean"] / (1.0 + given["R"])
    return d_s, given["R"] * d_s


def make_setup(axes, fixed: dict, *, feed, alpha_deg, constants, g, c0, grid, chunk_size,
               devices) -> Setup:
    """Check that the axes and fixed parameters define every point exactly once."""
    for name in axes:
        if name not in AXES:
            raise ValueError(f"axis must be one of {', '.join(AXES)}; got {name!r}")
    if axes[0] == axes[1]:
        raise ValueError(f"the two axes must differ; got {axes[0]!r} twice")
    fixed = {k: v for k, v in fixed.items() if v is not None}
    # Text where a number belongs is refused under the parameter's name ("1mm" gave "could
    # not convert string to float", and "24" was taken as 24).
    for name, value in {**fixed, **{k: v for k, v in feed.items() if v is not None},
                        "alpha_deg": alpha_deg, "g": g}.items():
        concrete(value, name)
    if set(axes) & {"lam", "pe"}:
        if set(axes) != {"lam", "pe"}:
            raise ValueError(f"lam and pe are a plane of their own; got axes {axes!r}")
        given = sorted(fixed) + [n for n in FEED_NAMES if feed.get(n) is not None]
        if given:
            raise ValueError(f"a (lam, pe) map takes no control parameters; got {given}")
    else:
        for name, value in fixed.items():
            if name in axes:
                raise ValueError(f"{name} is an axis and cannot also be fixed (got {name}={value})")
            if np.ndim(value) != 0:
                raise ValueError(f"fixed parameter {name} must be a scalar; got {value!r}")
        present = set(axes) | set(fixed)
        sizes = [n for n in SIZE_NAMES if n in present]
        flows = [n for n in FLOW_NAMES if n in present]
        if len(sizes) != 2:
            raise ValueError("the mixture needs exactly two of d_s, d_l, d_mean, R (as axes or "
                             f"fixed); got {sizes or 'none'}")
        if len(flows) != 1:
            raise ValueError("the fill rate needs exactly one of v_r, q, m_dot (as an axis or "
                             f"fixed); got {flows or 'none'}")
        if "L" not in present:
            raise ValueError("the flowing-layer length L (m) must be an axis or fixed")
        if flows == ["m_dot"]:
            missing = [n for n in FEED_NAMES if feed.get(n) is None]
            if missing:
                raise ValueError(f"a mass feed m_dot needs rho, f, T, W; missing {missing}")
        else:
            unused = [n for n in FEED_NAMES if feed.get(n) is not None]
            if unused:
                one = len(unused) == 1
                warnings.warn(f"{', '.join(unused)} {'is' if one else 'are'} used only to "
                              "convert a mass feed m_dot into a fill rate; here the fill rate "
                              f"is {flows[0]}, so {'it has' if one else 'they have'} no effect",
                              UserWarning, stacklevel=3)
    check_number("c0", c0, low=0.0, high=1.0)
    # A map's points differ only along its axes: an array here would pair its entries with
    # the points (one g per column of the map) instead of being refused like fixed ones.
    if np.ndim(g) != 0:
        raise ValueError(f"g must be one number for the whole map; got {g!r}")
    constants = check_constants(constants)
    for name, value in zip(constants._fields, constants, strict=True):
        if np.ndim(value) != 0:
            raise ValueError(f"constants.{name} must be one number for the whole map; got "
                             f"{value!r}")
    check_positive_int("chunk_size", chunk_size)
    grid = Grid() if grid is None else grid
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a segjax.Grid; got {grid!r}")
    if isinstance(devices, jax.Device):
        devices = (devices,)
    if isinstance(devices, str) or not (devices is None or hasattr(devices, "__iter__")):
        raise ValueError("devices must be a sequence of JAX devices (e.g. jax.devices()), or "
                         f"None for all; got {devices!r}")
    devices = tuple(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name at least one JAX device; got none")
    if not all(isinstance(device, jax.Device) for device in devices):
        raise ValueError("devices must be a sequence of JAX devices (e.g. jax.devices()); got "
                         f"{devices!r}")
    if len(set(devices)) != len(devices):
        raise ValueError(f"devices must be distinct; got {list(devices)!r}, which names one "
                         "device more than once")
    check_number("alpha_deg", alpha_deg, low=0.0, high=90.0, low_open=False, unit="degrees")
    check_number("g", g, low=0.0, unit="m/s²")
    return Setup(
        fixed=tuple((k, float(v)) for k, v in fixed.items()),
        feed=tuple((n, float(feed[n])) for n in FEED_NAMES if feed.get(n) is not None),
        alpha_deg=float(alpha_deg),
        constants=constants,
        g=g, c0=float(c0), grid=grid, chunk_size=int(chunk_size), devices=devices,
    )


def axis_values(name, values) -> np.ndarray:
    """A map axis as a 1D float array, checked against the parameter's range."""
    array_shape(f"{name} values", values)  # a ragged list, by name
    array = concrete(values, f"{name} values")  # text, None, complex: by name
    if array.ndim != 1 or array.size < 1:
        raise ValueError(f"{name} values must be a 1D array of at least one value; "
                         f"got shape {array.shape}")
    unit = AXES[name][1]
    check_range(f"{name} values", array, low=0.0, low_open=name != "lam",
                unit="" if unit == "–" else unit)  # '–': dimensionless
    steps = np.diff(array)
    if array.size > 1 and not (np.all(steps > 0.0) or np.all(steps < 0.0)):
        i = int(np.flatnonzero(steps * np.sign(steps[0]) <= 0.0)[0]) if steps[0] != 0 else 0
        raise ValueError(f"{name} values must increase or decrease strictly (a map's axis, for "
                         f"its contours and its figure); got {array[i]:g} then "
                         f"{array[i + 1]:g} at index {i + 1}: sort them and drop repeats "
                         "(np.unique)")
    return array
