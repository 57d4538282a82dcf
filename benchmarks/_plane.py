"""The (Λ, Pe) plane of the accuracy benchmarks beyond the paper's band, in one place:
Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], ``size`` log-spaced values per axis (``plane.py`` stores its
converged reference; ``refined_deposit.py``, ``status_deposit.py`` and
``status_derivatives.py`` sample the same points)."""

from __future__ import annotations

import numpy as np

LAM_RANGE = (1e-2, 1e2)
PE_RANGE = (1.0, 1e3)


def plane(size):
    """The plane's points (Λ, Pe), flat, Λ varying slowest."""
    lam, pe = np.meshgrid(np.geomspace(*LAM_RANGE, size), np.geomspace(*PE_RANGE, size),
                          indexing="ij")
    return lam.ravel(), pe.ravel()
