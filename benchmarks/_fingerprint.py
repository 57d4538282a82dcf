"""A short hash of the solver sources, printed in every results file, so that a table can be
matched to the solver state that produced it."""

from __future__ import annotations

import hashlib
from pathlib import Path

import segjax

SOLVER_FILES = ("_numerics/column.py", "_numerics/flux.py", "_numerics/step.py",
                "_numerics/tridiagonal.py", "_numerics/newton.py", "_numerics/march.py",
                "_numerics/adjoint.py", "_numerics/fitted_flux.py", "_numerics/fitted_march.py",
                "_numerics/moving_nodes.py", "_numerics/batching.py", "_stations.py",
                "_solve.py", "_grid.py", "_flow.py", "_front_table.py", "_spline.py")
TABLE_FILES = ("data/front_table.npz",)
"""The modules whose code decides a solve's numbers (the moving nodes, the batching rule and the
front stations were missing once: a change of the node placement alone left the hash as it
was). ``TABLE_FILES``: the data a solve reads (the front stations' table)."""


def solver_fingerprint(tables: bool = True) -> str:
    """First 12 hex digits of the sha256 of the solver modules, and of the data they read
    unless ``tables=False`` (what a table stores of the solver that made it)."""
    digest = hashlib.sha256()
    package = Path(segjax.__file__).resolve().parent
    for name in SOLVER_FILES + (TABLE_FILES if tables else ()):
        path = package / name
        if path.exists():
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]
