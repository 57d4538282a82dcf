"""What the observation files state, and the dimension of each (units: ``segjax._units``).

Every quantity in a sidecar file is either a bare number, read in SI units, or a string
``"<number> <unit>"`` with a unit from the table of its dimension. Everything is converted to
SI on loading, so the rest of the library never sees a unit. The parser and the unit tables
are the command line's (``segjax._units``): one set of units everywhere.
"""

from __future__ import annotations

from .._units import UNITS, UnitError, parse_quantity, unit_factor

DIMENSIONS = UNITS
"""Unit table of each dimension (the one table of ``segjax._units``)."""

__all__ = ["CONDITION_DIMENSIONS", "DIMENSIONS", "KIND_DIMENSIONS", "UnitError",
           "parse_quantity", "parse_uncertainty", "unit_factor"]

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
