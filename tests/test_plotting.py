"""The paper's figures: axes, labels, and plotted data that re-solve to what they claim."""

import math

import numpy as np
import pytest
from matplotlib.collections import QuadMesh

import segjax
from segjax import plotting
from segjax._cli import paper_figures

GRID = plotting.QUICK_GRID
FINE = segjax.Grid()  # tests/test_phase.py uses it with the same chunk: compiled once
LEVEL = 1.0 / math.e


def _curves(ax):
    """The labelled lines of an axes (legend entries), skipping reference lines."""
    return [line for line in ax.get_lines() if not line.get_label().startswith("_")]


def _texts(ax):
    return {text.get_text() for text in ax.texts}


def _intensity(v_r, L, d_s, d_l, grid=GRID):
    """I_d at one control point by another route than the maps': the scalar full-field solve
    (the one Figs. 7 and 9 compile), I_d from its stored deposit."""
    q = segjax.flow_rate_from_rise_velocity(v_r, L, segjax.DEFAULT_HEAP_ANGLE_DEG)
    lam, pe = segjax.dimensionless(d_s, d_l, q, L)
    if grid is not GRID:
        return float(segjax.intensity(lam, pe, grid=grid, warn=False))
    solution = segjax.solve(float(lam), float(pe), grid=grid, return_field=True, warn=False)
    return float(segjax.intensity_of_segregation(solution.deposit, solution.weights))


def test_figure7_field_and_mass_conserving_deposits():
    fig = plotting.figure7(quick=True)
    fields = [c for ax in fig.axes if "z/" in ax.get_ylabel() for c in ax.collections
              if isinstance(c, QuadMesh)]
    assert len(fields) == 2
    for field in fields:
        values = np.asarray(field.get_array())
        assert values.min() >= -1e-10 and values.max() <= 1 + 1e-10
    bottoms = [ax for ax in fig.axes if "x/L" in ax.get_xlabel()]
    assert len(bottoms) == 2
    for ax in bottoms:
        (line,) = _curves(ax)
        x, deposit = line.get_xdata(), line.get_ydata()
        # All small grains fed in are deposited: the mean of the deposit is c0 = 1/2.
        mean = float(np.trapezoid(deposit, x))
        np.testing.assert_allclose(mean, 0.5, atol=2e-3)
        assert "z = -\\delta" in ax.get_ylabel()


def test_figure8_curves_order_and_values():
    # The default grid: at R = 3 and v_r < 0.1 mm/s the quick grid falls back to backward
    # Euler (flagged in the status) and its I_d is too rough to show the trend.
    fig = plotting.figure8(quick=True, grid=FINE)
    (ax,) = fig.axes
    assert "v_r" in ax.get_xlabel() and "mm/s" in ax.get_xlabel()
    assert "I_d" in ax.get_ylabel()
    assert {"mixed", "segregated"} <= _texts(ax)
    curves = _curves(ax)
    assert len(curves) == 4
    values = np.array([line.get_ydata() for line in curves])  # R = 3, 2, 1.5, 4/3
    assert np.all(np.diff(values, axis=1) < 0)  # falls with v_r
    assert np.all(np.diff(values, axis=0) < 0)  # best mixing for the smallest R
    line = curves[1]  # d_s = 1 mm, d_l = 2 mm
    for k in (0, 7):
        v_r = line.get_xdata()[k] / 1e3
        np.testing.assert_allclose(line.get_ydata()[k],
                                   _intensity(v_r, 0.5, 1e-3, 2e-3, grid=FINE), rtol=1e-12)


def test_figure9_contours_and_profiles():
    fig = plotting.figure9(quick=True)
    contours, profiles = fig.axes
    assert "L" in contours.get_ylabel() and "(m)" in contours.get_ylabel()
    assert {"mixed", "segregated"} <= _texts(contours)
    lines = _curves(contours)
    assert len(lines) == 7
    v_r, L = lines[3].get_xdata()[0] / 1e3, lines[3].get_ydata()[0]  # I_d = 1/e
    assert abs(_intensity(v_r, L, 1e-3, 2e-3) - LEVEL) <= 1e-4
    # Each deposit shown lies on its contour: its own I_d is the contour's level.
    levels = (0.75, 0.7, 0.6, LEVEL, 0.2, 0.1, 0.05)
    shown = _curves(profiles)
    assert len(shown) == len(levels)
    for line, level in zip(shown, levels, strict=True):
        value = float(segjax.intensity_from_profile(line.get_xdata(), line.get_ydata()))
        np.testing.assert_allclose(value, level, atol=5e-3)


@pytest.mark.parametrize(
    ("name", "count", "y_word", "level"),
    [("figure10a", 6, "L", LEVEL), ("figure10b", 5, "R", LEVEL), ("figure11", 1, "R", 0.2)],
)
def test_contour_figures_lie_on_their_level(name, count, y_word, level):
    fig = getattr(plotting, name)(quick=True)
    (ax,) = fig.axes
    assert "v_r" in ax.get_xlabel() and y_word in ax.get_ylabel()
    assert {"mixed", "segregated"} <= _texts(ax)
    lines = _curves(ax)
    assert len(lines) == count and all(line.get_xdata().size >= 2 for line in lines)
    line = lines[0]
    v_r, y = line.get_xdata()[-1] / 1e3, line.get_ydata()[-1]
    if name == "figure10a":
        value = _intensity(v_r, y, 1e-3, 1.3e-3)  # first mixture (1, 1.3) mm
    else:
        value = _intensity(v_r, 0.3 if name == "figure10b" else 1.0, 1e-3, 1e-3 * y)
    assert abs(value - level) <= 1e-4


@pytest.mark.parametrize("table", [True, False])
def test_lambda_pe_map_shows_the_map(table):
    """The contour I_d = 1/e is a root of what gave the map: the tabulated intensity
    (default) or the figure's grid (``table=False``)."""
    fig = plotting.figure_lambda_pe(quick=True, table=table)
    ax = fig.axes[0]
    assert "Lambda" in ax.get_xlabel() and "Pe" in ax.get_ylabel()
    assert {"mixed", "segregated"} <= _texts(ax)
    (mesh,) = [c for c in ax.collections if isinstance(c, QuadMesh)]
    values = np.asarray(mesh.get_array()).reshape(12, 12)  # rows: Pe, columns: Λ
    assert np.all(np.diff(values, axis=1) > -1e-12)  # I_d grows with Λ at fixed Pe
    contour = _curves(ax)[0]
    lam, pe = contour.get_xdata()[0], contour.get_ydata()[0]
    if table:
        value = float(segjax.tabulated_intensity(float(lam), float(pe)))
    else:
        solution = segjax.solve(float(lam), float(pe), grid=GRID, return_field=True,
                                warn=False)
        value = float(segjax.intensity_of_segregation(solution.deposit, solution.weights))
    assert abs(value - LEVEL) <= 1e-4


@pytest.mark.slow  # 8 s; `paper` refusing a used folder is checked by tests/test_cli.py
def test_write_paper_figures_refuses_to_overwrite(tmp_path, monkeypatch):
    paths = paper_figures.write_paper_figures(tmp_path, quick=True, progress=False)
    assert [p.name for p in paths] == [f"{n}.png" for n in paper_figures.FIGURE_NAMES]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = paths[1].stat().st_mtime_ns
    with pytest.raises(FileExistsError, match="overwrite"):
        paper_figures.write_paper_figures(tmp_path, quick=True, progress=False)
    assert paths[1].stat().st_mtime_ns == before
    monkeypatch.setattr(paper_figures, "FIGURE_NAMES", ("figure8",))
    (again,) = paper_figures.write_paper_figures(tmp_path, quick=True, overwrite=True,
                                                 progress=False)
    assert again == paths[1] and again.stat().st_mtime_ns > before


def test_bad_resolution_names_the_parameter():
    with pytest.raises(ValueError, match="resolution"):
        plotting.figure8(resolution=2)


def test_cell_edges_put_each_value_in_the_middle_of_its_cell():
    """Log axis: each value the geometric middle of its edges, cells of one log width where the
    values are log-spaced, every edge positive; linear axis: arithmetic middles, the outer cells
    as wide as their neighbours."""
    from segjax.plotting import cell_edges

    values = np.geomspace(1.0, 30.0, 4)
    edges = cell_edges(values, log=True)
    np.testing.assert_allclose(np.sqrt(edges[1:] * edges[:-1]), values, rtol=1e-12)
    np.testing.assert_allclose(np.diff(np.log(edges)), np.log(30.0) / 3, rtol=1e-12)
    assert edges[0] > 0
    uneven = np.array([0.3, 0.5, 1.0])
    np.testing.assert_allclose(cell_edges(uneven), [0.2, 0.4, 0.75, 1.25], rtol=1e-12)


@pytest.mark.parametrize("values, log, match", [
    ([1.0], False, "at least two"), ([2.0, 1.0], False, "increasing"),
    ([[1.0, 2.0]], False, "at least two"), ([0.0, 1.0], True, "positive"),
])
def test_cell_edges_refuse_what_is_not_an_axis(values, log, match):
    from segjax.plotting import cell_edges

    with pytest.raises(ValueError, match=match):
        cell_edges(np.array(values), log=log)


def test_fields_on_moving_nodes_are_drawn_on_each_stations_nodes():
    """Where the nodes move with the layer (``Grid(z_grading="interface")``, as in
    ``Grid.stiff()``) the field's mesh is each station's own nodes; on uniform nodes one set
    for every station. The live explorer's figure draws either (it failed with a TypeError
    from pcolormesh on moving nodes)."""
    from segjax._drawing import field_mesh

    moving = segjax.Grid(num_x=48, num_z=24, z_grading="interface")
    solution = segjax.solve(3.0, 300.0, grid=moving, return_field=True, warn=False)
    x, z, c = field_mesh(solution)
    assert x.shape == z.shape == c.shape == (49, 25)
    np.testing.assert_array_equal(z, np.asarray(solution.z))
    np.testing.assert_array_equal(x[:, 7], np.asarray(solution.x))
    assert np.ptp(z[:, 12]) > 0.05  # the nodes did move
    uniform = segjax.solve(3.0, 300.0, grid=GRID, return_field=True, warn=False)
    x, z, c = field_mesh(uniform)
    np.testing.assert_array_equal(z[30], np.asarray(uniform.z))
    np.testing.assert_array_equal(c, np.asarray(uniform.field))
    figure = plotting.explore(lam=3.0, pe=300.0, grid=moving).figure()
    meshes = [a for a in figure.axes[0].collections if isinstance(a, QuadMesh)]
    assert len(meshes) == 1 and meshes[0].get_coordinates().shape == (49, 25, 2)
