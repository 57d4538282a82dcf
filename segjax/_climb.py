"""The climb of points up a refinement ladder: one loop for every refined quantity.

Refined I_d (maps and :func:`segjax.refined_intensity`), refined deposits
(:func:`segjax.refined_deposit`) and refined derivatives (``derivative_tolerance``) take the
same steps. A point that its first grid does not settle is judged on rung k of the ladder
G_1, G_2, … (each grid the previous one with num_x and num_z doubled), from the first rung with
more x stations × z nodes than the first grid (:func:`first_rung_above`) upwards, from three
solves: on G_k, on the grid below it and on the one below that — for G_1, its own half and
quarter grids (:func:`estimate_grids`). There the quantity's estimate is made
(``segjax._refine.error_estimate`` for values, ``segjax._refined_deposit.deposit_estimate``
for deposits); where it is accepted the point stops, else it goes on to G_{k+1}, and a point
that the top rung does not settle keeps its values from there.

What differs between the quantities is only how a batch of points is solved on one grid
(``solve``: I_d and status, the deposit, or forward-mode derivatives) and how a rung's three
solves are judged (``judge``: the estimate, the acceptance rule, and writing the rung's values
into the caller's result). Every point is solved at most once per grid: the solves of rung
k − 1 serve again as rung k's "grid below".

Host-side: the points' values are concrete NumPy arrays between compiled batch solves.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np

from ._solve import _has_half_grid


def estimate_grids(ladder) -> list:
    """The ladder with the grids its first estimate needs below it: ``[quarter, half,
    G_1, G_2, …]`` (quarter None where the half grid has no half grid). Rung k's grid is at
    index k + 1, the grid below it at k and the one below that at k − 1."""
    half = ladder[0].coarsened()
    return [half.coarsened() if _has_half_grid(half) else None, half, *ladder]


class RungSolves:
    """Solves of points on the grids a climb needs, each point solved at most once per grid.

    Rung k ≥ 1 is ``ladder[k − 1]``; rung 0 is the first rung's half grid and rung −1 its
    quarter grid (None where the half grid has no half grid).

    Args:
        ladder: the checked ladder (``segjax._refine.check_ladder``).
        solve: ``solve(k, grid, points) -> rows``: the solves of the flat indices ``points``
            on rung k's ``grid``, a pytree whose leaves have the points along their first
            axis (NumPy).
    """

    def __init__(self, ladder, solve: Callable):
        self.chain = estimate_grids(ladder)  # rung k at index k + 1
        self._solve = solve
        self._row = [{} for _ in self.chain]  # per grid: point -> row of its solves
        self._rows = [None] * len(self.chain)

    def on_rung(self, k: int, points: np.ndarray):
        """The solves of ``points`` on rung ``k`` (a pytree, points first), or None where the
        rung has no grid."""
        index = k + 1
        if index < 0 or self.chain[index] is None:
            return None
        row = self._row[index]
        todo = np.array([p for p in dict.fromkeys(points.tolist()) if p not in row], int)
        if todo.size:
            new = self._solve(k, self.chain[index], todo)
            known = self._rows[index]
            offset = 0 if known is None else len(jax.tree_util.tree_leaves(known)[0])
            self._rows[index] = new if known is None else jax.tree_util.tree_map(
                lambda a, b: np.concatenate([a, b]), known, new)
            row.update((p, offset + j) for j, p in enumerate(todo.tolist()))
        rows = np.array([row[p] for p in points.tolist()], int)
        return jax.tree_util.tree_map(lambda a: np.asarray(a)[rows], self._rows[index])


def first_rung_above(grid, ladder) -> int:
    """The rung (1, 2, …) where a climb from ``grid`` starts: the first grid of ``ladder``
    with more x stations × z nodes than ``grid`` (a coarser or equal rung cannot improve on
    it, though it serves as a grid below for the estimate). ValueError where there is none."""
    for k, rung in enumerate(ladder, start=1):
        if rung.num_x * rung.num_z > grid.num_x * grid.num_z:
            return k
    top = ladder[-1]
    raise ValueError(f"ladder must reach beyond the first grid ({grid.num_x} × {grid.num_z}): "
                     "a climb starts on the first rung with more x stations × z nodes; the "
                     f"ladder's finest is {top.num_x} × {top.num_z}")


def climb(ladder, solve: Callable, settled, judge: Callable, *, first_grid) -> np.ndarray:
    """Climb each point that ``first_grid`` did not settle, from the first rung above it
    (:func:`first_rung_above`), until ``judge`` accepts it or the ladder ends.

    Args:
        ladder: the checked ladder (``segjax._refine.check_ladder``).
        solve: as for :class:`RungSolves`.
        settled: per point (flat), True where the first grid's value stands (no climb).
        judge: ``judge(k, points, finer, lower, lowest) -> accepted``: the points (flat
            indices) judged on rung k, with their solves on rung k, k − 1 and k − 2 (None
            where there is no such grid); returns a boolean per point. It records the rung's
            values for the points: a point that goes on is recorded again higher up, so
            what stays is the last rung each point reached.
        first_grid: the grid that gave the values of the settled points.

    Returns:
        per point, whether it was accepted (True where ``settled``).
    """
    done = np.array(settled, bool).ravel()
    points = np.nonzero(~done)[0]
    solves = RungSolves(ladder, solve)
    for k in range(first_rung_above(first_grid, ladder), len(ladder) + 1):
        if points.size == 0:
            break
        lowest = solves.on_rung(k - 2, points)
        lower = solves.on_rung(k - 1, points)
        finer = solves.on_rung(k, points)
        ok = np.asarray(judge(k, points, finer, lower, lowest), bool)
        done[points[ok]] = True
        points = points[~ok]
    return done
