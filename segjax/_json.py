"""JSON-ready values: what the command and the fit reports write is strict JSON (no NaN)."""

from __future__ import annotations

import math

import numpy as np


def json_safe(value):
    """``value`` with non-finite floats as None (null), arrays as lists and NumPy scalars as
    Python numbers, through dicts, lists and tuples."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
