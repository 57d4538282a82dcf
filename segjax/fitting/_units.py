"""Units accepted in observation files, and the parsing of ``"1.25 mm"``-style quantities.

Every quantity in a sidecar file is either a bare number, read in SI units, or a string
``"<number> <unit>"`` with a unit from the table of its dimension. Everything is converted to
SI on loading, so the rest of the library never sees a unit. An unknown unit is an error: a
silent factor of 1000 in a diameter would move Λ by a factor of 10³ and no fit would notice.
"""

from __future__ import annotations

import math
import re

LENGTH = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6}
AREA_RATE = {  # 2D flow rate q and diffusion coefficient D
    "m^2/s": 1.0, "m2/s": 1.0, "m²/s": 1.0,
    "cm^2/s": 1e-4, "cm2/s": 1e-4, "cm²/s": 1e-4,
    "mm^2/s": 1e-6, "mm2/s": 1e-6, "mm²/s": 1e-6,
}
VELOCITY = {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3}
MASS_RATE = {"kg/s": 1.0, "g/s": 1e-3}
DENSITY = {
    "kg/m^3": 1.0, "kg/m3": 1.0, "kg/m³": 1.0,
    "g/cm^3": 1e3, "g/cm3": 1e3, "g/cm³": 1e3,
}
ANGLE = {"deg": 1.0, "degree": 1.0, "degrees": 1.0, "°": 1.0}
FRACTION = {"": 1.0, "1": 1.0, "%": 1e-2}

DIMENSIONS = {
    "length": LENGTH,
    "area rate": AREA_RATE,
    "velocity": VELOCITY,
    "mass rate": MASS_RATE,
    "density": DENSITY,
    "angle": ANGLE,
    "fraction": FRACTION,
}
"""Unit table of each dimension: unit string → factor to SI (angles stay in degrees)."""

CONDITION_DIMENSIONS = {
    "d_s": "length",  # small-particle diameter, m
    "d_l": "length",  # large-particle diameter, m
    "L": "length",  # flowing-layer length, m
    "q": "area rate",  # 2D flow rate, m²/s
    "v_r": "velocity",  # rise velocity, m/s
    "m_dot": "mass rate",  # mass feed, kg/s
    "rho": "density",  # particle density, kg/m³
    "f": "fraction",  # solid fraction of the bed
    "T": "length",  # gap thickness of the bin, m
    "W": "length",  # bin width, m
    "alpha_deg": "angle",  # heap angle, degrees
}
"""The control parameters a sidecar may state, and the dimension of each."""

KIND_DIMENSIONS = {
    "deposit": "fraction",  # c_s (or c_l) at the bottom of the layer
    "intensity": "fraction",  # I_d
    "delta": "length",  # flowing-layer depth δ, m
    "D": "area rate",  # diffusion coefficient, m²/s
    "S": "length",  # percolation length |S|, m
}
"""The observed quantity of each kind of observation set, and its dimension."""

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


class UnitError(ValueError):
    """A unit that is not in the table of the expected dimension, or a malformed quantity."""


def unit_factor(unit: str, dimension: str) -> float:
    """The factor that converts a value in ``unit`` into SI, for a quantity of ``dimension``."""
    table = DIMENSIONS[dimension]
    key = unit.strip()
    if key not in table:
        known = ", ".join(repr(u) for u in table if u)
        raise UnitError(f"unknown unit {unit!r} for a {dimension} (known: {known})")
    return table[key]


def parse_quantity(value, dimension: str) -> float:
    """A number (SI) or a string ``"<number> <unit>"`` → the value in SI units.

    ``"1.25 mm"`` → 0.00125 (m); ``"18.4 g/s"`` → 0.0184 (kg/s); ``0.41`` → 0.41.
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a number or a '<number> <unit>' string, got {value!r}")
    if isinstance(value, (int, float)):
        number, factor = float(value), 1.0
    elif isinstance(value, str):
        match = _QUANTITY.match(value)
        if match is None:
            raise UnitError(f"expected '<number> <unit>', got {value!r}")
        number = float(match.group(1))
        factor = unit_factor(match.group(2), dimension)
    else:
        raise UnitError(f"expected a number or a '<number> <unit>' string, got {value!r}")
    if not math.isfinite(number):
        raise UnitError(f"expected a finite number, got {value!r}")
    return number * factor


def parse_uncertainty(value, dimension: str) -> tuple[float, float]:
    """A stated uncertainty → ``(absolute_SI, relative)``; exactly one of them is non-zero.

    A bare number is absolute in SI units (for fractions: in the fraction itself); ``"5%"`` is
    relative to each observed value; ``"0.01 mm"`` is absolute in the unit given.
    """
    if isinstance(value, str) and value.strip().endswith("%"):
        relative = parse_quantity(value.strip()[:-1], "fraction") * 1e-2
        if not relative > 0.0:
            raise UnitError(f"a relative uncertainty must be > 0 %; got {value!r}")
        return 0.0, relative
    absolute = parse_quantity(value, dimension)
    if not absolute > 0.0:
        raise UnitError(f"an uncertainty must be > 0; got {value!r}")
    return absolute, 0.0
