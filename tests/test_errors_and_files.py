"""Nothing silently wrong, nothing lost: one group of tests per way a run can mislead or lose.

1. a grid too coarse to mean anything is refused, or flagged, never a confident answer;
2. an unknown key in any table of any input file is an error naming it;
3. the path checked and reported is the path written (suffix included), before any work;
4. sizes are bounded by the machine's memory (refused with the estimate); Ctrl-C is prompt;
5. every write is atomic, and a multi-file output is complete or marked incomplete.

Plus the smaller holes: strict numbers, exit codes, names that escape their folder.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import jax
import numpy as np
import pytest

import segjax
from segjax import _atomic, plotting
from segjax.cli import main

SMALL = ["--num-x", "48", "--num-z", "24"]
ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err):
    lines = err.strip().splitlines()
    assert lines and lines[-1].startswith("segjax: error: "), err
    return lines[-1]


# -- 1. coarse grids ---------------------------------------------------------------------------
@pytest.mark.parametrize("num_x", [1, 2, 3])
def test_grid_without_scheme_steps_is_refused(num_x):
    """One x step gave I_d = 0 "resolved" at every condition; now the grid is refused."""
    with pytest.raises(ValueError, match=r"num_x must be an integer >= 4.*start-up"):
        segjax.Grid(num_x=num_x)


def test_cli_coarse_grid_is_a_bad_value(capsys):
    code, out, err = run(capsys, "solve", "--lam", 0.8, "--pe", 19, "--num-x", 1)
    assert code == 1 and out == "" and "num_x" in error_line(err)


def test_grid_without_half_grid_warns_and_refuses_richardson():
    """The half grid of 4 × 48 has 2 steps, all start-up: no estimate exists, and it says so
    (the old half grid was clamped to the grid itself: estimate 0, silence)."""
    grid = segjax.Grid(num_x=4, num_z=48)
    with pytest.warns(UserWarning, match="too coarse"):
        segjax.solve(0.8, 19.0, grid=grid)
    with pytest.raises(ValueError, match="half grid"):
        segjax.intensity(0.8, 19.0, grid=grid, richardson=True)


# -- 2. unknown keys ---------------------------------------------------------------------------
def test_constants_json_with_a_typo_is_refused(capsys, tmp_path):
    """"C_s" next to "C_S" was dropped and the paper's value used."""
    spec = tmp_path / "constants.json"
    spec.write_text(json.dumps({"C_S": 0.3, "C_s": 0.2}))
    code, out, err = run(capsys, "solve", "--d-s", 1, "--d-l", 2, "--v-r", 1, "--L", 0.5,
                         *SMALL, "--constants", spec)
    assert code == 1 and "'C_s'" in error_line(err) and "C_S" in error_line(err)


def test_constants_json_duplicate_key_is_refused(capsys, tmp_path):
    spec = tmp_path / "constants.json"
    spec.write_text('{"C_S": 0.3, "C_S": 0.2}')
    code, _, err = run(capsys, "solve", "--d-s", 1, "--d-l", 2, "--v-r", 1, "--L", 0.5,
                       *SMALL, "--constants", spec)
    assert code == 1 and "twice" in error_line(err)


SCENE = """\
[x]
name = "lam"
min = 0.1
max = 1
num = 3
[y]
name = "pe"
min = 1
max = 10
num = 3
"""


@pytest.mark.parametrize("table, line", [
    ("output", 'cvs = "map.csv"'), ("grid", "nx = 12"), ("contour", "level = 0.3"),
    ("x", "nmu = 4"),
])
def test_scene_unknown_key_in_any_table_is_refused(capsys, tmp_path, table, line):
    """`cvs = "map.csv"` exited 0 and wrote nothing."""
    text = SCENE + f"[{table}]\n{line}\n" if table != "x" else SCENE.replace(
        "num = 3\n", f"num = 3\n{line}\n", 1)
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    code, out, err = run(capsys, "phase", scene, "--no-progress")
    key = line.split()[0]
    assert code == 1 and out == "", err
    assert f"'{key}'" in error_line(err) and f"[{table}]" in error_line(err)


def test_scene_num_must_be_a_whole_number(capsys, tmp_path):
    """`num = 3.7` became 3."""
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.replace("num = 3\n", "num = 3.7\n", 1))
    code, _, err = run(capsys, "phase", scene, "--no-progress")
    assert code == 1 and "num" in error_line(err) and "3.7" in error_line(err)


# -- 3. the path written -----------------------------------------------------------------------
def test_png_without_suffix_checks_and_reports_the_file_written(capsys, tmp_path, monkeypatch):
    """`--png noext` checked `noext`, wrote `noext.png` over an existing one, reported `noext`."""
    monkeypatch.chdir(tmp_path)
    Path("noext.png").write_bytes(b"an earlier figure")
    code, _, err = run(capsys, "solve", "--lam", 0.8, "--pe", 19, *SMALL, "--png", "noext")
    assert code == 1 and "noext.png" in error_line(err) and "exists" in error_line(err)
    assert Path("noext.png").read_bytes() == b"an earlier figure"
    Path("noext.png").unlink()
    code, out, err = run(capsys, "solve", "--lam", 0.8, "--pe", 19, *SMALL, "--png", "noext")
    assert code == 0, err
    assert "written to noext.png" in out and not Path("noext").exists()
    assert Path("noext.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("target, words", [
    ("map.pdf", ["--png", "format", ".pdf"]), ("folder/", ["folder"]), ("sub", ["folder"]),
])
def test_png_format_and_folder_are_checked_before_work(capsys, tmp_path, monkeypatch, target,
                                                       words):
    monkeypatch.chdir(tmp_path)
    Path("sub").mkdir()
    calls = []
    monkeypatch.setattr(segjax, "solve", lambda *a, **k: calls.append(a))
    code, _, err = run(capsys, "solve", "--lam", 0.8, "--pe", 19, "--png", target)
    assert code == 1 and calls == []
    assert all(w in error_line(err) for w in words), err


def test_device_file_is_never_replaced(capsys, tmp_path):
    code, _, err = run(capsys, "phase", "--x", "lam:0.1:1:3", "--y", "pe:1:10:3", *SMALL,
                       "--csv", os.devnull, "--overwrite", "--no-progress")
    assert code == 1 and "not a regular file" in error_line(err)
    assert not Path(os.devnull).is_file()


# -- 4. sizes and Ctrl-C -------------------------------------------------------------------------
def test_map_larger_than_memory_is_refused_with_the_estimate(capsys, monkeypatch):
    """A map that does not fit was accepted and grew until the machine swapped."""
    monkeypatch.setenv("SEGJAX_MEMORY_LIMIT", "1e6")
    code, out, err = run(capsys, "phase", "--x", "lam:0.1:1:100", "--y", "pe:1:10:100",
                         *SMALL, "--no-progress")
    assert code == 1 and out == ""
    assert "10,000 points" in error_line(err) and "GB" in error_line(err)


def test_library_refuses_a_field_larger_than_memory():
    grid = segjax.Grid(num_x=10**9, num_z=48)  # 10⁹ × 49 doubles: 0.4 TB of field
    with pytest.raises(ValueError, match="needs about .* GB"):
        segjax.solve(0.8, 19.0, grid=grid, return_field=True)
    with pytest.raises(ValueError, match="needs about"):
        segjax.phase_map("lam", np.linspace(0.1, 1, 10**5), "pe", np.linspace(1, 10, 10**5),
                         grid=segjax.Grid(num_x=48, num_z=24), progress=False)


def test_ctrl_c_stops_a_long_solve_promptly():
    """Ctrl-C during a long compilation or compiled march: exit 130 within seconds (it took
    ~11 s to leave while the computation ran on, or until a compilation finished)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SEGJAX_CPU_DEFAULTS": "0"}
    process = subprocess.Popen(
        [sys.executable, "-m", "segjax", "solve", "--lam", "0.8", "--pe", "19", "--num-x",
         "3000000", "--no-safeguard"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        # A shell's background job ignores SIGINT; the command must see it as a terminal would.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(8.0)  # importing, compiling or marching (the march alone takes about a minute)
    assert process.poll() is None, "the solve finished before Ctrl-C: make it longer"
    start = time.perf_counter()
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=30)
    finally:
        process.kill()
    waited = time.perf_counter() - start
    assert process.returncode == 130, err
    assert waited < 3.0, f"Ctrl-C took {waited:.1f} s"
    assert b"interrupted" in err


# -- 5. atomic writes --------------------------------------------------------------------------
def _failing_savefig(self, target, *args, **kwargs):
    Path(target).write_bytes(b"half a PNG")
    raise OSError(28, "No space left on device")


def test_failed_overwrite_keeps_the_old_file(capsys, tmp_path, monkeypatch):
    """A failing --overwrite write truncated the old PNG to garbage."""
    import matplotlib.figure

    old = tmp_path / "field.png"
    old.write_bytes(b"the old figure")
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", _failing_savefig)
    code, _, err = run(capsys, "solve", "--lam", 0.8, "--pe", 19, *SMALL, "--png", old,
                       "--overwrite")
    assert code == 1 and "No space left" in error_line(err)
    assert old.read_bytes() == b"the old figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["field.png"]  # no temporary left


def test_phase_writes_both_outputs_or_neither(capsys, tmp_path, monkeypatch):
    """`phase` wrote the CSV, then failed on the PNG."""
    import matplotlib.figure

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", _failing_savefig)
    code, _, err = run(capsys, "phase", "--x", "lam:0.1:1:3", "--y", "pe:1:10:3", *SMALL,
                       "--csv", tmp_path / "map.csv", "--png", tmp_path / "map.png",
                       "--no-progress")
    assert code == 1 and list(tmp_path.iterdir()) == []


def test_group_interrupted_between_renames_is_marked_and_reported(tmp_path, monkeypatch):
    first, second = tmp_path / "report.json", tmp_path / "report.png"
    renames = []
    real = _atomic._rename

    def rename_then_die(temporary, final, overwrite):
        if renames:
            raise KeyboardInterrupt
        renames.append(final)
        real(temporary, final, overwrite)

    monkeypatch.setattr(_atomic, "_rename", rename_then_die)
    with pytest.raises(KeyboardInterrupt), _atomic.Staged() as stage:
        stage.path(first).write_text("{}")
        stage.path(second).write_bytes(b"png")
        stage.commit()
    monkeypatch.setattr(_atomic, "_rename", real)
    assert _atomic.marker_of(first).exists() and not second.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json",
                                                          "report.json.incomplete"]
    with pytest.raises(FileExistsError, match="interrupted"):
        _atomic.check_free([first, second], overwrite=False)


def test_interrupted_paper_run_is_marked_and_the_next_run_says_so(capsys, tmp_path,
                                                                   monkeypatch):
    """An interrupted `segjax paper` left figures without a report and looked finished."""
    import segjax._cli.paper_figures

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(segjax._cli.paper_figures, "write_paper_figures", interrupted)
    out = tmp_path / "run"
    code, _, err = run(capsys, "paper", "--quick", "--no-progress", "--out", out)
    assert code == 130 and "interrupted" in err
    assert (out / "run.incomplete").exists() and (out / "cases.csv").exists()
    code, _, err = run(capsys, "paper", "--quick", "--no-progress", "--out", out)
    assert "holds an interrupted earlier run" in err and f"{out}-2" in err


# -- smaller holes ----------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["solve", "--lam", "0.8", "--pe", "0.1_4"], ["solve", "--lam", "0.8", "--pe", "inf"],
    ["solve", "--lam", "0.8", "--pe", "19", "--num-x", "3.7"],
    ["solve", "--lam", "0.8", "--pe", "19", "--dtype", "float16"],
    ["solve", "--d-s", "abc", "--d-l", "2", "--v-r", "1", "--L", "1"],
])
def test_a_bad_value_is_exit_code_1(capsys, argv):
    """`0.1_4` was read as 0.14; a bad value gave 2 or 1 depending on where it was checked."""
    code, out, err = run(capsys, *argv)
    assert code == 1 and out == "", err
    error_line(err)


def test_malformed_command_line_is_exit_code_2(capsys):
    code, _, err = run(capsys, "solve", "--no-such-option")
    assert code == 2 and "unrecognized" in error_line(err)


@pytest.mark.parametrize("name", ["../x", "sub/x", ".hidden", ""])
def test_fit_report_name_cannot_leave_out(capsys, tmp_path, name):
    code, _, err = run(capsys, "fit", ROOT / "fits" / "data" / "paper", "--out", tmp_path,
                       "--name", name)
    assert code == 1 and "--name" in error_line(err)


def test_fit_report_is_not_written_into_the_data_folder(capsys, tmp_path):
    """A report in the data folder made the folder unloadable."""
    import shutil

    shutil.copytree(ROOT / "fits" / "data" / "paper", tmp_path / "data")
    code, _, err = run(capsys, "fit", tmp_path / "data", "--out", tmp_path / "data" / "fit",
                       "--max-steps", 1)
    assert code == 1 and "inside the data folder" in error_line(err)
    assert sorted(p.name for p in (tmp_path / "data").iterdir()) == [
        "fig4_percolation_length.json"]


def test_a_fit_report_among_data_is_skipped_with_a_warning(tmp_path):
    import shutil

    shutil.copytree(ROOT / "fits" / "data" / "paper", tmp_path / "data")
    report = ROOT / "fits" / "reports" / "all_data" / "fit_report.json"
    shutil.copy(report, tmp_path / "data" / "fit_report.json")
    with pytest.warns(UserWarning, match="fit or posterior report"):
        sets = segjax.load_observations(tmp_path / "data")
    assert [s.name for s in sets] == ["fig4_percolation_length"]


def test_critical_rise_velocity_of_equal_sizes_is_an_error():
    """R = 1 returned NaN without a word."""
    with pytest.raises(ValueError, match="R = d_l/d_s = 1"):
        segjax.critical_rise_velocity(1e-3, 1e-3, 0.5)


def test_float64_grid_without_x64_says_it_computes_in_float32():
    grid = segjax.Grid(num_x=40, num_z=20)
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.warns(UserWarning, match="computes in float32"):
            segjax.intensity(0.8, 19.0, grid=grid, warn=False)
    finally:
        jax.config.update("jax_enable_x64", True)


def test_readme_documents_errors_and_files():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Errors and files", 1)[1].split("\n## ", 1)[0]
    for words in ("atomic", "interrupted", ".incomplete", "exit code", "memory"):
        assert words in section, words


def test_scene_example_in_help_still_loads(tmp_path):
    from segjax._cli.main import build_parser
    from segjax._cli.phase import _SCENE_EXAMPLE, _settings

    scene = tmp_path / "scene.toml"
    scene.write_text(textwrap.dedent(_SCENE_EXAMPLE))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        settings = _settings(build_parser().parse_args(["phase", str(scene)]))
    assert settings["csv"] == "fig9.csv"


def test_physical_condition_out_of_floating_point_names_the_condition(capsys):
    """It said 'pe must be finite; got nan' to a user who gave diameters, v_r and L."""
    code, _, err = run(capsys, "solve", "--d-s", 1, "--d-l", 2, "--v-r", 1, "--L", "1e300",
                       *SMALL)
    assert code == 1 and "d_s = 0.001 m" in error_line(err) and "scaling laws" in err


@pytest.mark.parametrize("argv, words", [
    (["phase", "{binary}"], ["not a UTF-8 text file"]),
    (["bench", "--quick", "--batch", "1000000000000"], ["needs about", "GB"]),
    (["solve", "--d-s", 1, "--d-l", 2, "--v-r", 1, "--L", 1, "--constants", "{folder}"],
     ["is a folder"]),
])
def test_more_hostile_inputs_are_one_line_errors(capsys, tmp_path, argv, words):
    (tmp_path / "scene.toml").write_bytes(b"\xff\xfe\x00 binary")
    argv = [str(a).format(binary=tmp_path / "scene.toml", folder=tmp_path) for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 1 and out == ""
    assert all(w in error_line(err) for w in words), err


def test_a_negative_number_in_scientific_notation_is_a_value(capsys):
    """`--lam -1e-2` (the large-particle equation) was taken for an option: exit 2."""
    code, out, err = run(capsys, "solve", "--lam", "-1e-2", "--pe", "20", *SMALL, "--json")
    assert code == 0, err
    assert json.loads(out)["lam"] == -0.01


@pytest.mark.parametrize("argv, option", [
    (["--refine", "--tolerance", "0"], "--tolerance"),
    (["--c0", "1"], "--c0"),
    (["--num-x", "3"], "--num-x"),
])
def test_a_library_error_about_an_option_names_the_option(capsys, argv, option):
    """'tolerance must be in (0, 1)' did not say which option; now '--tolerance: …'."""
    code, out, err = run(capsys, "solve", "--lam", "0.5", "--pe", "20", *argv)
    assert code == 1 and out == ""
    assert error_line(err).startswith(f"segjax: error: {option}: "), err


def test_a_value_accepted_by_its_status_above_the_estimate_says_so():
    """The grid row said 'within the tolerance' whenever the value was accepted, also where
    the status of its grid accepted it with an estimate above the tolerance."""
    from segjax._cli.solve import _grid_verdict

    r = {"resolved": True, "grid": {"num_x": 512, "num_z": 64},
         "refinement": {"tolerance": 1e-3, "first_grid": "96 x 48", "error_estimate": 2.7e-3,
                        "resolved_by": "status"}}
    verdict = _grid_verdict(r)
    assert "accepted by the status" in verdict and "2.7e-03" in verdict
    assert ": within" not in verdict and "above the tolerance 0.001" in verdict
    r["refinement"].update(error_estimate=4e-4, resolved_by="estimate")
    assert "4.0e-04: within the tolerance 0.001" in _grid_verdict(r)


def test_out_of_range_input_under_jit_is_nan_and_unresolved():
    """Traced inputs cannot be checked on the host: c0 = 1.5 gave I_d = −1.44 under jit, and
    Pe < 0 a plausible value near Pe = ∞. Now NaN, with an unconverged, unresolved status;
    valid points of the same batch keep their values."""
    grid = segjax.Grid(num_x=48, num_z=24)
    solve = jax.jit(lambda lam, pe, c0: segjax.intensity(lam, pe, c0=c0, grid=grid, warn=False,
                                                         return_status=True))
    lam = np.array([0.83, 0.83, 0.83, 0.83, np.nan])
    pe = np.array([19.4, 19.4, -19.4, 19.4, 19.4])
    c0 = np.array([0.5, 1.5, 0.5, 0.0, 0.5])
    value, status = solve(lam, pe, c0)
    value, resolved = np.asarray(value), np.asarray(status.resolved)
    assert np.all(np.isnan(value[1:])) and not resolved[1:].any()
    assert not np.asarray(status.converged)[1:].any()
    np.testing.assert_allclose(value[0], float(segjax.intensity(0.83, 19.4, grid=grid,
                                                                warn=False)), rtol=0, atol=1e-14)
    deposit = jax.jit(lambda c: segjax.solve(0.83, 19.4, c0=c, grid=grid, warn=False).deposit)
    assert np.all(np.isnan(np.asarray(deposit(1.5))))


@pytest.mark.parametrize("call, match", [
    (lambda: segjax.kinematics(1e-3, 2e-3, 8e-4, segjax.ScalingConstants(C_D=-0.055)),
     r"constants.C_D must be in \(0, inf\)"),
    (lambda: segjax.kinematics(1e-3, 2e-3, 8e-4, segjax.ScalingConstants(beta_D=np.inf)),
     "constants.beta_D must be finite"),
    (lambda: segjax.kinematics(1e-3, 2e-3, 8e-4, {"C_S": 1.0}),
     "constants must be a segjax.ScalingConstants"),
    (lambda: segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, c0=1.5), "c0 must be in"),
    (lambda: segjax.critical_rise_velocity(1e-3, 2e-3, 0.5,
                                           constants=segjax.ScalingConstants(C_S=-0.26)),
     "constants.C_S"),
    (lambda: segjax.fit([], initial={"C_S": 0.3}), "initial must be a segjax.ScalingConstants"),
    (lambda: segjax.intensity(0.5, 20.0, warn="no"), "warn must be True or False"),
    (lambda: segjax.intensity(0.5, 20.0, tolerance=-1.0), "tolerance must be in"),
    (lambda: segjax.solve(0.5, 20.0, return_field="yes"), "return_field must be True or False"),
    (lambda: segjax.intensity_contour("map", 0.5), "phase_map must be a segjax.PhaseMap"),
])
def test_wrong_kinds_of_input_are_named(call, match):
    """Each was a silent wrong answer (a negative D, NaN with 'widen bracket=', a truthy
    'no') or a traceback from inside (a dict's AttributeError)."""
    with pytest.raises(ValueError, match=match):
        call()


def test_feed_parameters_that_a_map_does_not_use_are_named():
    """rho (f, T, W) convert a mass feed; with a v_r axis they were ignored silently, and a
    (lam, pe) map, which refuses every control parameter, took them too."""
    grid = segjax.Grid(num_x=48, num_z=24)
    with pytest.warns(UserWarning, match="rho is used only to convert a mass feed m_dot"):
        segjax.phase_map("v_r", np.array([1e-3, 1e-2]), "L", np.array([0.5, 1.0]), d_s=1e-3,
                         d_l=2e-3, rho=2500.0, grid=grid, progress=False)
    with pytest.raises(ValueError, match=r"takes no control parameters; got \['rho'\]"):
        segjax.phase_map("lam", np.array([0.5, 1.0]), "pe", np.array([10.0, 20.0]),
                         rho=2500.0, grid=grid, progress=False)


@pytest.mark.parametrize("call", [
    lambda: segjax.intensity(np.array([0.5, -0.5]), 20.0, species="large"),
    lambda: segjax.solve(-0.5, 20.0, species="large"),
    lambda: segjax.refined_intensity(-0.5, 20.0, species="large"),
])
def test_large_species_with_a_negative_lambda_is_refused(call):
    """Both flips together solved the small-particle equation: an answer for the other
    species, labelled as asked."""
    with pytest.raises(ValueError, match=r"lam: with species='large' give Λ ≥ 0.*got lam = -0.5"):
        call()


def test_for_tolerance_refuses_a_grid_past_any_run_time():
    """1e-12 returned a 2 880 000 × 1 440 000 grid: a solve that never ends."""
    with pytest.raises(ValueError, match=r"tolerance must be at least 1e-08.*got 1e-12.*"
                                         r"2880000 × 1440000.*richardson=True"):
        segjax.Grid.for_tolerance(1e-12)
    finest = segjax.Grid.for_tolerance(1e-8)
    assert (finest.num_x, finest.num_z) == (28800, 14400)


def test_richardson_warning_estimates_from_the_solves_it_made(monkeypatch):
    """With richardson=True the warning's estimate is 3 |I_h − I_2h| of the two solves the
    extrapolation made; it solved the half grid a third time and compared it with the
    extrapolation, 4 |I_h − I_2h|: an overstatement by 4/3 and a wasted solve."""
    grid = segjax.Grid(num_x=48, num_z=24)
    lam, pe = 3.0, 300.0  # unresolved on this grid
    fine = float(segjax.intensity(lam, pe, grid=grid, warn=False))
    half = float(segjax.intensity(lam, pe, grid=grid.coarsened(), warn=False))
    calls = []
    original = segjax._solve.intensity
    monkeypatch.setattr(segjax._solve, "intensity",
                        lambda *a, **k: calls.append(k) or original(*a, **k))
    with pytest.warns(UserWarning, match="estimated I_d error up to") as record:
        segjax.intensity(lam, pe, grid=grid, richardson=True)
    quoted = float(str(record[0].message).split("error up to ")[1].split(" ")[0])
    assert quoted == pytest.approx(3.0 * abs(fine - half), rel=1e-2)
    assert calls == []  # no further solve for the estimate


# -- 6. every public door checks what comes in ------------------------------------------------
@pytest.mark.parametrize("args, match", [
    (([], []), "x must be a 1-D array of at least 2"),
    (([0.5], [0.5]), "x must be a 1-D array of at least 2"),
    (([0.0, 0.5, 1.0], [1.0, np.nan, 0.0]), "deposit must hold concentrations.*got nan"),
    (([0.0, 0.5, 1.0], [1.5, 0.5, -0.5]), "deposit must hold concentrations.*got 1.5"),
    (([0.0, 0.5, 0.2, 0.8, 1.0], [1, 1, 0, 0, 0]), r"x must increase strictly.*x\[1\] = 0.5"),
    (([0.0, 0.25, 0.5, 0.75, 1.0], [1, 0, 1]), "deposit must be one profile of 5 values"),
    (([0.0, 0.5, 1.0], [1.0, 1.0, 1.0]), "one species only"),
])
def test_a_measured_profile_is_checked(args, match):
    """Each gave NaN, I_d = 2 (values outside [0, 1]), 0.53 (x not increasing) or a
    broadcasting error from inside JAX."""
    with pytest.raises(ValueError, match=match):
        segjax.intensity_from_profile(*args)


@pytest.mark.parametrize("deposit, weights, match", [
    ([1.0, 0.0], [0.0, 0.0], "weights must sum to 1"),
    ([1.0, 0.0], [-1.0, 2.0], "weights must be finite and ≥ 0; got -1"),
    ([1.0, 0.0, 1.0], [0.5, 0.5], "deposit must be one profile of 2 values"),
])
def test_weights_of_a_profile_are_checked(deposit, weights, match):
    with pytest.raises(ValueError, match=match):
        segjax.intensity_of_segregation(deposit, weights)


def test_a_solved_deposit_passes_the_profile_checks_and_traces():
    """The checks accept a solver's own deposit (bounded to ±1e-9) and stay out of a trace."""
    solution = segjax.solve(0.83, 19.4, grid=segjax.Grid(num_x=48, num_z=24), warn=False)
    value = segjax.intensity_of_segregation(solution.deposit, solution.weights)
    assert float(value) == pytest.approx(float(solution.intensity), abs=1e-14)
    traced = jax.jit(segjax.intensity_of_segregation)(solution.deposit, solution.weights)
    assert float(traced) == pytest.approx(float(value), abs=1e-14)


@pytest.fixture(scope="module")
def deposit_set():
    sets = segjax.load_observations(segjax.fitting.shipped_data_dir())
    return next(s for s in sets if s.kind == "deposit")


@pytest.mark.parametrize("change, match", [
    (lambda s: dict(values=np.r_[s.values[:-1], np.nan]), "values must be finite; got nan"),
    (lambda s: dict(sigma=np.zeros_like(s.sigma)), "sigma must be > 0"),
    (lambda s: dict(c0=2.0), r"c0 must be a number in \[1e-150, 1\) \(a smaller feed.s I_d "
                             r"underflows\); got 2.0"),
    (lambda s: dict(conditions={**s.conditions, "q": -1.0}), "conditions need.*q = -1 m²/s"),
    (lambda s: dict(values=np.r_[s.values, 0.5], sigma=np.r_[s.sigma, 0.1]),
     "x needs one entry per value"),
    (lambda s: dict(kind="bogus"), "kind must be one of deposit"),
    (lambda s: dict(conditions={}), "conditions lack 'd_s'"),
    (lambda s: dict(species="mid"), "species must be 'small' or 'large'"),
    (lambda s: dict(x=np.array([]), values=np.array([]), sigma=np.array([])),
     "values must be a 1-D array of at least one number"),
])
def test_an_observation_set_built_in_python_is_checked_before_the_fit(deposit_set, change,
                                                                     match):
    """A set made with ``dataclasses.replace`` skipped the file checks: NaN, σ = 0, c0 = 2 or
    q < 0 ended as 'the misfit is not finite … try another initial guess', a wrong length as
    a JAX broadcasting error, an unknown kind as 'need at least one array to concatenate', no
    conditions as KeyError 'd_s'; species 'mid' was fitted."""
    import dataclasses

    bad = dataclasses.replace(deposit_set, **change(deposit_set))
    with pytest.raises(ValueError, match=f"observation set {deposit_set.name!r}: {match}"):
        segjax.fit([bad], grid=segjax.Grid(num_x=24, num_z=12), max_steps=1, progress=False)


def test_observation_lists_hold_sets_or_paths(deposit_set):
    import dataclasses

    as_lists = dataclasses.replace(deposit_set, x=list(deposit_set.x),
                                   values=list(deposit_set.values),
                                   sigma=list(deposit_set.sigma))
    from segjax.fitting._data import gather_sets

    (checked,) = gather_sets([as_lists])  # plain lists: converted, as a file would give them
    np.testing.assert_array_equal(checked.values, deposit_set.values)
    for observations, match in [(None, "got None"), ([deposit_set, 3], "got 3"),
                                ([], "observations is empty")]:
        with pytest.raises(ValueError, match=match):
            gather_sets(observations)
    with pytest.raises(ValueError, match="load_observations takes paths"):
        segjax.load_observations([])


def test_lambda_and_pe_beyond_what_the_march_conserves_are_refused():
    """|Λ| = 1e30 returned a converged deposit holding twice the fed grains (I_d = 0.35 where
    it is ≈ 0.98); 1e20 and Pe = 1e-30 gave NaN. Concrete values are refused with
    the range, traced ones give NaN and an unconverged status."""
    for lam, pe, match in [(1e30, 19.4, r"lam must be in \[-1e\+12, 1e\+12\]"),
                           (-1e13, 19.4, r"lam must be in \[-1e\+12, 1e\+12\]"),
                           (0.83, 1e-30, r"pe must be in \[1e-12, inf\)")]:
        with pytest.raises(ValueError, match=match):
            segjax.intensity(lam, pe)
    with pytest.raises(ValueError, match=r"lam must be in \[-1e\+06, 1e\+06\].*float32"):
        segjax.intensity(1e7, 19.4, grid=segjax.Grid(dtype="float32"))
    grid = segjax.Grid(num_x=24, num_z=12)
    edge = segjax.solve(1e12, 19.4, grid=grid, warn=False)
    assert float(np.sum(edge.weights * edge.deposit)) == pytest.approx(0.5, abs=1e-11)
    solve = jax.jit(lambda lam: segjax.intensity(lam, 19.4, grid=grid, warn=False,
                                                 return_status=True))
    value, status = solve(np.array([1e12, 1e30]))
    assert np.isfinite(np.asarray(value)[0]) and np.isnan(np.asarray(value)[1])
    assert not bool(np.asarray(status.converged)[1])


@pytest.mark.parametrize("call", [
    lambda: segjax.kinematics(np.ones(3) * 1e-3, 2e-3, np.ones(4) * 8e-4),
    lambda: segjax.dimensionless(1e-3, 2e-3, np.ones(3) * 8e-4, np.ones(4) * 0.5),
    lambda: segjax.flow_rate_from_rise_velocity(np.ones(3), np.ones(2)),
    lambda: segjax.critical_rise_velocity(np.ones(3) * 1e-3, 2e-3, np.ones(2) * 0.5),
])
def test_physical_inputs_that_do_not_broadcast_are_named(call):
    """Each was a broadcasting error from inside JAX or NumPy."""
    with pytest.raises(ValueError, match="must broadcast to one shape; got the shapes"):
        call()


def test_map_axes_increase_and_the_feed_is_one_number():
    """A non-monotone axis was mapped silently (its contour had duplicate points); an array
    c0 was a TypeError from inside the controls. A decreasing axis is an axis."""
    with pytest.raises(ValueError, match=r"v_r values must increase or decrease strictly.*"
                                         r"0.0001 then 0.003"):
        segjax.phase_map("v_r", [1e-2, 1e-4, 3e-3], "L", [0.3, 0.5], d_s=1e-3, d_l=2e-3,
                         progress=False)
    with pytest.raises(ValueError, match="c0 must be a single number"):
        segjax.phase_map("lam", [0.1, 1.0], "pe", [1.0, 10.0], c0=np.array([0.3, 0.5]),
                         progress=False)


@pytest.mark.parametrize("options, match", [
    (dict(newton_tolerance=np.inf), r"newton_tolerance must be None or a number in \(0, 1\)"),
    (dict(bound_tolerance=np.float32(2.0)), r"bound_tolerance must be None or a number in"),
    (dict(num_x=0), r"num_x must be an integer >= 4 \(the 2 backward-Euler"),
    (dict(num_z=0), "num_z must be an integer >= 2; got 0"),
])
def test_grid_options_name_their_valid_range(options, match):
    """newton_tolerance = inf switched the convergence check off (I_d = 0.00058 at (10, 300),
    'converged'); num_x = 0 was 'a positive integer (1, 2, …)' where 4 is the least."""
    with pytest.raises(ValueError, match=match):
        segjax.Grid(**options)


def test_outputs_that_cannot_be_the_named_file_are_refused(capsys, tmp_path):
    """--png /dev/null wrote /dev/null.png (the suffix was added before the device check);
    --csv map.png wrote CSV text into a .png; --out '' gave a pathlib message (paper) or wrote
    into the current folder (fit)."""
    if Path("/dev/null").exists():
        with pytest.raises(ValueError, match="is not a regular file"):
            _atomic.output_path("/dev/null", default_suffix=".png", option="--png")
    # --png .png wrote '.png.png' (Path('.png') has no suffix: a hidden file's name).
    with pytest.raises(ValueError, match=r"'\.png' is a suffix without a file name; give a "
                                         r"name such as 'map\.png'"):
        _atomic.output_path(tmp_path / ".png", formats=(".png",), default_suffix=".png",
                            option="--png")
    assert _atomic.output_path(tmp_path / ".map", formats=(".png",), default_suffix=".png",
                               option="--png").name == ".map.png"
    code, _, err = run(capsys, "phase", "--x", "lam:0.1:1:3", "--y", "pe:1:10:3",
                       "--csv", tmp_path / "map.png", *SMALL)
    assert code == 1 and "the format must be one of .csv" in error_line(err)
    assert not (tmp_path / "map.png").exists()
    for argv in (["paper", "--out", ""], ["fit", str(tmp_path), "--out", ""]):
        code, _, err = run(capsys, *argv)
        assert code == 1 and "--out must name a folder" in error_line(err), argv


@pytest.mark.parametrize("argv, words", [
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "2", "--L", "0.5", "--gap", "10"],
     "--gap convert a mass feed --m-dot into a fill rate; with --v-r they do nothing"),
    (["fit", ROOT / "fits" / "data" / "paper", "--chains", "2"],
     "--chains sets the posterior sampler: add --posterior"),
    (["fit", ROOT / "fits" / "data" / "paper", "--fix", "C_S", "--fix", "C_S=0.3"],
     "--fix C_S is given twice"),
])
def test_options_that_would_do_nothing_or_be_overridden_are_refused(capsys, tmp_path, argv,
                                                                     words):
    """Each was accepted and ignored (or the last --fix won) without a word."""
    if argv[0] == "fit":
        argv = [*argv, "--out", tmp_path / "report", "--max-steps", "1"]
    code, _, err = run(capsys, *argv)
    assert code in (1, 2) and words in error_line(err)


def test_settings_that_were_taken_silently_now_say_so(monkeypatch, tmp_path):
    """A diameter of 1 m (1 given for 1 mm), a cache switch that is no switch and a cache
    folder that is a file were taken without a word; a float32 tolerance was refused as 'not
    a number'."""
    with pytest.warns(UserWarning, match="d_s = 1 m is outside 1e-05–0.1 m: diameters are in"):
        segjax.kinematics(1.0, 2.0, 8e-4)
    monkeypatch.setenv("SEGJAX_COMPILATION_CACHE", "maybe")
    with pytest.warns(UserWarning, match="SEGJAX_COMPILATION_CACHE='maybe' is not one of"):
        assert segjax._cache.cache_enabled_by_environment()
    monkeypatch.setenv("SEGJAX_COMPILATION_CACHE", "1")
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    with pytest.warns(UserWarning, match="cannot be used"):
        assert segjax.enable_compilation_cache(blocker) is None
    assert segjax.Grid.for_tolerance(np.float32(1e-3)) == segjax.Grid.for_tolerance(1e-3)


def test_a_solve_that_takes_hours_says_so_before_it_starts(monkeypatch):
    """Grid(num_x=10**6, num_z=10**6) ran for hours without a word (memory, the only bound,
    holds one column)."""
    calls = []
    monkeypatch.setattr(segjax._solve, "_solve_flat", lambda *a, **k: calls.append(1) or 1 / 0)
    with pytest.warns(UserWarning, match=r"1e\+12 node steps: at least 13.9 hours"), \
            pytest.raises(ZeroDivisionError):
        segjax.intensity(0.83, 19.4, grid=segjax.Grid(num_x=10**6, num_z=10**6))
    assert calls == [1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        segjax._solve.warn_if_long(segjax.Grid.sharp_fronts(), 100)  # 8.4e8 node steps: silent


def test_library_helpers_name_their_bad_arguments(monkeypatch):
    """A negative pe_range gave NumPy's log10 warning and 'pe values must be finite … got
    nan'; from_array of three values an IndexError; a negative memory limit was taken."""
    from segjax import plotting

    with pytest.raises(ValueError, match=r"pe_range must be two numbers 0 < low < high.*-1"):
        plotting.figure_lambda_pe(pe_range=(-1, 10), quick=True)
    with pytest.raises(ValueError, match=r"from_array needs five values.*\(3,\)"):
        segjax.ScalingConstants.from_array(np.ones(3))
    monkeypatch.setenv("SEGJAX_MEMORY_LIMIT", "-5")
    with pytest.raises(ValueError, match="SEGJAX_MEMORY_LIMIT must be a number of bytes > 0"):
        segjax.intensity(0.83, 19.4)


def test_switches_are_not_numbers_and_figures_need_their_lengths():
    """lam=True was solved as Λ = 1 (and c0=True refused only as 'outside (0, 1)');
    figure10b(lengths=()) drew an empty figure, figure11(L=(1, 2)) failed inside NumPy."""
    from segjax import plotting

    for keywords in (dict(lam=True, pe=19.4), dict(lam=0.8, pe=np.array([True, False])),
                     dict(lam=0.8, pe=19.4, c0=True)):
        name = next(k for k, v in keywords.items() if np.asarray(v).dtype == bool)
        with pytest.raises(ValueError, match=rf"{name} must be a number.*not True or False"):
            segjax.intensity(**keywords)
    with pytest.raises(ValueError, match=r"lengths must be one or more bin lengths.*\[\]"):
        plotting.figure10b(lengths=(), quick=True)
    with pytest.raises(ValueError, match=r"lengths must be in \(0, inf\).*got 0.0"):
        plotting.figure10b(lengths=(0.0, 1.0), quick=True)
    with pytest.raises(ValueError, match=r"L must be a single number; got \(1, 2\)"):
        plotting.figure11(L=(1, 2), quick=True)


def test_impossible_intensity_is_named_and_kept_out_of_the_estimate():
    """Without the safeguard Crank–Nicolson overshot to I_d = 1.016 (NaN on 96 × 48) at
    (Λ, Pe) = (43.3, 23.1); the warning only said 'estimated I_d error up to nan', or counted
    the case among the unresolved ones. Now it says that I_d is impossible, where, and why;
    the estimate covers the other cases, and a safeguarded solve raises no such warning."""
    lam, pe = np.array([1.0, 43.288, 100.0]), np.array([23.1, 23.1, 6.6])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        value = np.asarray(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=32, num_z=16,
                                                                       safeguard=False)))
    assert value[1] > 1.0  # the case the warning must name
    messages = [str(w.message) for w in caught]
    impossible = [m for m in messages if "NaN or outside [0, 1]" in m]
    assert len(impossible) == 1
    assert "at 1 of 3 case(s), the first I_d = 1.016 at Λ = 43.29, Pe = 23.1" in impossible[0]
    assert "safeguard=False" in impossible[0]
    assert any("does not resolve 2 of 3 case(s)" in m for m in messages)
    assert not any("nan" in m for m in messages)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        safe = np.asarray(segjax.intensity(lam, pe, grid=segjax.Grid(num_x=32, num_z=16)))
    assert np.all((safe >= 0.0) & (safe <= 1.0))
    assert not any("NaN or outside" in str(w.message) for w in caught)


def test_nan_intensity_is_named_with_its_case():
    from segjax._solve import warn_if_impossible
    value = np.array([[0.5, np.nan], [0.2, -0.5]])
    with pytest.warns(UserWarning, match=r"at 2 of 4 case\(s\), the first I_d = nan at "
                                         r"Λ = 1, Pe = 30: without the safeguard"):
        bad = warn_if_impossible(np.array([[1.0], [2.0]]), np.array([10.0, 30.0]),
                                  segjax.Grid(safeguard=False), value)
    np.testing.assert_array_equal(bad, [[False, True], [False, True]])
    assert not np.any(warn_if_impossible(1.0, 10.0, segjax.Grid(), np.array(1.0 + 5e-7)))


# -- traced inputs, trace feeds, shapes: what an audit of the public API found ------------------
def test_traced_inputs_that_would_solve_another_equation_give_nan():
    """Under jit, species='large' with a negative Λ solved the small-particle equation
    (0.34063 = I_d(0.83, 19.4, c0 = 0.3)), and d_s > d_l gave Λ < 0, the large-particle
    equation: plausible numbers. A plain call refuses both; traced, both are NaN now."""
    grid = segjax.Grid(num_x=48, num_z=24)
    large = jax.jit(lambda lam: segjax.intensity(lam, 19.4, c0=0.3, species="large", grid=grid,
                                                 warn=False))
    assert np.isnan(float(large(-0.83)))
    np.testing.assert_allclose(float(large(0.83)), float(segjax.intensity(
        -0.83, 19.4, c0=0.3, grid=grid, warn=False)), rtol=0, atol=1e-15)
    swapped = jax.jit(lambda d_s, d_l: segjax.intensity(
        *segjax.dimensionless(d_s, d_l, 8.2e-4, 0.5), grid=grid, warn=False))
    assert np.isnan(float(swapped(2e-3, 1e-3)))
    assert np.isfinite(float(swapped(1e-3, 2e-3)))


def test_the_derivative_at_an_invalid_traced_input_is_nan_not_zero():
    """jax.grad at c0 = 1.5 or Pe = −1 was 0.0 beside a NaN value: a fit takes that for a flat
    optimum. The derivative is NaN there now, and unchanged at a valid point."""
    grid = segjax.Grid(num_x=48, num_z=24)

    def of_c0(c):
        return segjax.intensity(0.83, 19.4, c0=c, grid=grid, warn=False)

    assert np.isnan(float(jax.grad(of_c0)(1.5)))
    assert np.isnan(float(jax.grad(lambda p: segjax.intensity(0.83, p, grid=grid,
                                                              warn=False))(-1.0)))
    step = 1e-6
    central = (float(of_c0(0.3 + step)) - float(of_c0(0.3 - step))) / (2 * step)
    np.testing.assert_allclose(float(jax.grad(of_c0)(0.3)), central, rtol=1e-5)
    deposit = jax.jacfwd(lambda c: segjax.solve(0.83, 19.4, c0=c, grid=grid,
                                                warn=False).deposit)
    assert np.all(np.isnan(np.asarray(deposit(1.5))))


def test_a_trace_feed_whose_deposit_goes_negative_is_not_resolved():
    """The bound tolerance is absolute (5e-10): at c0 = 1e-11 the default grid's deposit
    reached −3.4 c0 with no step redone, resolved, and I_d 17 % off. The status's bound limit
    shrinks with the rarer species' feed; at c0 = 0.5 it is the grid's tolerance."""
    solution = segjax.solve(30.0, 19.4, c0=1e-11, warn=False)
    status = solution.status
    assert float(np.min(np.asarray(solution.deposit))) < -1e-11
    assert float(status.bound_violation) > float(status.bound_limit)
    assert not bool(status.resolved)
    _, half = segjax.intensity(30.0, 19.4, c0=0.5, return_status=True, warn=False)
    assert float(half.bound_limit) == 5e-10


@pytest.mark.parametrize("call, match", [
    (lambda: segjax.intensity(0.83, 19.4, c0=0.99999999, grid=segjax.Grid(dtype="float32")),
     r"c0 = 0.99999999 rounds to 0 or 1 in float32"),
    (lambda: segjax.intensity(np.ma.masked_array([0.83, 1.0], mask=[0, 1]), 19.4),
     "lam has masked entries"),
    (lambda: segjax.refined_intensity(1e20, 19.4), r"lam must be in \[-1e\+12, 1e\+12\]"),
    (lambda: segjax.refined_deposit(0.83, 1e-15), r"pe must be in \[1e-12, inf\)"),
    (lambda: segjax.phase_map("lam", [1e20, 1.0], "pe", [19.4, 20.0]), "lam must be in"),
    (lambda: segjax.phase_map("q", [1e-3, 1e300], "L", [0.5, 1.0], d_s=1e-3, d_l=2e-3),
     r"q = 1e\+300 m²/s is beyond what the scaling laws can evaluate"),
    (lambda: segjax.phase_map("v_r", [1e-3, 2e-3], "L", [0.5, 1.0], d_s=1e-3, d_l=2e-3,
                              g=np.array([9.81, 1.6])), "g must be one number"),
    (lambda: segjax.phase_map("v_r", [1e-3, 2e-3], "L", [0.5, 1.0], d_s=1e-3, d_l=2e-3,
                              constants=segjax.ScalingConstants(C_S=np.array([0.2, 0.3]))),
     "constants.C_S must be one number"),
    (lambda: segjax.phase_map("v_r", [1e-3, 2e-3], "L", [0.5, 1.0], d_s="1mm", d_l=2e-3),
     "d_s must be a number"),
    (lambda: segjax.phase_map("v_r", [1e-3, 2e-3], "L", [0.5, 1.0], d_s=1e-3, d_l=2e-3,
                              alpha_deg="24"), "alpha_deg must be a number"),
    (lambda: segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, bracket=(1e-30, 1.0)),
     r"bracket: at v_r = 1e-30 m/s"),
    (lambda: segjax.critical_mass_feed(1e-3, 2e-3, 0.5, rho=np.array([2500.0, 2600.0]), f=0.6,
                                       T=0.01, W=0.5), "rho must be one number"),
    (lambda: segjax.kinematics(np.full(3, 1e-3), 2e-3, 1e-3,
                               segjax.ScalingConstants(C_S=np.array([0.2, 0.3]))),
     r"constants.C_S \(2,\)"),
    (lambda: segjax.dimensionless(1e-3, 2e-3, 1e-300, 0.5), "in floating point"),
    (lambda: segjax.column_geometry(0), "num_z must be a positive integer"),
    (lambda: segjax.quadrature_weights([0.5, 0.5], 2.0), r"theta must be in \[0, 1\]"),
    (lambda: plotting.figure7(quick="no"), "quick must be True or False"),
    (lambda: plotting.explore(static="no"), "static must be True or False"),
    (lambda: plotting.explore(v_r=np.array([1e-3, 2e-3]), static=True),
     "v_r must be one number"),
])
def test_inputs_found_passing_silently_are_named(call, match):
    """Each of these gave a NaN with a misleading hint (a finer grid), climbed a whole ladder
    to NaN, paired an array with the map's points, was taken as a number from text, or ended
    in an error from inside NumPy or JAX."""
    with pytest.raises(ValueError, match=match):
        call()


def test_intensity_of_segregation_checks_its_shapes_when_traced():
    """A batch of two profiles under jit gave 6.2e15 (the checks ran on concrete arrays only);
    the shapes are known when traced, so they are checked there too."""
    batch = segjax.solve(np.array([0.83, 1.0]), 19.4, grid=segjax.Grid(num_x=48, num_z=24),
                         warn=False)
    with pytest.raises(ValueError, match=r"one profile.*\(2, 49\)"):
        jax.jit(segjax.intensity_of_segregation)(batch.deposit, batch.weights)
    one = jax.jit(segjax.intensity_of_segregation)(batch.deposit[0], batch.weights[0])
    np.testing.assert_allclose(float(one), float(batch.intensity[0]), rtol=1e-12)


def test_critical_rise_velocity_takes_a_heap_angle_per_condition():
    """An array alpha_deg with scalar sizes failed after the whole root find (a reshape);
    each angle now gives the v_r* of its own scalar solve."""
    grid = segjax.Grid(num_x=24, num_z=12)
    both = segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, alpha_deg=np.array([20.0, 30.0]),
                                         grid=grid)
    each = [float(segjax.critical_rise_velocity(1e-3, 2e-3, 0.5, alpha_deg=a, grid=grid).value)
            for a in (20.0, 30.0)]
    np.testing.assert_allclose(both.value, each, rtol=1e-10)
    assert each[0] < each[1]  # q = v_r L cos α: a steeper heap needs a faster rise


@pytest.mark.slow  # ≈ 100 s, nearly all compilation of the unrolled iterations' Hessian
def test_second_derivatives_through_the_unrolled_adjoint():
    """``jax.hessian`` (forward over reverse) fails with the implicit rule (documented; its
    forward-over-forward Hessian is checked in tests/test_adjoint.py); the unrolled adjoint's
    Hessian of I_d(Λ, Pe) matches central differences of its gradient."""
    grid = segjax.Grid(num_x=24, num_z=12, adjoint="unrolled")

    def value(p):
        return segjax.intensity(p[0], p[1], grid=grid, warn=False)

    point = jax.numpy.array([0.83, 19.4])
    hessian = np.asarray(jax.hessian(value)(point))
    gradient = jax.grad(value)
    steps = np.array([1e-4, 1e-3])
    central = np.stack([(np.asarray(gradient(point + steps[i] * np.eye(2)[i]))
                         - np.asarray(gradient(point - steps[i] * np.eye(2)[i]))) / (2 * steps[i])
                        for i in range(2)])
    np.testing.assert_allclose(hessian, central, rtol=1e-4, atol=1e-8)
    np.testing.assert_allclose(hessian, hessian.T, rtol=1e-10, atol=1e-14)


def test_fit_outputs_are_all_checked_before_the_fit(capsys, tmp_path, monkeypatch):
    """Only fit_report.json's existence was checked before the fit: --out /proc/x, a
    fit_report.json that is a folder ('exists; pass --overwrite', then with --overwrite 'is a
    folder' after the fit), a fit_report.png that is a dangling link, a posterior file that
    is a folder each failed after the whole fit; --out the folder of a data file named wrote
    the report among the data."""
    import re
    import shutil

    from segjax import fitting

    def no_fit(*args, **kwargs):
        raise AssertionError("the fit ran before the outputs were checked")

    monkeypatch.setattr(fitting, "fit", no_fit)
    data = ROOT / "fits" / "data" / "paper"
    (tmp_path / "json" / "fit_report.json").mkdir(parents=True)
    (tmp_path / "png").mkdir()
    (tmp_path / "png" / "fit_report.png").symlink_to(tmp_path / "gone.png")
    (tmp_path / "bayes" / "posterior_corner.png").mkdir(parents=True)
    cases = [(["--out", tmp_path / "json", *extra], "--out '.*json': fit_report.json is a folder "
              "where the report writes a file") for extra in ([], ["--overwrite"])]
    cases += [(["--out", tmp_path / "png"], "fit_report.png is a link to a missing file"),
              (["--out", tmp_path / "bayes", "--posterior"],
               "posterior_corner.png is a folder where the report writes a file")]
    if Path("/proc/self").is_dir():
        cases.append((["--out", "/proc/segjax-x"], "--out '/proc/segjax-x': folder '/proc' "
                                                    "takes no new file"))
    for argv, match in cases:
        code, _, err = run(capsys, "fit", data, *argv)
        assert code == 1, err
        assert re.search(match, error_line(err)), (argv, err)
    shutil.copytree(data, tmp_path / "dat")
    sidecar = tmp_path / "dat" / "fig4_percolation_length.json"
    code, _, err = run(capsys, "fit", sidecar, "--out", tmp_path / "dat")
    assert code == 1 and "is the data folder of" in error_line(err)
    assert sorted(p.name for p in (tmp_path / "dat").iterdir()) == [sidecar.name]
