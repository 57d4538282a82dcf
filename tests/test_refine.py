"""Phase maps refined to a tolerance (``phase_map(..., refine=True)``, ``segjax._refine``).

The refinement keeps every point that the map's grid resolves, re-solves the others on a
ladder of grids, each the previous one doubled, and accepts a point where its status on a rung
says resolved or the estimate from the rungs below (about 2 or 3 × |I_k − I_{k−1}|) is within
the tolerance. Checked here: the
values and estimates are exactly those of direct solves on the rungs, the acceptance rule,
that the refined values approach converged I_d at unresolved points, that a second map
compiles nothing, and the errors for a bad ladder or tolerance.
"""

import numpy as np
import pytest

import segjax
import segjax._solve
from segjax import Grid
from segjax._phase import phase_map
from segjax._refine import THREE_GRID_FACTOR, default_ladder, error_estimate

BASE = Grid(num_x=48, num_z=24)
LADDER = (Grid(num_x=96, num_z=48), Grid(num_x=192, num_z=96))
LAM = np.array([0.1, 1.0, 3.0])
PE = np.array([10.0, 300.0])
MAP = dict(grid=BASE, chunk_size=16, progress=False)
# Converged I_d (refinement with Richardson extrapolation; benchmarks/plane.py references and
# 32 768 × 4096 solves of benchmarks/sharp_front_reference.py).
CONVERGED = {(1.0, 300.0): 0.725080, (1.0, 1000.0): 0.732607, (3.0, 1000.0): 0.993950,
             (10.0, 1000.0): 0.999590}


@pytest.fixture(scope="module")
def maps():
    plain = phase_map("lam", LAM, "pe", PE, **MAP)
    refined = phase_map("lam", LAM, "pe", PE, refine=True, tolerance=1e-3, ladder=LADDER, **MAP)
    return plain, refined


def _direct(grid, lam, pe):
    value, status = segjax.intensity(lam, pe, grid=grid, warn=False, return_status=True)
    return np.asarray(value), np.asarray(status.resolved)


def test_resolved_points_keep_the_map_grid_and_the_others_climb_the_ladder(maps):
    plain, refined = maps
    kept = plain.resolved
    assert kept.any() and (~kept).any()  # the case mixes both
    np.testing.assert_array_equal(refined.level[kept], 0)
    np.testing.assert_array_equal(refined.intensity[kept], plain.intensity[kept])
    assert np.all(np.isnan(refined.error[kept]))
    assert np.all(refined.level[~kept] >= 1)


def test_refined_values_and_estimates_are_those_of_the_rungs(maps):
    """Each refined value is the direct solve on its rung, and its estimate is that of
    ``error_estimate`` from the two rungs below (for the first rung: its half and quarter
    grids)."""
    plain, refined = maps
    lam, pe = refined.lam[~plain.resolved], refined.pe[~plain.resolved]
    level = refined.level[~plain.resolved]
    half = LADDER[0].coarsened()
    rungs = [_direct(g, lam, pe) for g in (half.coarsened(), half, *LADDER)]
    value = np.choose(level + 1, [r[0] for r in rungs])
    below = np.choose(level, [r[0] for r in rungs])
    lowest = np.choose(level - 1, [r[0] for r in rungs])
    np.testing.assert_allclose(refined.intensity[~plain.resolved], value, rtol=0, atol=1e-13)
    np.testing.assert_allclose(refined.error[~plain.resolved],
                               error_estimate(value, below, lowest), rtol=1e-9, atol=1e-13)
    # a point climbs to the second rung exactly where the first did not accept it
    first = error_estimate(rungs[2][0], rungs[1][0], rungs[0][0])
    np.testing.assert_array_equal(level == 2, ~(rungs[2][1] | (first <= 1e-3)))


def test_the_estimate_rule():
    """2 |Δ_k| after monotone convergence at an observed order between 1 and 3 (differences
    shrinking 2- to 8-fold), 3 max(|Δ_k|, |Δ_{k−1}| / 8) otherwise."""
    finer = np.full(8, 0.50)
    lower = np.array([0.49, 0.49, 0.49, 0.51, 0.49, 0.49, 0.49, 0.50])
    # first order, slower than first, oscillating, one sign from above, second order, third
    # order, faster than any order of the march (at (Λ, Pe) = (1.43, 289) the differences of
    # 128 × 16 → 256 × 32 → 512 × 64 shrank 24-fold and 1.25 |Δ_k| was below the error), and
    # two equal values after a large step (no evidence of convergence: Δ_k counts as at least
    # |Δ_{k−1}| / 8)
    lowest = np.array([0.47, 0.485, 0.52, 0.53, 0.45, 0.41, 0.39, 0.42])
    np.testing.assert_allclose(error_estimate(finer, lower, lowest),
                               [0.02, 0.03, 0.03, 0.02, 0.02, 0.02, 0.0375, 0.03],
                               rtol=1e-12)
    np.testing.assert_allclose(error_estimate(finer, lower), [0.03] * 7 + [0.0], atol=1e-15)
    same = np.full(3, 0.25)  # a value all grids agree on has no error to estimate
    np.testing.assert_array_equal(error_estimate(same, same, same), 0.0)


def test_resolved_means_status_or_estimate_within_the_tolerance(maps):
    _, refined = maps
    with np.errstate(invalid="ignore"):
        expected = np.asarray(refined.status.resolved) | (refined.error <= 1e-3)
    np.testing.assert_array_equal(refined.resolved, expected)
    # points that left the ladder unaccepted carry the top rung's value
    assert np.all(refined.level[~refined.resolved] == len(LADDER))


def test_refinement_approaches_the_converged_value(maps):
    """At (1, 300), unresolved on the 48 × 24 grid (5e-2 off at 96 × 48), the ladder's value is
    closer to the converged I_d than the map grid's."""
    plain, refined = maps
    j, i = 1, 1  # Pe = 300, Λ = 1
    truth = CONVERGED[(1.0, 300.0)]
    assert not plain.resolved[j, i]
    assert abs(refined.intensity[j, i] - truth) < 0.5 * abs(plain.intensity[j, i] - truth)


def test_a_second_refined_map_compiles_nothing(maps):
    before = segjax._solve.TRACE_COUNT["solve"]
    again = phase_map("lam", LAM[::-1], "pe", PE, refine=True, tolerance=1e-3, ladder=LADDER,
                      **MAP)
    assert segjax._solve.TRACE_COUNT["solve"] == before
    assert again.intensity.shape == (PE.size, LAM.size)


@pytest.mark.parametrize("options, match", [
    (dict(refine="yes"), "refine must be True or False"),
    (dict(refine=True, progress="no"), "progress must be True or False"),
    (dict(refine=True, tolerance=0.0), "tolerance"),
    (dict(refine=True, tolerance=2.0), "tolerance"),
    (dict(refine=True, ladder=(Grid(num_x=96, num_z=48), Grid(num_x=128, num_z=96))),
     "doubled"),
    (dict(refine=True, ladder=()), "ladder must be a non-empty sequence"),
    (dict(refine=True, ladder=(Grid(num_x=6, num_z=2),)), "no half grid"),
])
def test_bad_refinement_options_name_the_parameter(options, match):
    with pytest.raises(ValueError, match=match):
        phase_map("lam", LAM, "pe", PE, **(MAP | options))


def test_the_default_ladder_is_the_stiff_preset_halved_and_doubled():
    ladder = default_ladder()
    assert ladder[1] == Grid.stiff()
    assert [(g.num_x, g.num_z) for g in ladder] == [(512, 64), (1024, 128), (2048, 256),
                                                     (4096, 512)]
    assert all(g.grading == "front" and g.z_grading == "interface" for g in ladder)


@pytest.mark.slow
def test_default_ladder_within_the_tolerance_at_the_stiff_corners():
    """Λ = 1, 3, 10 at Pe = 1000, none resolved by the default grid (2.6–6.2e-2 off): every
    point accepted, within 1e-3 of the converged I_d, and the estimate not below the error."""
    lam = np.array([1.0, 3.0, 10.0])
    m = phase_map("lam", lam, "pe", [1000.0], grid=Grid(), chunk_size=16, progress=False,
                  refine=True)
    truth = np.array([CONVERGED[(a, 1000.0)] for a in lam])
    error = np.abs(m.intensity[0] - truth)
    assert np.all(m.level[0] >= 1) and np.all(m.resolved[0])
    assert np.all(error <= 1e-3), error
    assert np.all(error <= m.error[0]), (error, m.error[0])


@pytest.mark.slow  # ≈ 12 s: four grids of the real ladder at one point
def test_first_rung_estimate_covers_an_error_that_grows_under_refinement():
    """At (Λ, Pe) = (0.44, 66.8) the differences of the real ladder's first grids shrink
    31-fold (128 × 16 → 256 × 32: 2.2e-3, → 512 × 64: 7.0e-5) while 512 × 64 is still 2.0e-4
    from 1024 × 128: the small safety factor, 2 × 7.0e-5, would be 1.4× below that error
    (measured). The estimate from 128 × 16, 256 × 32 and 512 × 64 must cover it. (The case
    used before, (1.43, 289), is now 9.7e-5 from 1024 × 128 on 512 × 64, no longer the case
    this test needs.)"""
    lam, pe = 0.44, 66.8
    ladder = default_ladder()
    half = ladder[0].coarsened()
    lowest, lower, finer, reference = (_direct(g, lam, pe)[0]
                                       for g in (half.coarsened(), half, ladder[0], ladder[1]))
    error, step = abs(finer - reference), abs(finer - lower)
    assert abs(lower - lowest) > 8 * step  # shrinking faster than an order the march has
    assert THREE_GRID_FACTOR * step < error  # the case is what it was measured to be
    assert error_estimate(finer, lower, lowest) >= error


def test_contour_of_a_refined_map_runs_on_the_grid_its_bracket_needed(maps):
    """The root find of a bracket with a refined end runs on the finest grid of its two
    ends: its point meets the level on that grid, not on the map's."""
    _, refined = maps
    contour = segjax.intensity_contour(refined, 0.5)
    assert contour.x.size == PE.size and np.all(contour.converged)
    for x, y, value in zip(contour.x, contour.y, contour.intensity, strict=True):
        j = int(np.argmin(np.abs(PE - y)))
        i = int(np.searchsorted(LAM, x)) - 1
        rung = max(refined.level[j, i], refined.level[j, i + 1])
        grid = BASE if rung == 0 else LADDER[rung - 1]
        direct = float(segjax.intensity(x, y, grid=grid, warn=False))
        np.testing.assert_allclose(value, direct, atol=1e-12)
        assert abs(direct - 0.5) <= 1e-5
    # at Pe = 300 the bracket's upper end was refined
    assert refined.level[1].max() >= 1


def test_contour_points_on_the_ladder_carry_the_maps_estimate(maps):
    """A contour point solved on rung k gets the map's estimate from direct solves on the two
    grids below it, and ``resolved`` by the map's rule; points on the map's grid keep their
    status and no estimate."""
    plain, refined = maps
    contour = segjax.intensity_contour(refined, 0.5)
    half = LADDER[0].coarsened()
    below = [half.coarsened(), half, *LADDER]  # index k + 1: rung k
    checked = 0
    for x, y, value, error, resolved in zip(contour.x, contour.y, contour.intensity,
                                            contour.error, contour.resolved, strict=True):
        j = int(np.argmin(np.abs(PE - y)))
        i = int(np.searchsorted(LAM, x)) - 1
        rung = max(refined.level[j, i], refined.level[j, i + 1])
        if rung == 0:
            assert np.isnan(error)
            continue
        lower = float(segjax.intensity(x, y, grid=below[rung], warn=False))
        lowest = float(segjax.intensity(x, y, grid=below[rung - 1], warn=False))
        expected = float(error_estimate(np.array(value), np.array(lower), np.array(lowest)))
        np.testing.assert_allclose(error, expected, rtol=1e-8, atol=1e-12)
        _, status = segjax.intensity(x, y, grid=below[rung + 1], warn=False,
                                     return_status=True)
        assert resolved == (bool(status.resolved) or error <= 1e-3)
        checked += 1
    assert checked >= 1
    assert segjax.intensity_contour(plain, 0.5).error is None


def test_below_the_status_tolerance_every_point_needs_an_estimate(maps):
    """The status was measured to bound the error at 1e-3, not below: at 3e-4 no point is
    kept for its status, each carries an estimate, and ``resolved`` is the estimate's word."""
    plain, _ = maps
    fine = phase_map("lam", LAM, "pe", PE, refine=True, tolerance=3e-4, ladder=LADDER, **MAP)
    assert plain.resolved.any()  # points that 1e-3 would have kept
    assert np.all(fine.level >= 1) and np.all(np.isfinite(fine.error))
    np.testing.assert_array_equal(fine.resolved, fine.error <= 3e-4)


# -- points instead of a map: segjax.refined_intensity ------------------------------------------
def test_refined_intensity_is_the_refined_map_at_its_points(maps):
    """The same rule on points: at the map's (Λ, Pe), in the map's shape, the same values,
    estimates, grids and verdicts."""
    _, refined = maps
    r = segjax.refined_intensity(LAM[None, :], PE[:, None], grid=BASE, ladder=LADDER,
                                 chunk_size=16)
    assert r.intensity.shape == refined.intensity.shape
    np.testing.assert_array_equal(r.level, refined.level)
    np.testing.assert_allclose(r.intensity, refined.intensity, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.error, refined.error, rtol=1e-9, atol=1e-13)
    np.testing.assert_array_equal(r.resolved, refined.resolved)
    assert r.grids == (BASE, *LADDER)


def test_refined_intensity_of_the_large_species_is_its_direct_solve():
    """With species="large" each value is the large-species solve on the grid it names."""
    lam, pe = np.array([0.1, 1.0]), np.array([10.0, 300.0])
    r = segjax.refined_intensity(lam, pe, c0=0.3, species="large", grid=BASE, ladder=LADDER,
                                 chunk_size=16)
    assert r.level[0] == 0 and r.level[1] >= 1  # a resolved point and a refined one
    for k in range(2):
        direct = segjax.intensity(lam[k], pe[k], c0=0.3, species="large",
                                  grid=r.grids[r.level[k]], warn=False)
        np.testing.assert_allclose(r.intensity[k], float(direct), rtol=0, atol=1e-12)
    small = segjax.refined_intensity(lam, pe, c0=0.3, grid=BASE, ladder=LADDER, chunk_size=16)
    assert abs(small.intensity[1] - r.intensity[1]) > 1e-2  # the species matters


@pytest.mark.parametrize("options, match", [
    (dict(c0=[0.3, 0.5]), "c0 must be a single number"),
    (dict(tolerance="1e-3"), "tolerance must be a single number"),
    (dict(tolerance=[1e-3]), "tolerance must be a single number"),
    (dict(derivative_tolerance="0.02"), "derivative_tolerance must be a single number"),
    (dict(ladder=LADDER[0]), "ladder must be a sequence of segjax.Grid"),
    (dict(ladder=(Grid(num_x=24, num_z=12), Grid(num_x=48, num_z=24))),
     "ladder must reach beyond the first grid"),
    (dict(devices="cpu"), "devices must be a sequence of JAX devices"),
    (dict(lam=None), "lam must be a number or an array"),
    (dict(lam="abc"), "lam must be a number or an array"),
    (dict(lam=[], pe=[]), "lam, pe hold no point"),
    (dict(lam=[1.0, 2.0], pe=[1.0, 2.0, 3.0]), "lam, pe must broadcast"),
    (dict(progress="no"), "progress must be True or False"),
    (dict(c0=1.5), "c0"),
    (dict(pe=-1.0), "pe"),
    (dict(tolerance=0.0), "tolerance"),
    (dict(species="medium"), "species"),
    (dict(derivatives="yes"), "derivatives must be True or False"),
    (dict(ladder=(Grid(num_x=96, num_z=48), Grid(num_x=128, num_z=96))), "doubled"),
])
def test_bad_refined_intensity_inputs_name_the_parameter(options, match):
    arguments = dict(lam=1.0, pe=300.0, grid=BASE, ladder=LADDER) | options
    with pytest.raises(ValueError, match=match):
        segjax.refined_intensity(**arguments)


def test_the_climb_starts_above_the_first_grid():
    """With a first grid finer than the ladder's first rungs (``--stiff --refine``) the climb
    starts on the first rung that does more work; the rungs below only serve its estimate. (It
    once started on the coarsest rung and returned a value coarser than the first grid's.)"""
    first = Grid(num_x=96, num_z=48)
    ladder = (Grid(num_x=48, num_z=24), Grid(num_x=96, num_z=48), Grid(num_x=192, num_z=96))
    lam, pe = np.array([1.0, 0.1, 3.0]), np.array([300.0, 10.0, 50.0])
    loose = dict(grid=first, ladder=ladder, tolerance=5e-2)  # the coarse rungs would do
    r = segjax.refined_intensity(lam, pe, chunk_size=16, **loose)
    assert set(r.level.tolist()) <= {0, 3} and 3 in r.level
    for k in np.nonzero(r.level == 3)[0]:
        direct = segjax.intensity(lam[k], pe[k], grid=ladder[2], warn=False)
        np.testing.assert_allclose(r.intensity[k], float(direct), rtol=0, atol=1e-12)
    d = segjax.refined_deposit(lam, pe, deposit_tolerance=5e-2, **loose)
    assert set(d.level.tolist()) <= {0, 3} and 3 in d.level
    t = segjax.refined_intensity(lam, pe, derivative_tolerance=0.5, **loose)
    assert set(t.level.tolist()) <= {0, 3} and 3 in t.level


def test_refined_intensity_refuses_traced_inputs_with_a_message():
    import jax

    with pytest.raises(ValueError, match="must be concrete.*segjax.intensity"):
        jax.jit(lambda lam: segjax.refined_intensity(lam, 300.0, grid=BASE,
                                                     ladder=LADDER).intensity)(1.0)


@pytest.mark.parametrize("species", ["small", "large"])
def test_refined_derivatives_are_central_differences_on_each_points_grid(species):
    """∂I_d/∂Λ and ∂I_d/∂Pe of each refined value, at a point the first grid resolves and at
    one refined twice, against central differences of I_d on the grid that gave it."""
    lam, pe = np.array([0.1, 1.0]), np.array([10.0, 300.0])
    r = segjax.refined_intensity(lam, pe, species=species, grid=BASE, ladder=LADDER,
                                 chunk_size=16, derivatives=True)
    assert r.level[0] == 0 and r.level[1] == 2
    for k in range(2):
        grid = r.grids[r.level[k]]

        def value(a, b, grid=grid):
            return float(segjax.intensity(a, b, species=species, grid=grid, warn=False))

        h_lam, h_pe = 1e-4 * lam[k], 1e-4 * pe[k]
        d_lam = (value(lam[k] + h_lam, pe[k]) - value(lam[k] - h_lam, pe[k])) / (2 * h_lam)
        d_pe = (value(lam[k], pe[k] + h_pe) - value(lam[k], pe[k] - h_pe)) / (2 * h_pe)
        np.testing.assert_allclose(r.d_lam[k], d_lam, rtol=1e-5)
        np.testing.assert_allclose(r.d_pe[k], d_pe, rtol=1e-4, atol=1e-9)
    assert segjax.refined_intensity(lam, pe, grid=BASE, ladder=LADDER).d_pe is None


@pytest.mark.slow
def test_refined_derivative_in_pe_is_the_converged_one_at_1_300():
    """At (1, 300) the default grid's ∂I_d/∂Pe is lost (≈ 1e-31: its numerical diffusion
    replaces 1/Pe). The grid that the I_d tolerance chooses (512 × 64) gives 3.75e-5, 4.6 %
    from the converged 3.58e-5; with ``derivative_tolerance=0.02`` the derivative climbs until
    within 2 %."""
    r = segjax.refined_intensity(1.0, 300.0, derivatives=True)
    assert r.level >= 1
    np.testing.assert_allclose(float(r.d_pe), 3.58e-5, rtol=0.06)
    tight = segjax.refined_intensity(1.0, 300.0, derivative_tolerance=0.02)
    assert tight.level > r.level
    np.testing.assert_allclose(float(tight.d_pe), 3.58e-5, rtol=0.02)
    import jax

    _, plain = jax.jvp(lambda p: segjax.intensity(1.0, p, warn=False), (300.0,), (1.0,))
    assert abs(float(plain)) < 1e-20  # the default grid's


# -- derivatives refined to a tolerance ------------------------------------------------------
DERIVATIVE_POINTS = (np.array([0.1, 1.0, 3.0, 1.0]), np.array([10.0, 30.0, 50.0, 300.0]))


@pytest.fixture(scope="module")
def tight_derivatives():
    lam, pe = DERIVATIVE_POINTS
    plain = segjax.refined_intensity(lam, pe, grid=BASE, ladder=LADDER, chunk_size=16,
                                     derivatives=True)
    tight = segjax.refined_intensity(lam, pe, grid=BASE, ladder=LADDER, chunk_size=16,
                                     derivative_tolerance=0.02)
    return plain, tight


def test_derivative_estimates_are_those_of_the_rungs(tight_derivatives):
    """Each point with a derivative estimate sits on a rung at least as fine as its I_d
    needed; its I_d, status and derivatives are that rung's own forward-mode solve, and its
    three estimates (I_d, ∂/∂Λ, ∂/∂Pe) are ``error_estimate`` on that rung and the two below
    (for the first rung: its half and quarter grids): value and estimates from one rung."""
    from segjax._climb import estimate_grids
    from segjax._refined_derivatives import derivative_accepted, derivatives_on

    plain, tight = tight_derivatives
    lam, pe = DERIVATIVE_POINTS
    assert np.all(tight.level >= plain.level)
    estimated = np.isfinite(tight.d_pe_error)
    assert estimated.any() and np.array_equal(estimated, np.isfinite(tight.d_lam_error))
    chain = estimate_grids(LADDER)  # rung k at k + 1
    for j in np.nonzero(estimated)[0]:
        k = int(tight.level[j])
        solves = [derivatives_on(g, lam[j:j + 1], pe[j:j + 1], 0.5) if g is not None else None
                  for g in chain[k - 1:k + 2]]
        finer, lower, lowest = solves[2], solves[1], solves[0]
        assert tight.intensity[j] == pytest.approx(float(finer[0][0]), abs=1e-13)
        assert tight.d_pe[j] == pytest.approx(float(finer[3][0]), rel=1e-10, abs=1e-16)
        for index, error in ((0, tight.error[j]), (2, tight.d_lam_error[j]),
                             (3, tight.d_pe_error[j])):
            expected = error_estimate(finer[index], lower[index],
                                      None if lowest is None else lowest[index])[0]
            assert error == pytest.approx(float(expected), rel=1e-8, abs=1e-18)
        ok = (derivative_accepted(tight.d_lam_error[j], tight.d_lam[j], lam[j], 0.02)
              & derivative_accepted(tight.d_pe_error[j], tight.d_pe[j], pe[j], 0.02))
        assert bool(tight.resolved[j]) == bool(ok and (tight.error[j] <= 1e-3
                                                       or tight.status.resolved[j]))
    # where no estimate was made the grid's status vouched for the derivatives
    assert np.all(np.asarray(tight.status.resolved)[~estimated])


def test_a_tighter_derivative_tolerance_climbs_and_says_where_it_fails():
    lam, pe = DERIVATIVE_POINTS
    loose = segjax.refined_intensity(lam, pe, grid=BASE, ladder=LADDER, chunk_size=16,
                                     derivative_tolerance=0.02)
    tight = segjax.refined_intensity(lam, pe, grid=BASE, ladder=LADDER, chunk_size=16,
                                     derivative_tolerance=1e-5)
    assert np.all(tight.level >= loose.level) and np.any(tight.level > loose.level)
    assert np.all(np.isfinite(tight.d_pe_error))  # below 2 % the status vouches for nothing
    failed = ~tight.resolved
    assert failed.any() and np.all(tight.level[failed] == len(LADDER))


@pytest.mark.parametrize("value", [0.0, 1.5, -0.1])
def test_a_bad_derivative_tolerance_names_it(value):
    with pytest.raises(ValueError, match="derivative_tolerance"):
        segjax.refined_intensity(1.0, 10.0, grid=BASE, ladder=LADDER,
                                 derivative_tolerance=value)


@pytest.mark.slow  # ≈ 80 s: tangents on four grids of the real ladder
def test_refined_derivatives_reach_the_converged_ones_at_stiff_cases():
    """With derivative_tolerance=0.02 the ∂I_d/∂Pe at (1, 300) and (0.1, 1000) are within 1 %
    of the converged 3.58e-5 and 1.82e-5 (512 × 64, which gives I_d within 1e-3 there, is
    4.6 % and 3.9 % off)."""
    r = segjax.refined_intensity([1.0, 0.1], [300.0, 1000.0], derivative_tolerance=0.02)
    assert np.all(r.resolved) and np.all(np.isfinite(r.d_pe_error))
    np.testing.assert_allclose(r.d_pe, [3.58e-5, 1.82e-5], rtol=0.01)


def test_a_minority_rising_species_gets_derivative_estimates():
    """At c0 = 0.9 the default grid resolves (0.0522, 170) yet its ∂I_d/∂Pe was 4.0 % off
    (status_derivatives.py --c0 0.9): the status no longer stands in for the derivatives'
    estimates there, while at c0 = 0.5, where it was measured within 1.9 %, it still does."""
    point = (0.052233450742668434, 170.1254279852589)
    status = segjax.intensity(*point, c0=0.9, return_status=True, warn=False)[1]
    assert bool(status.resolved)
    for c0, mirrored in ((0.9, False), (0.1, True)):  # the same feed, either equation
        lam = -point[0] if mirrored else point[0]
        vouched = segjax._refined_derivatives.status_vouches_for_derivatives(
            np.array([lam]), c0)
        assert not vouched.any()
    half = segjax.refined_intensity(*point, c0=0.5, derivative_tolerance=0.02)
    assert int(half.level) == 0 and np.isnan(half.d_pe_error)
    # One rung above the first grid (uniform nodes: a few seconds to compile, where the real
    # ladder's first rung, moving nodes on 512 × 64 and two half grids, took ≈ 35 s).
    minority = segjax.refined_intensity(*point, c0=0.9, derivative_tolerance=0.02,
                                        ladder=(Grid(num_x=192, num_z=96),))
    assert np.isfinite(minority.d_pe_error) or int(minority.level) > 0
