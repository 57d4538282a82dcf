"""Sizes a user types, bounded by what the machine can hold.

A grid of 10⁹ x steps, a field of 10⁵ × 10⁵ nodes or a phase map of 10¹⁰ points would not fail:
it would grow until the machine swaps or the kernel kills it. Each of them is estimated here
before anything is allocated, and refused, with the estimate, when it exceeds the memory that
is available (``/proc/meminfo``'s MemAvailable, or the physical memory). The estimates are
deliberately generous (every temporary copy counted); ``SEGJAX_MEMORY_LIMIT`` (bytes, e.g.
``8e9``) replaces the machine's figure.
"""

from __future__ import annotations

import os

_FLOAT = 8  # bytes: the estimates assume float64
MAP_BYTES_PER_POINT = 30 * _FLOAT
"""Host memory per phase-map point: axes, (Λ, Pe), sorted and padded copies, I_d, status."""


def available_memory() -> float:
    """Bytes that a run may use: ``SEGJAX_MEMORY_LIMIT``, MemAvailable, or physical memory."""
    limit = os.environ.get("SEGJAX_MEMORY_LIMIT")
    if limit:
        try:
            value = float(limit)
        except ValueError:
            value = float("nan")
        if not value > 0:
            raise ValueError(f"SEGJAX_MEMORY_LIMIT must be a number of bytes > 0; got {limit!r}")
        return value
    try:
        with open("/proc/meminfo", encoding="ascii") as file:
            for line in file:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


def _gb(nbytes: float) -> str:
    return f"{nbytes / 1e9:.3g} GB"


def check_memory(what: str, nbytes: float, hint: str) -> None:
    """Raise ``MemoryError``-like ``ValueError`` when ``nbytes`` exceeds the memory available.

    Args:
        what: the request, as the user gave it (``"a phase map of 2e9 points"``).
        nbytes: the estimate, bytes.
        hint: how to make it smaller.
    """
    available = available_memory()
    if nbytes > available:
        raise ValueError(f"{what} needs about {_gb(nbytes)} of memory, more than the "
                         f"{_gb(available)} available; {hint}")


def solve_bytes(num_x: int, num_z: int, batch: int, output: str) -> float:
    """Estimated peak memory of one batched solve (``output``: intensity, deposit, field)."""
    stations = 6.0 * (num_x + 1) * _FLOAT  # x, 1 − x, Δx on the host and the device
    columns = 40.0 * batch * (num_z + 1) * _FLOAT  # a column of state and its Newton system
    if output == "field":
        stored = 4.0 * batch * (num_x + 1) * (num_z + 1) * _FLOAT
    elif output == "deposit":
        stored = 4.0 * batch * (num_x + 1) * _FLOAT
    else:
        stored = 0.0
    return stations + columns + stored


def check_solve(num_x: int, num_z: int, batch: int, output: str) -> None:
    """:func:`check_memory` for a solve on a ``num_x`` × ``num_z`` grid of ``batch`` cases."""
    check_memory(f"a solve of {batch} case(s) on a {num_x} × {num_z} grid"
                 + (" with the field" if output == "field" else ""),
                 solve_bytes(num_x, num_z, batch, output),
                 "use a smaller grid or batch"
                 + (", or segjax.intensity (no field, no deposit)" if output != "intensity"
                    else ""))


def check_map(num_points: int, chunk_size: int, num_x: int, num_z: int) -> None:
    """:func:`check_memory` for a phase map of ``num_points`` points."""
    nbytes = num_points * MAP_BYTES_PER_POINT + solve_bytes(num_x, num_z, chunk_size,
                                                            "intensity")
    check_memory(f"a phase map of {num_points:,} points", nbytes,
                 "use fewer points per axis, or split the map into several runs")
