"""The grids that the accuracy benchmarks compare, in one place (``plane.py``,
``physical_band.py``): today's default beside the options that aim beyond the paper's band."""

from __future__ import annotations

from segjax import Grid

COMPARED = {
    "default: capped flux, CN + safeguard, quadratic stations, 96 × 48": Grid(),
    "front stations, 96 × 48": Grid(grading="front"),
    "front stations, 72 × 48": Grid(num_x=72, grading="front"),
    "fitted flux, TR-BDF2, 96 × 48": Grid(flux="fitted", scheme="tr_bdf2"),
    "front stations, moving z nodes, 96 × 48": Grid(grading="front", z_grading="interface"),
}

FINE_MOVING = {
    "front stations, moving z nodes, 384 × 48": Grid(num_x=384, grading="front",
                                                     z_grading="interface"),
}
"""Moving z nodes with 4× the stations: where the x error they leave at 96 goes."""

STIFF = {
    "stiff preset: front stations, moving z nodes, 1024 × 128": Grid.stiff(),
}
"""``Grid.stiff()``: the preset for strong segregation, at ≈ 200× the default's cost."""
