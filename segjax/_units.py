"""Quantities with units, one parser for the command line, scene files and data files.

``"1.5"``, ``"1.5mm"``, ``"2 mm/s"``, ``"18.4 g/s"``: a number, optionally followed by a unit
of the expected dimension. A bare number is read in the caller's default unit (``--d-s 1`` is
1 mm; a number in a data file is SI); a number with a unit is converted from that unit.
Everything comes back in SI units (m, m/s, m²/s, kg/s, kg/m³; angles in degrees), which is
what the library takes. Numbers are read strictly: ``0.1_4``, ``nan``, ``inf``, ``1e999`` and
``3,5`` are refused, not read as 0.14, NaN, ∞ or 3. An unknown unit is an error: a silent
factor of 1000 in a diameter would move Λ by 10⁶.

Both micro signs (µ U+00B5 and μ U+03BC), ``²``/``^2``/``2`` and ``³``/``^3``/``3`` are
accepted. Nothing here imports the rest of segjax.
"""

from __future__ import annotations

import argparse
import math
import re

_LENGTH = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6}
_AREA_RATE = {  # 2D flow rate q and diffusion coefficient D
    "m^2/s": 1.0, "m2/s": 1.0, "m²/s": 1.0,
    "cm^2/s": 1e-4, "cm2/s": 1e-4, "cm²/s": 1e-4,
    "mm^2/s": 1e-6, "mm2/s": 1e-6, "mm²/s": 1e-6,
}
UNITS = {
    "length": _LENGTH,
    "velocity": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "area rate": _AREA_RATE,
    "flow rate": _AREA_RATE,
    "mass rate": {"kg/s": 1.0, "g/s": 1e-3},
    "density": {"kg/m^3": 1.0, "kg/m3": 1.0, "kg/m³": 1.0,
                "g/cm^3": 1e3, "g/cm3": 1e3, "g/cm³": 1e3},
    "angle": {"deg": 1.0, "degree": 1.0, "degrees": 1.0, "°": 1.0},
    "fraction": {"": 1.0, "1": 1.0, "%": 1e-2},
    "number": {"": 1.0},
}
"""For each dimension: unit → factor to SI (degrees for angles). "flow rate" and "area rate"
(q and D, both m²/s) share one table."""

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_QUANTITY = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")
_PLAIN_NUMBER = re.compile(rf"^\s*{_NUMBER}\s*$")
_INTEGER = re.compile(r"^\s*[-+]?\d+\s*$")


class UnitError(ValueError):
    """A malformed number or quantity, or a unit that is not one of the expected dimension."""


def _finite(number: float, text) -> float:
    if not math.isfinite(number):
        raise UnitError(f"{text!r} is not finite")
    return number


def finite_float(value, text=None) -> float:
    """``float(value)``, refused (a UnitError naming ``text``, else the value) where it is not
    finite, or too large for a float: an integer of 400 digits from a JSON or TOML file."""
    try:
        number = float(value)
    except OverflowError:
        digits = str(value).strip()
        shown = repr(text if text is not None else value)
        if len(shown) > 40:
            shown = f"{digits[:12]}… ({len(digits)} characters)"
        raise UnitError(f"{shown} is too large for a floating-point number (beyond "
                        "±1.8e308)") from None
    return _finite(number, value if text is None else text)


def parse_number(text) -> float:
    """A plain decimal number (``"3"``, ``"-1.5e-3"``): no unit, underscore, NaN or ∞."""
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise UnitError(f"expected a number, got {text!r}")
    if not isinstance(text, str):
        return finite_float(text, text)
    if _PLAIN_NUMBER.match(text) is None:
        try:
            special = not math.isfinite(float(text))  # 'nan', 'inf'
        except ValueError:
            special = False
        if special:
            raise UnitError(f"{text!r} is not finite")
        raise UnitError(f"{text!r} is not a number (expected e.g. '1.5' or '2e-3')")
    # Stripped first: the pattern's \s takes whitespace (such as '\x1f') that float() refuses.
    return finite_float(text.strip(), text)


def parse_integer(text) -> int:
    """A whole number, ``"24"`` or ``24``; ``3.7``, ``"3.7"``, ``True``, ``"1_0"`` are refused."""
    if isinstance(text, bool):
        raise UnitError(f"expected a whole number, got {text!r}")
    if isinstance(text, int):
        return text
    if isinstance(text, str) and _INTEGER.match(text):
        return int(text.strip())  # as in parse_number
    raise UnitError(f"expected a whole number, got {text!r}")


def unit_factor(unit: str, dimension: str) -> float:
    """The factor that converts a value in ``unit`` into SI, for a quantity of ``dimension``."""
    table = UNITS[dimension]
    key = unit.strip()
    if key not in table:
        known = ", ".join(repr(u) for u in table if u) or "none (a plain number)"
        raise UnitError(f"unknown unit {unit!r} for a {dimension} (known: {known})")
    return table[key]


def parse_quantity(value, dimension: str, default_unit: str = "") -> float:
    """``value`` (a number in ``default_unit``, or ``"<number> [unit]"``) in SI units.

    Args:
        value: e.g. ``2``, ``"2"``, ``"2mm"``, ``"2e-3 m"``.
        dimension: a key of :data:`UNITS`.
        default_unit: the unit of a bare number ("" is SI for the data files; a bare number
            string then needs a unit unless the dimension has none).

    Raises:
        UnitError: not a finite number, or a unit that is not one of ``dimension``'s.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise UnitError(f"expected a number or a '<number> <unit>' string, got {value!r}")
    if not isinstance(value, str):
        factor = unit_factor(default_unit, dimension) if default_unit else 1.0
        return finite_float(value, value) * factor
    match = _QUANTITY.match(value)
    if match is None:
        if not default_unit:
            raise UnitError(f"expected '<number> <unit>', got {value!r}")
        raise UnitError(f"{value!r} is not a number (expected e.g. '1.5' or "
                        f"'1.5{default_unit}')")
    number = finite_float(match.group(1), value)
    unit = match.group(2)
    if not unit and default_unit:
        unit = default_unit
    try:
        return number * unit_factor(unit, dimension)
    except UnitError as error:
        raise UnitError(f"in {value!r}: {error}") from None


BAD_VALUES: set[str] = set()
"""Messages of the argparse types below: the command line tells a bad value (exit 1) from a
malformed command line (exit 2) by them."""


def _refuse(message: str):
    BAD_VALUES.add(message)
    return argparse.ArgumentTypeError(message)


def quantity(kind: str, default_unit: str, *, positive=True):
    """An argparse ``type=`` that parses a :func:`parse_quantity` to SI units.

    With ``positive`` (the default: sizes, rates and lengths) a value ≤ 0 is refused here,
    in the user's own unit, before the library sees it.
    """

    def convert(text: str) -> float:
        try:
            value = parse_quantity(text, kind, default_unit)
        except UnitError as error:  # argparse shows the message of this type only
            raise _refuse(str(error)) from None
        if positive and not value > 0:
            raise _refuse(f"must be > 0; got {text!r}")
        return value

    convert.__name__ = kind  # argparse names the type in its messages
    return convert


def number(text: str) -> float:
    """An argparse ``type=`` for a plain number (strict: see :func:`parse_number`)."""
    try:
        return parse_number(text)
    except UnitError as error:
        raise _refuse(str(error)) from None


def integer(text: str) -> int:
    """An argparse ``type=`` for a whole number (strict: see :func:`parse_integer`)."""
    try:
        return parse_integer(text)
    except UnitError as error:
        raise _refuse(str(error)) from None
