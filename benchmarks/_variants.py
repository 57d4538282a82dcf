"""The grids that the accuracy benchmarks compare, in one place (``plane.py``,
``physical_band.py``): today's default beside the options that aim beyond the paper's band."""

from __future__ import annotations

from segjax import Grid

COMPARED = {
    "default: capped flux, CN + safeguard, quadratic stations, 96 × 48": Grid(),
    "front stations, 96 × 48": Grid(grading="front"),
    "front stations, 72 × 48": Grid(num_x=72, grading="front"),
    "front stations, 64 × 48": Grid(num_x=64, grading="front"),
    "fitted flux, TR-BDF2, 96 × 48": Grid(flux="fitted", scheme="tr_bdf2"),
    "front stations, moving z nodes, 96 × 48": Grid(grading="front", z_grading="interface"),
}

BEFORE = {
    "the default, retry in 16 chunks (the rule before; same values)": Grid(retry_chunks=16),
}
"""The default grid as it ran before the retry's chunk rule (``Grid.retry_chunk_columns``)
changed: the same values (to 7e-16), for its time beside today's in one run."""

FINE_MOVING = {
    "front stations, moving z nodes, 384 × 48": Grid(num_x=384, grading="front",
                                                     z_grading="interface"),
}
"""Moving z nodes with 4× the stations: where the x error they leave at 96 goes."""

STIFF = {
    "stiff preset: front stations, moving z nodes, 1024 × 128": Grid.stiff(),
}
"""``Grid.stiff()``: the preset for strong segregation, at ≈ 200× the default's cost."""

EXTRAPOLATED = {
    "backward Euler, front stations, moving z nodes, 192 × 48, Richardson in x":
        Grid(num_x=192, scheme="backward_euler", grading="front", z_grading="interface"),
    "stiff preset, Richardson against its half grid (512 × 64)": Grid.stiff(),
}
"""Solved with ``segjax.intensity(..., richardson=True)`` (``Grid.richardson_half``).
Backward Euler on 192 and on 96 stations, extrapolated as 2 I_192 − I_96: every step is of one
first-order scheme, so the x error keeps one form where fronts are sharp, and the extrapolation
removes it (with 96 and 48 stations: 74 % of the 12 × 12 plane within 1e-3, worst 1.1e-2).
``Grid.stiff()`` (Crank–Nicolson) and its half grid in x and z, (4 I_h − I_2h)/3: one fixed pair
of grids, differentiable, at about 1.2× the preset's cost (``plane.py``, ``physical_band.py``)."""


def variants(*groups):
    """label → (grid, richardson) over the given groups of this module, in order: the grids of
    ``EXTRAPOLATED`` are solved with ``richardson=True``, the others without."""
    return {label: (grid, group is EXTRAPOLATED) for group in groups
            for label, grid in group.items()}
