"""Deposits of many heaps on one grid, for the deposit benchmarks (``refined_deposit.py``,
``status_deposit.py``); their L1 distances: ``segjax._refined_deposit.deposit_distances``."""

from __future__ import annotations

import numpy as np

import segjax


def deposits(lam, pe, grid, batch=8, c0=0.5):
    """(x rows, deposit rows): each heap's deposit points and c(x, −1) on ``grid`` at feed
    ``c0``, solved in batches of ``batch`` (a fine grid's batch stays small in memory)."""
    xs, cs = [], []
    for k in range(0, lam.size, batch):
        s = segjax.solve(lam[k:k + batch], pe[k:k + batch], c0=c0, grid=grid, warn=False)
        xs += list(np.broadcast_to(np.asarray(s.x), np.shape(s.deposit)))
        cs += list(np.asarray(s.deposit))
    return xs, cs
