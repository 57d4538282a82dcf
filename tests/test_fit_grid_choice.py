"""``fit(grid="refined")``: each solved condition on the grid it needs (``_grid_choice``).

Default run: with the conditions split over grids (``_loss.GridGroups``) every model value is
its own heap's solve on its own grid; a weakly segregating material stays on the first grid;
a bad ``grid`` names the choices. Slow: on a cheap ladder (48 × 24 → 96 × 48 → 192 × 96, set
through ``ladder_grids``) each condition of data beyond the band sits on a grid at least as
fine as it needs at the start and at the optimum; on the real ladder, data made on a
converged grid, the refined fit recovers the constants that the default grid's fit misses.
"""

import warnings

import numpy as np
import pytest

import segjax
from segjax import Grid, ScalingConstants
from segjax.fitting import _grid_choice, synthetic_set
from segjax.fitting._loss import build_problem

# A material that segregates more strongly and diffuses less than the paper's beads:
# Λ·Pe ≈ 130–180 and Pe ≈ 20–320 at these fills, beyond the band (Λ·Pe ≲ 30) the default
# grid resolves.
STRONG = ScalingConstants(C_S=1.0, C_delta=4.1, beta_delta=0.35, C_D=0.02, beta_D=1.42)
RISE = np.geomspace(1e-3, 3e-2, 6)  # v_r, m/s
CHEAP = (Grid(num_x=48, num_z=24), Grid(num_x=96, num_z=48), Grid(num_x=192, num_z=96))


def strong_sets(grid, rng=None, rise=RISE, lengths=(0.5, 2.0)):
    sets = [synthetic_set(f"I{k}", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": L,
                                                 "alpha_deg": 24.0},
                          sweep="v_r", x=rise, uncertainty=0.005, constants=STRONG, rng=rng,
                          grid=grid)
            for k, L in enumerate(lengths)]
    for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "10%")):
        sets.append(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                  x=np.geomspace(1e-4, 3e-3, 6), uncertainty=sigma,
                                  constants=STRONG, rng=rng))
    return sets


@pytest.fixture(scope="module")
def cheap_fit():
    # The cheap ladder only for this fit: yielded inside the patch, a module-scoped fixture
    # kept it for every later test of the module (the refined fit below then ran on it).
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(_grid_choice, "ladder_grids", lambda: CHEAP)
        sets = strong_sets(CHEAP[2], rise=RISE[1::2], lengths=(0.5,))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = segjax.fit(sets, grid="refined", progress=False)
    return sets, result


@pytest.mark.slow  # 29 s (a fit on the cheap ladder); the grouped model is checked by default
def test_each_condition_is_on_the_grid_it_needs(cheap_fit):
    """Each solved condition sits on a grid at least as fine as the one it needs at the
    initial constants and at the optimum (the finer of the two where they differ)."""
    sets, result = cheap_fit
    problem, _ = build_problem(sets, Grid())
    at_start, _ = _grid_choice.needed_levels(problem, segjax.PAPER_CONSTANTS, CHEAP)
    at_optimum, _ = _grid_choice.needed_levels(problem, result.constants, CHEAP)
    levels = np.array([CHEAP.index(g) for g in result.condition_grids])
    assert np.all(levels >= np.maximum(at_start, at_optimum))
    assert np.all(levels <= np.maximum(at_start, at_optimum.max()))
    assert levels.max() >= 1  # beyond the band: the first grid does not do everywhere
    assert result.grid == CHEAP[levels.max()]
    assert "each on the coarsest grid" in result.grid_selection
    assert "grid: " + result.grid_selection in result.summary()


def test_grouped_predictions_are_each_conditions_own_solve():
    """With the conditions split over grids, every I_d and deposit value is that of its own
    heap solved on its own grid (deposits interpolated on that grid's stations)."""
    from segjax.fitting._loss import GridGroups, predictions

    sets = [synthetic_set("I", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": 0.5,
                                             "alpha_deg": 24.0},
                          sweep="v_r", x=RISE[:3], uncertainty=0.01, constants=STRONG,
                          grid=CHEAP[0]),
            synthetic_set("c", "deposit", {"d_s": 1e-3, "d_l": 2e-3, "q": 4e-4, "L": 0.5},
                          x=np.linspace(0.05, 0.95, 7), uncertainty=0.02, constants=STRONG,
                          grid=CHEAP[0], species="large")]
    levels = np.array([1, 0, 2, 1])  # the deposit's heap first, then the three I_d points
    groups = GridGroups.from_levels(CHEAP, levels)
    problem, layout = build_problem(sets, groups)
    model = np.asarray(predictions(STRONG, problem, groups))
    lam, pe = (np.asarray(a) for a in segjax.dimensionless(
        problem.solve_d_s, problem.solve_d_l, problem.solve_q, problem.solve_L, STRONG))
    where = dict(zip(layout.names, layout.slices, strict=True))
    solution = segjax.solve(lam[0], pe[0], grid=CHEAP[levels[0]], warn=False)
    expected = 1.0 - np.interp(sets[1].x, np.asarray(solution.x),
                               np.asarray(solution.deposit))
    np.testing.assert_allclose(model[where["c"]], expected, rtol=0, atol=1e-12)
    for k in range(3):
        direct = float(segjax.intensity(lam[k + 1], pe[k + 1], grid=CHEAP[levels[k + 1]],
                                        warn=False))
        np.testing.assert_allclose(model[where["I"]][k], direct, rtol=0, atol=1e-12)
    assert len({float(v) for v in model[where["I"]]}) == 3


def test_a_fit_within_the_band_keeps_the_first_grid(monkeypatch):
    """A weakly segregating material (C_S = 0.08: Λ·Pe ≈ 6): every condition is resolved
    by the first grid, and the fit stays on it."""
    monkeypatch.setattr(_grid_choice, "ladder_grids", lambda: CHEAP)
    weak = ScalingConstants(C_S=0.08, C_delta=4.1, beta_delta=0.35, C_D=0.055, beta_D=1.42)
    sets = [synthetic_set("I", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": 0.5,
                                             "alpha_deg": 24.0},
                          sweep="v_r", x=np.array([3e-4, 1e-3]), uncertainty=0.01,
                          constants=weak, grid=CHEAP[0])]
    sets += [synthetic_set(k, k, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                           x=np.geomspace(1e-4, 3e-3, 4), uncertainty="5%", constants=weak)
             for k in ("delta", "D", "S")]
    problem, _ = build_problem(sets, Grid())
    levels, unaccepted = _grid_choice.needed_levels(problem, weak, CHEAP)
    assert np.all(levels == 0) and unaccepted == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = segjax.fit(sets, initial=weak, grid="refined", progress=False, max_steps=30)
    assert result.grid == CHEAP[0] and set(result.condition_grids) == {CHEAP[0]}


def test_a_condition_with_a_profile_is_placed_by_its_deposit():
    """A condition with deposit observations goes on the level of ``refined_deposit`` (I_d and
    the deposit's L1 estimate), one with I_d only on that of ``refined_intensity``; asked for
    deposit tolerance below the 2e-3 that the status was validated for, the profiled condition
    needs its estimate and climbs; the other does not move."""
    PAPER = segjax.PAPER_CONSTANTS
    params = {"d_s": 1e-3, "d_l": 2e-3, "q": 1e-3, "L": 0.5}
    sets = [synthetic_set("c", "deposit", params, x=np.linspace(0.05, 0.95, 5),
                          uncertainty=0.02, constants=PAPER, grid=CHEAP[0]),
            synthetic_set("I", "intensity", {**params, "alpha_deg": 24.0}, sweep="q",
                          x=np.array([1e-3]), uncertainty=0.01, constants=PAPER,
                          grid=CHEAP[0])]
    problem, _ = build_problem(sets, Grid())
    lam, pe = (np.asarray(a) for a in segjax.dimensionless(
        problem.solve_d_s, problem.solve_d_l, problem.solve_q, problem.solve_L, PAPER))
    assert np.asarray(problem.deposit_condition).max() == 0  # the profile is condition 0
    cheap = dict(grid=CHEAP[0], ladder=CHEAP[1:])
    levels = {}
    for tolerance in (2e-3, 1e-3):
        levels[tolerance], _ = _grid_choice.needed_levels(problem, PAPER, CHEAP,
                                                          deposit_tolerance=tolerance)
        expected = segjax.refined_deposit(lam[0], pe[0], deposit_tolerance=tolerance, **cheap)
        assert levels[tolerance][0] == int(expected.level)
        assert levels[tolerance][1] == int(segjax.refined_intensity(lam[1], pe[1],
                                                                    **cheap).level)
    assert levels[1e-3][0] > levels[2e-3][0] and levels[1e-3][1] == levels[2e-3][1]


@pytest.mark.parametrize("grid", ["stiff", 3])
def test_a_bad_grid_names_the_choices(grid):
    with pytest.raises(ValueError, match="grid must be a segjax.Grid, None, 'refined' or 'table'"):
        segjax.fit(strong_sets(CHEAP[0])[2:], grid=grid, progress=False)


@pytest.mark.slow
def test_the_refined_fit_recovers_constants_the_default_grid_misses():
    """Noise-free I_d beyond the band, made on the ladder's top grid (4096 × 512), with δ, D,
    |S|: the default grid's fit is biased by its I_d error (up to ~5e-2 there), the refined
    fit recovers C_S and C_D to a few per cent."""
    sets = strong_sets(_grid_choice.ladder_grids()[-1], lengths=(0.5,))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        default = segjax.fit(sets, progress=False)
        refined = segjax.fit(sets, grid="refined", progress=False)

    def worst(result):
        return max(abs(getattr(result.constants, n) / getattr(STRONG, n) - 1.0)
                   for n in ("C_S", "C_D"))

    assert refined.grid != Grid()
    assert worst(refined) < 0.03
    assert worst(default) > 2.0 * worst(refined)
    # Unresolved means not accepted by the refinement; the moving-node grids' status is
    # conservative there (it called 5 of these 6 conditions unresolved).
    problem, _ = build_problem(sets, Grid())
    _, unaccepted = _grid_choice.needed_levels(problem, refined.constants,
                                               _grid_choice.ladder_grids())
    assert refined.unresolved_conditions == unaccepted == 0
