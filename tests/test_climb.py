"""The climb up a refinement ladder (segjax._climb), on a stand-in for the solver: which
rungs each point is judged on, with which solves, and that no point is solved twice on a grid."""

import collections

import numpy as np
import pytest

from segjax import Grid
from segjax._climb import climb, estimate_grids

LADDER = (Grid(num_x=48, num_z=24), Grid(num_x=96, num_z=48), Grid(num_x=192, num_z=96))


class FakeSolver:
    """Stands in for a batch solve: point p on a grid of num_x stations gives
    (p + 1/num_x, [p, num_x]), and every (grid, point) solved is counted."""

    def __init__(self):
        self.count = collections.Counter()

    def __call__(self, k, grid, points):
        for p in points.tolist():
            self.count[(grid.num_x, p)] += 1
        assert grid == estimate_grids(LADDER)[k + 1]  # rung k's own grid
        return points + 1.0 / grid.num_x, np.stack([points, np.full(points.size, grid.num_x)],
                                                   axis=1)


def test_points_climb_from_their_start_until_accepted_each_grid_solved_once():
    # Point p is accepted on rung needed[p] (0: not climbing; 4: on no rung).
    needed = np.array([0, 1, 2, 3, 4, 2, 3])
    start = np.array([0, 1, 1, 1, 1, 2, 3])
    solver = FakeSolver()
    judged = collections.defaultdict(list)

    def judge(k, points, finer, lower, lowest):
        value, rows = finer
        np.testing.assert_array_equal(rows[:, 0], points)  # rows follow the points asked
        chain = estimate_grids(LADDER)
        for solves, index in ((finer, k + 1), (lower, k), (lowest, k - 1)):
            grid = chain[index] if index >= 0 else None
            if grid is None:
                assert solves is None
            else:
                np.testing.assert_allclose(solves[0], points + 1.0 / grid.num_x)
        for p in points.tolist():
            judged[p].append(k)
        return needed[points] == k

    done = climb(LADDER, solver, start, judge)

    np.testing.assert_array_equal(done, needed <= 3)
    for p in range(needed.size):
        top = min(needed[p], 3)
        assert judged[p] == list(range(start[p], top + 1)) if start[p] else p not in judged
    assert max(solver.count.values()) == 1  # no point solved twice on one grid
    # Point 6 starts on rung 3 and needs rungs 2 and 1 below it, not the half grid.
    assert (24, 6) not in solver.count and (48, 6) in solver.count and (192, 6) in solver.count
    assert (24, 0) not in solver.count  # a point that does not climb is never solved


def test_quarter_grid_absent_when_the_half_grid_has_none():
    ladder = (Grid(num_x=8, num_z=8), Grid(num_x=16, num_z=16))  # half 4 × 4: no half
    seen = []

    def judge(k, points, finer, lower, lowest):
        seen.append((k, lowest is None, lower is None))
        return np.zeros(points.size, bool)

    done = climb(ladder, lambda k, grid, points: points * 1.0, np.ones(2, int), judge)
    assert not done.any()
    assert seen == [(1, True, False), (2, False, False)]


def test_start_must_name_rungs_of_the_ladder_only():
    with pytest.raises(ValueError, match="start"):
        climb(LADDER, FakeSolver(), np.array([0, 4]), lambda *a: np.ones(1, bool))
