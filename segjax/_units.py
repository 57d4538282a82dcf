"""Quantities with units, as typed on the command line: ``"1.5"``, ``"1.5mm"``, ``"2 mm/s"``.

A bare number is read in the option's stated unit (``--d-s 1`` is 1 mm); a number with a unit
suffix is converted from that unit. Everything is returned in SI units (m, m/s, m²/s, kg/s,
kg/m³; angles in degrees), which is what the library takes.
"""

from __future__ import annotations

import argparse
import re

UNITS = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6},
    "velocity": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "flow rate": {"m^2/s": 1.0, "m2/s": 1.0, "m²/s": 1.0, "cm^2/s": 1e-4, "cm2/s": 1e-4,
                  "cm²/s": 1e-4, "mm^2/s": 1e-6, "mm2/s": 1e-6, "mm²/s": 1e-6},
    "mass rate": {"kg/s": 1.0, "g/s": 1e-3},
    "density": {"kg/m^3": 1.0, "kg/m3": 1.0, "kg/m³": 1.0, "g/cm^3": 1e3, "g/cm3": 1e3,
                "g/cm³": 1e3},
    "angle": {"deg": 1.0, "°": 1.0},
    "number": {"": 1.0},
}
"""For each kind of quantity: unit → factor to SI (degrees for angles)."""

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(text: str, kind: str, default_unit: str) -> float:
    """``text`` (a number, optionally followed by a unit of ``kind``) in SI units.

    Args:
        text: e.g. ``"2"``, ``"2mm"``, ``"2e-3 m"``.
        kind: a key of :data:`UNITS`.
        default_unit: the unit of a bare number.

    Raises:
        ValueError: not a number, or a unit that is not one of ``kind``'s.
    """
    units = UNITS[kind]
    match = _NUMBER.match(text)
    if match is None:
        example = f"'1.5' or '1.5{default_unit}'" if default_unit else "'1.5'"
        raise ValueError(f"{text!r} is not a number (expected e.g. {example})")
    number, unit = float(match.group(1)), match.group(2)
    unit = unit or default_unit
    if unit not in units:
        known = ", ".join(u for u in units if u.isascii()) or "none"
        raise ValueError(f"unknown unit {unit!r} for a {kind} in {text!r} (use {known})")
    return number * units[unit]


def quantity(kind: str, default_unit: str, *, positive=True):
    """An argparse ``type=`` that parses a :func:`parse_quantity` to SI units.

    With ``positive`` (the default: sizes, rates and lengths) a value ≤ 0 is refused here,
    in the user's own unit, before the library sees it.
    """

    def convert(text: str) -> float:
        try:
            value = parse_quantity(text, kind, default_unit)
        except ValueError as error:  # argparse shows the message of this type only
            raise argparse.ArgumentTypeError(str(error)) from None
        if positive and not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0; got {text!r}")
        return value

    convert.__name__ = kind  # argparse names the type in its messages
    return convert
