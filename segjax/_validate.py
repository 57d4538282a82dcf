"""Checks of user input at the public boundary.

Concrete values (Python numbers, NumPy arrays, JAX arrays outside a trace) are checked and a
``ValueError`` names the parameter, its value and the valid range. Traced values (inside
``jit``, ``vmap`` or ``grad``) cannot be inspected and pass these checks; the solver itself
turns a traced point outside the model's range (Pe below ``SOLVABLE_PE``, c0 outside (0, 1),
|Λ| beyond ``SOLVABLE_LAM`` or not finite; ``segjax._solve``) into NaN with an unconverged
status (``segjax._solve._solve_flat``).
"""

from __future__ import annotations

import numbers

import jax
import numpy as np


def concrete(value, name=None):
    """``value`` as a NumPy float array, or ``None`` when it is a JAX tracer; a ValueError
    (naming ``name``) for what is not numbers: None, text, complex or non-numeric objects."""
    if isinstance(value, jax.core.Tracer):
        return None
    what = f"{name} must be a number or an array of numbers" if name else (
        "expected a number or an array of numbers")
    if value is None or isinstance(value, (str, bytes)):
        raise ValueError(f"{what}; got {value!r}")
    if np.ma.is_masked(value):  # np.asarray drops the mask: its entries would be solved
        count = int(np.ma.count_masked(value))
        raise ValueError(f"{name or 'an input'} has masked entries ({count}), which would be "
                         "used as if they were data; pass the unmasked "
                         "ones (value.compressed()) or fill them (value.filled(...))")
    try:
        array = np.asarray(value)
        if array.dtype.kind not in "biuf":  # bool, integers, floats: numbers; text is not
            raise TypeError(f"entries of dtype {array.dtype}")
        return array.astype(float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{what}; got {value!r}") from error


def check_number(name, value, **bounds):
    """:func:`check_range` for a parameter that must be a single real number (a tolerance, a
    feed fraction): an array, a list or text is refused by name."""
    if isinstance(value, jax.core.Tracer):
        return
    if (isinstance(value, bool)
            or not isinstance(value, (numbers.Real, np.ndarray, np.generic, jax.Array))
            or np.ndim(value) != 0):
        raise ValueError(f"{name} must be a single number; got {value!r}")
    check_range(name, value, **bounds)


def array_shape(name, value) -> tuple:
    """``np.shape(value)``, or a ValueError naming ``name`` for a ragged nesting of lists."""
    if isinstance(value, jax.core.Tracer):
        return value.shape
    try:
        return np.shape(value)
    except ValueError:
        raise ValueError(f"{name} must be a number or a rectangular array of numbers; got "
                         f"{value!r}, whose rows differ in length") from None


def point_shape(**values) -> tuple:
    """The broadcast shape of the named inputs (``lam=…, pe=…``), which must broadcast and
    hold at least one point (ValueError naming them otherwise)."""
    shapes = {name: array_shape(name, value) for name, value in values.items()}
    listed = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
    try:
        shape = np.broadcast_shapes(*shapes.values())
    except ValueError:
        raise ValueError(f"{', '.join(shapes)} must broadcast to one shape; got the shapes "
                         f"{listed}") from None
    if 0 in shape:
        raise ValueError(f"{', '.join(shapes)} hold no point (broadcast shape {shape}); pass at "
                         "least one value each")
    return shape


def _describe(array: np.ndarray) -> str:
    if array.ndim == 0:
        return repr(float(array))
    return f"array with entries in [{np.nanmin(array):g}, {np.nanmax(array):g}]"


def check_range(name, value, *, low=None, high=None, low_open=True, high_open=True, unit=""):
    """Raise ``ValueError`` unless every entry of ``value`` is finite and within the bounds
    (True and False are refused: a switch where a number belongs, taken as 1 or 0)."""
    if not isinstance(value, jax.core.Tracer):
        array_shape(name, value)  # a ragged list, by name
    if not isinstance(value, jax.core.Tracer) and np.asarray(value).dtype == bool:
        raise ValueError(f"{name} must be a number or an array of numbers, not True or False; "
                         f"got {value!r}")
    array = concrete(value, name)
    if array is None:
        return
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    interval = ("(" if low_open else "[") + f"{lo}, {hi}" + (")" if high_open else "]")
    suffix = f" {unit}" if unit else ""
    if not np.all(np.isfinite(array)):
        raise ValueError(
            f"{name} must be finite and in {interval}{suffix}; got {_describe_raw(array)}"
        )
    ok = np.ones(array.shape, bool)
    if low is not None:
        ok &= (array > low) if low_open else (array >= low)
    if high is not None:
        ok &= (array < high) if high_open else (array <= high)
    if not np.all(ok):
        bad = float(array[~ok].ravel()[0])
        raise ValueError(f"{name} must be in {interval}{suffix}; got {bad!r}")


def _describe_raw(array: np.ndarray) -> str:
    bad = array[~np.isfinite(array)].ravel()
    return repr(float(bad[0])) if bad.size else _describe(array)


def check_positive(name, value, unit=""):
    """Raise ``ValueError`` unless every entry is finite and > 0."""
    check_range(name, value, low=0.0, unit=unit)


SPECIES = ("small", "large")
"""The species a solve can be for: c = c_s (small) or c = c_l = 1 − c_s (large)."""


def check_species(species, lam):
    """``species`` is "small" or "large"; with "large" a concrete Λ must not be negative (a
    negative Λ already selects the large-particle equation: both would flip it back)."""
    check_choice("species", species, SPECIES)
    if species != "large":
        return
    signed = concrete(lam, "lam")
    if signed is not None and np.any(signed < 0):
        raise ValueError(
            "lam: with species='large' give Λ ≥ 0 (its magnitude |S| L / δ²); a negative Λ "
            "already selects the large-particle equation, and both together would solve the "
            f"small-particle one; got lam = {float(np.min(signed)):g}")


def check_positive_int(name, value):
    """Raise ``ValueError`` unless ``value`` is an integer ≥ 1 (bool excluded)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer (1, 2, ...); got {value!r}")


def check_bool(name, value):
    """Raise ``ValueError`` unless ``value`` is True or False (a switch, not a truthy value)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False; got {value!r}")


def check_choice(name, value, choices):
    """Raise ``ValueError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        options = ", ".join(repr(c) for c in choices)
        raise ValueError(f"{name} must be one of {options}; got {value!r}")
