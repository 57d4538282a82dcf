"""Sweeps off the table. Phase maps with ``table=True``: the points inside the tabulated
intensity's domain are read off it (and marked so), the others solved exactly as without it;
the map, its contours and the paper's (Λ, Pe) figure are then within 1e-3 of converged I_d
over the whole plane, with one compiled read for maps and root finds of many sizes. The
critical rise velocity with ``grid="table"``: the converged root beyond the band, its
sensitivities those of the table's root, and NaN with a warning where the table ends."""

from pathlib import Path

import numpy as np
import pytest

import segjax
from segjax import plotting
from segjax._table import FEED_DOMAIN, LAM_DOMAIN, PE_DOMAIN, _read

REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
GRID = segjax.Grid(num_x=48, num_z=24)


def _wide_plane():
    """12 × 12 points over Λ ∈ [1e-3, 1e3] × Pe ∈ [0.1, 1e4]: the table's domain and beyond."""
    return np.geomspace(1e-3, 1e3, 12), np.geomspace(0.1, 1e4, 12)


def test_inside_the_domain_off_the_table_outside_solved_as_without_it():
    lam, pe = _wide_plane()
    read = segjax.phase_map("lam", lam, "pe", pe, grid=GRID, progress=False, table=True)
    solved = segjax.phase_map("lam", lam, "pe", pe, grid=GRID, progress=False)
    ll, pp = np.meshgrid(lam, pe)
    inside = ((ll >= LAM_DOMAIN[0]) & (ll <= LAM_DOMAIN[1]) & (pp >= PE_DOMAIN[0])
              & (pp <= PE_DOMAIN[1]))
    assert 0 < inside.sum() < inside.size
    np.testing.assert_array_equal(read.status.tabulated, inside)
    np.testing.assert_allclose(read.intensity[inside],
                               segjax.tabulated_intensity(ll[inside], pp[inside]), rtol=0,
                               atol=1e-15)
    outside = ~inside
    np.testing.assert_array_equal(read.intensity[outside], solved.intensity[outside])
    np.testing.assert_array_equal(read.resolved[outside], solved.resolved[outside])
    for name in ("cell_peclet", "bound_violation", "newton_increment", "deposit_jump"):
        field = getattr(read.status, name)
        assert np.all(np.isnan(field[inside])), name  # nothing was marched there
        np.testing.assert_allclose(field[outside], getattr(solved.status, name)[outside],
                                   rtol=1e-12, atol=0)  # batch shape: last bits may differ
    assert read.resolved[inside].all() and not solved.resolved[inside].all()
    assert not np.any(solved.status.tabulated)


def test_a_feed_outside_the_table_is_solved_everywhere():
    lam, pe = np.geomspace(0.1, 10.0, 4), np.geomspace(1.0, 100.0, 4)
    c0 = FEED_DOMAIN[1] + 0.05
    read = segjax.phase_map("lam", lam, "pe", pe, grid=GRID, c0=c0, progress=False, table=True)
    solved = segjax.phase_map("lam", lam, "pe", pe, grid=GRID, c0=c0, progress=False)
    assert not read.status.tabulated.any()
    np.testing.assert_array_equal(read.intensity, solved.intensity)


def test_the_map_meets_the_converged_references_and_is_resolved_everywhere():
    """Over the 12 × 12 and 40 × 40 planes at c0 = 0.5 (references: ``benchmarks/plane.py``),
    every point is resolved and within 1e-3 of converged I_d; the default grid alone is not."""
    for size in (12, 40):
        reference = np.load(REFERENCE / f"plane_reference_{size}.npz")
        lam, pe = np.unique(reference["lam"]), np.unique(reference["pe"])
        m = segjax.phase_map("lam", lam, "pe", pe, progress=False, table=True)
        ll, pp = np.meshgrid(lam, pe)
        true = _on_grid(reference, ll, pp)
        assert m.resolved.all() and m.valid.all()
        assert np.max(np.abs(m.intensity - true)) <= 1e-3
    plain = segjax.phase_map("lam", lam, "pe", pe, progress=False)
    assert np.mean(np.abs(plain.intensity - true) <= 1e-3) < 0.75


def _on_grid(reference, ll, pp):
    """The reference's I_d at the map's points (its points in any order)."""
    key = {(round(float(a), 12), round(float(b), 12)): v for a, b, v in
           zip(np.ravel(reference["lam"]), np.ravel(reference["pe"]),
               np.ravel(reference["intensity"]), strict=True)}
    return np.array([key[(round(float(a), 12), round(float(b), 12))]
                     for a, b in zip(ll.ravel(), pp.ravel(), strict=True)]).reshape(ll.shape)


def test_contours_on_a_table_map_are_roots_of_the_table_and_of_the_solver_outside():
    lam, pe = _wide_plane()
    m = segjax.phase_map("lam", lam, "pe", pe, grid=GRID, progress=False, table=True)
    contour = segjax.intensity_contour(m, 1.0 / np.e, tolerance=1e-6)
    assert contour.x.size >= 8 and contour.converged.all()
    inside = ((contour.x >= LAM_DOMAIN[0]) & (contour.x <= LAM_DOMAIN[1])
              & (contour.y >= PE_DOMAIN[0]) & (contour.y <= PE_DOMAIN[1]))
    assert inside.any() and (~inside).any()
    table = segjax.tabulated_intensity(contour.x[inside], contour.y[inside])
    assert np.max(np.abs(table - 1.0 / np.e)) <= 1e-6
    assert contour.resolved[inside].all()
    grid = segjax.intensity(contour.x[~inside], contour.y[~inside], grid=GRID, warn=False)
    assert np.max(np.abs(np.asarray(grid) - 1.0 / np.e)) <= 1e-6


def test_reads_of_many_sizes_compile_a_few_programs():
    """Maps and root finds of any size pad the table's read to powers of two from 256: ten
    map sizes up to 256 points compile at most one new program."""
    segjax.phase_map("lam", [1.0, 2.0], "pe", [10.0, 20.0], grid=GRID, progress=False,
                     table=True)
    before = _read._cache_size()
    for n in range(3, 13):
        segjax.phase_map("lam", np.geomspace(0.1, 10.0, n), "pe", np.geomspace(2.0, 500.0, n),
                         grid=GRID, progress=False, table=True)
    assert _read._cache_size() - before <= 0


def test_refinement_below_the_tables_accuracy_is_refused_by_name():
    with pytest.raises(ValueError, match=r"tolerance=0\.0001.*table=False"):
        segjax.phase_map("lam", [1.0, 2.0], "pe", [10.0, 20.0], progress=False, table=True,
                         refine=True, tolerance=1e-4)
    with pytest.raises(ValueError, match="table"):
        segjax.phase_map("lam", [1.0, 2.0], "pe", [10.0, 20.0], progress=False, table="yes")


def test_refined_table_map_climbs_only_the_points_beyond_the_table():
    lam, pe = _wide_plane()
    coarse = segjax.Grid(num_x=24, num_z=12)
    ladder = (GRID, segjax.Grid(num_x=96, num_z=48))
    m = segjax.phase_map("lam", lam[::2], "pe", pe[::2], grid=coarse, progress=False,
                         table=True, refine=True, ladder=ladder)
    assert not np.any(m.level[m.status.tabulated] > 0)
    assert np.any(m.level[~m.status.tabulated] > 0)
    np.testing.assert_array_equal(m.resolved[m.status.tabulated], True)


def test_the_papers_lambda_pe_figure_is_read_off_the_table_without_hatching():
    fig = plotting.figure_lambda_pe(quick=True)
    ax = fig.axes[0]
    assert "off the table" in ax.get_title() and "hatched" not in ax.get_title()
    assert not [c for c in ax.collections if c.get_hatch()]


BEYOND_BAND = segjax.ScalingConstants(C_S=1.0, C_delta=4.1, beta_delta=0.35, C_D=0.02,
                                      beta_D=1.42)


def _converged_intensity(v_r, L, constants):
    """I_d at a 1 mm / 2 mm heap filled at v_r on Grid.stiff() (within 3.1e-4 of converged
    over the 12 × 12 plane)."""
    q = segjax.flow_rate_from_rise_velocity(v_r, L)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, q, L, constants)
    return np.asarray(segjax.intensity(lam, pe, grid=segjax.Grid.stiff(),
                                       warn=False)), np.asarray(pe)


def test_critical_rate_off_the_table_is_the_converged_root_beyond_the_band():
    """With another material's constants (C_S = 1, C_D = 0.02: the crossing at Pe ≈ 340–390)
    the table's v_r* gives converged I_d within 1e-3 of the level; the default grid's v_r*
    misses it by more than 1e-2 (what makes this a test of the table)."""
    level, L = segjax.MIXED_THRESHOLD, np.array([0.5, 2.0])
    table = segjax.critical_rise_velocity(1e-3, 2e-3, L, constants=BEYOND_BAND, grid="table")
    assert table.converged.all() and table.resolved.all()
    solved = segjax.critical_rise_velocity(1e-3, 2e-3, L, constants=BEYOND_BAND)
    at_table, pe = _converged_intensity(table.value, L, BEYOND_BAND)
    at_grid, _ = _converged_intensity(solved.value, L, BEYOND_BAND)
    assert np.all(pe > 200)
    assert np.max(np.abs(at_table - level)) <= 1e-3
    assert np.min(np.abs(at_grid - level)) > 1e-2


def test_critical_rate_sensitivity_off_the_table_matches_central_differences():
    """d ln v_r*/d ln C_D by the implicit-function theorem through the table, against central
    differences of the table's own root."""
    cov = np.diag([0.0, 0.0, 0.0, 0.01, 0.0])
    rate = segjax.critical_rise_velocity(1e-3, 2e-3, 1.0, constants=BEYOND_BAND, grid="table",
                                         covariance=cov, covariance_space="log")
    step = 1e-4

    def root(factor):
        constants = BEYOND_BAND._replace(C_D=BEYOND_BAND.C_D * factor)
        value = segjax.critical_rise_velocity(1e-3, 2e-3, 1.0, constants=constants,
                                              grid="table", tolerance=1e-13).value
        return np.log(float(value))

    numeric = (root(np.exp(step)) - root(np.exp(-step))) / (2 * step)
    analytic = float(rate.log_sensitivity[3]) * BEYOND_BAND.C_D  # per ln C_D
    assert analytic == pytest.approx(numeric, rel=1e-4)
    assert float(rate.std) == pytest.approx(0.1 * abs(analytic) * float(rate.value), rel=1e-9)


def test_critical_rate_outside_the_table_is_nan_with_a_warning_naming_it():
    """C_D ten times smaller puts the crossing beyond Pe = 1e3: the table's part of the
    bracket holds no crossing; v_r* is NaN and the warning says where to solve it."""
    constants = BEYOND_BAND._replace(C_D=0.002)
    with pytest.warns(RuntimeWarning, match="inside the table's domain.*segjax.Grid"):
        rate = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, constants=constants,
                                             grid="table")
    assert np.isnan(rate.value) and not rate.converged
    with pytest.raises(ValueError, match="grid must be a segjax.Grid or 'table'"):
        segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, grid="tables")
