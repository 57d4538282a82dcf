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


@pytest.mark.parametrize("first_grid, start", [(Grid(num_x=24, num_z=12), 1),
                                               (Grid(num_x=96, num_z=48), 3)])
def test_points_climb_from_above_the_first_grid_until_accepted_each_grid_solved_once(
        first_grid, start):
    # Point p is accepted on rung needed[p] (0: settled on the first grid; 4: on no rung).
    needed = np.array([0, 1, 2, 3, 4, 2, 3])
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

    done = climb(LADDER, solver, needed == 0, judge, first_grid=first_grid)

    # accepted where settled, or where the rung it needs is one the climb reaches
    np.testing.assert_array_equal(done, (needed == 0) | ((needed >= start) & (needed <= 3)))
    for p in range(needed.size):
        if needed[p] == 0:
            assert p not in judged
        else:  # judged on each rung from the start up to its own (or the top)
            top = 3 if needed[p] < start else min(needed[p], 3)
            assert judged[p] == list(range(start, top + 1))
    assert max(solver.count.values()) == 1  # no point solved twice on one grid
    assert (24, 0) not in solver.count  # a settled point is never solved
    if start == 3:  # rung 3 needs rungs 2 and 1 below it, not the half grid
        assert (24, 6) not in solver.count and (48, 6) in solver.count
        assert (96, 6) in solver.count and (192, 6) in solver.count


def test_quarter_grid_absent_when_the_half_grid_has_none():
    ladder = (Grid(num_x=8, num_z=8), Grid(num_x=16, num_z=16))  # half 4 × 4: no half
    seen = []

    def judge(k, points, finer, lower, lowest):
        seen.append((k, lowest is None, lower is None))
        return np.zeros(points.size, bool)

    done = climb(ladder, lambda k, grid, points: points * 1.0, np.zeros(2, bool), judge,
                 first_grid=Grid(num_x=4, num_z=4))
    assert not done.any()
    assert seen == [(1, True, False), (2, False, False)]


def test_a_ladder_that_never_passes_the_first_grid_is_refused():
    with pytest.raises(ValueError, match="ladder must reach beyond the first grid"):
        climb(LADDER, FakeSolver(), np.zeros(2, bool), lambda *a: np.ones(2, bool),
              first_grid=Grid(num_x=192, num_z=96))
