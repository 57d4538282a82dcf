"""The ``segjax`` command: each subcommand against the library route, units, exit codes and
one-line errors, outputs never overwritten, and ``segjax paper --quick`` end to end.

The CLI is run in-process through ``segjax.cli.main`` (one JAX compilation per grid for the
whole file), and once as a subprocess to see what a user's shell sees.
"""

import csv
import dataclasses
import importlib.util
import json
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import segjax
from segjax.cli import main

GRID = ["--num-x", "48", "--num-z", "24"]
SMALL = segjax.Grid(num_x=48, num_z=24)


def run(capsys, *argv):
    """Exit code, stdout and stderr of ``segjax argv...``."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def solve_json(capsys, *argv):
    code, out, err = run(capsys, "solve", *argv, *GRID, "--json")
    assert code == 0, err
    return json.loads(out)


def have(module):
    return importlib.util.find_spec(module) is not None


# -- solve ----------------------------------------------------------------------------------
def test_solve_physical_equals_library_route(capsys):
    """Fig. 7 (1/2 mm): the printed numbers are those of kinematics → dimensionless → solve."""
    r = solve_json(capsys, "--d-s", 1, "--d-l", 2, "--q", 8.2e-4, "--L", 0.5)
    S, delta, D = segjax.kinematics(1e-3, 2e-3, 8.2e-4)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, 8.2e-4, 0.5)
    np.testing.assert_allclose([r["S"], r["delta"], r["D"], r["lam"], r["pe"]],
                               [S, delta, D, lam, pe], rtol=1e-14)
    np.testing.assert_allclose(r["intensity"], segjax.intensity(lam, pe, grid=SMALL),
                               rtol=1e-14)
    # Λ = |S| L / δ², Pe = 2 q δ / (D L): the definitions, from the printed S, δ, D.
    np.testing.assert_allclose(r["lam"], r["S"] * 0.5 / r["delta"] ** 2, rtol=1e-14)
    np.testing.assert_allclose(r["pe"], 2 * 8.2e-4 * r["delta"] / (r["D"] * 0.5), rtol=1e-14)


def test_units_on_input_are_explicit_and_convert(capsys):
    """1 mm typed three ways, and v_r in mm/s ≡ q = v_r L cos α in m²/s."""
    base = solve_json(capsys, "--d-s", "1", "--d-l", "1.5", "--v-r", "2", "--L", "0.5")
    for variant in (["--d-s", "1mm", "--d-l", "0.15cm", "--v-r", "2mm/s", "--L", "50cm"],
                    ["--d-s", "1e-3m", "--d-l", "1.5e-3 m", "--v-r", "0.002m/s", "--L", "0.5m"]):
        other = solve_json(capsys, *variant)
        np.testing.assert_allclose([other["lam"], other["pe"]], [base["lam"], base["pe"]],
                                   rtol=1e-14)
    q = 2e-3 * 0.5 * math.cos(math.radians(24.0))
    by_q = solve_json(capsys, "--d-s", 1, "--d-l", 1.5, "--q", q, "--L", 0.5)
    np.testing.assert_allclose([by_q["lam"], by_q["pe"], by_q["v_r"]],
                               [base["lam"], base["pe"], 2e-3], rtol=1e-13)
    steeper = solve_json(capsys, "--d-s", 1, "--d-l", 1.5, "--v-r", 2, "--L", 0.5,
                         "--alpha", 30)
    np.testing.assert_allclose(steeper["q"], 2e-3 * 0.5 * math.cos(math.radians(30.0)),
                               rtol=1e-14)


def test_mass_feed_route(capsys):
    """The Fig. 2 feed, ṁ = 18.4 g/s, T = 9 mm, W = 0.44 m: q = ṁ L cos α / (ρ f T W)."""
    r = solve_json(capsys, "--d-s", 1, "--d-l", 2, "--m-dot", 18.4, "--L", 0.4,
                   "--solid-fraction", 0.6, "--gap", 9, "--width", 0.44)
    expected = 18.4e-3 * 0.4 * math.cos(math.radians(24)) / (2500 * 0.6 * 9e-3 * 0.44)
    np.testing.assert_allclose(r["q"], expected, rtol=1e-14)


def test_solve_lam_pe_direct(capsys):
    """Given (Λ, Pe) directly; and the text output carries the same I_d to its 6 digits."""
    r = solve_json(capsys, "--lam", 0.83, "--pe", 19.4, "--c0", 0.3)
    np.testing.assert_allclose(r["intensity"], segjax.intensity(0.83, 19.4, c0=0.3, grid=SMALL),
                               rtol=1e-14)
    assert "S" not in r
    code, out, _ = run(capsys, "solve", "--lam", 0.83, "--pe", 19.4, "--c0", 0.3, *GRID)
    assert code == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("I_d"))
    assert float(line.split("=")[1].split()[0]) == pytest.approx(r["intensity"], abs=5e-7)


def test_solve_without_the_safeguard_gives_no_verdict_on_an_impossible_value(capsys):
    """Crank–Nicolson without the safeguard overshot at (Λ, Pe) = (43.3, 23.1): I_d = 1.119 on
    48 × 24, NaN on 96 × 48. The command called both 'mixed' (a NaN compares False) and wrote
    NaN into its JSON, which no JSON reader takes."""
    code, out, err = run(capsys, "solve", "--lam", 43.288, "--pe", 23.1, "--no-safeguard", *GRID)
    assert code == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("I_d"))
    assert float(line.split("=")[1].split()[0]) > 1.0
    assert "undetermined: I_d is NaN or outside [0, 1]" in line
    assert "mixed" not in line and "segregated" not in line
    assert "NaN or outside [0, 1] at 1 of 1 case(s)" in err
    code, out, err = run(capsys, "solve", "--lam", 43.288, "--pe", 23.1, "--no-safeguard",
                         "--json")
    assert code == 0
    r = json.loads(out)  # strict JSON: no NaN token
    assert "NaN" not in out and r["intensity"] is None and r["resolved"] is False


def test_solve_names_a_field_outside_the_bounds_as_the_reason(capsys):
    """Without the safeguard, at c0 = 0.01, Crank–Nicolson undershoots by 8.9e-7 on 96 × 48
    where every other criterion passes: the verdict is 'NOT resolved', and says why."""
    code, out, _ = run(capsys, "solve", "--lam", 7.8476, "--pe", 2.0691, "--c0", 0.01,
                       "--no-safeguard")
    assert code == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("grid"))
    assert "NOT resolved: the field leaves [0, 1] by 8.9e-07 > 5e-10" in line
    code, out, _ = run(capsys, "solve", "--lam", 7.8476, "--pe", 2.0691, "--c0", 0.01,
                       "--no-safeguard", "--json")
    r = json.loads(out)
    assert r["resolved"] is False and r["status"]["bound_violation"] > r["status"]["bound_limit"]


def test_final_state_says_undetermined_outside_the_unit_interval():
    from segjax._intensity import MIXED_THRESHOLD, final_state
    assert final_state(MIXED_THRESHOLD + 1e-9) == "segregated"
    assert final_state(MIXED_THRESHOLD) == "mixed" and final_state(0.0) == "mixed"
    assert final_state(1.0 + 5e-7) == "segregated"  # within the margin of rounding
    for value in (float("nan"), 1.016, -1e-3, float("inf")):
        assert final_state(value) == "undetermined", value


def test_solve_constants_option(capsys, tmp_path):
    """--constants changes the kinematics exactly as ScalingConstants does; JSON file too."""
    constants = segjax.PAPER_CONSTANTS._replace(C_S=0.3, beta_D=1.4)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, 8.2e-4, 0.5, constants)
    r = solve_json(capsys, "--d-s", 1, "--d-l", 2, "--q", 8.2e-4, "--L", 0.5,
                   "--constants", "C_S=0.3, beta_D=1.4")
    np.testing.assert_allclose([r["lam"], r["pe"]], [lam, pe], rtol=1e-14)
    path = tmp_path / "constants.json"
    path.write_text(json.dumps({"constants": constants._asdict()}))
    r2 = solve_json(capsys, "--d-s", 1, "--d-l", 2, "--q", 8.2e-4, "--L", 0.5,
                    "--constants", path)
    np.testing.assert_allclose([r2["lam"], r2["pe"]], [lam, pe], rtol=1e-14)
    report = tmp_path / "fit_report.json"  # the layout `segjax fit` writes
    report.write_text(json.dumps({"constants": {k: {"value": v, "standard_error": 0.1}
                                                for k, v in constants._asdict().items()}}))
    r3 = solve_json(capsys, "--d-s", 1, "--d-l", 2, "--q", 8.2e-4, "--L", 0.5,
                    "--constants", report)
    np.testing.assert_allclose([r3["lam"], r3["pe"]], [lam, pe], rtol=1e-14)


def test_solve_png_written_and_not_overwritten(capsys, tmp_path):
    png = tmp_path / "field.png"
    code, out, err = run(capsys, "solve", "--lam", 0.83, "--pe", 19.4, *GRID, "--png", png)
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = png.stat().st_mtime_ns
    code, _, err = run(capsys, "solve", "--lam", 0.83, "--pe", 19.4, *GRID, "--png", png)
    assert code == 1 and "exists" in err and "--overwrite" in err
    assert png.stat().st_mtime_ns == before
    code, _, err = run(capsys, "solve", "--lam", 0.83, "--pe", 19.4, *GRID, "--png", png,
                       "--overwrite")
    assert code == 0, err


def test_solve_png_on_moving_nodes(capsys, tmp_path):
    """``solve --png`` on a grid whose nodes move with the layer (``--stiff``'s kind) draws
    each station on its own nodes (it failed with a TypeError from pcolormesh)."""
    png = tmp_path / "field.png"
    code, _, err = run(capsys, "solve", "--lam", 3, "--pe", 300, *GRID, "--grid",
                       "z_grading=interface", "--png", png)
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


BAD_INPUTS = [
    (["solve", "--lam", "1", "--pe", "1", "--stiff", "--accurate"], 2, ["--stiff", "--accurate"]),
    (["phase", "--x", "lam:0.1:1:3", "--y", "pe:10:100:3", "--tolerance", "1e-4"], 2,
     ["--tolerance", "--refine"]),
    (["phase", "--x", "lam:0.1:1:3", "--y", "pe:10:100:3", "--refine", "--tolerance", "2"], 1,
     ["tolerance", "2"]),
    (["solve", "--lam", "1", "--pe", "300", "--tolerance", "1e-4"], 2, ["--tolerance", "--refine"]),
    (["fit", "fits/data", "--refined-grid", "--num-x", "48"], 2, ["--refined-grid", "grid"]),
    (["fit", "fits/data", "--refined-grid", "--grid", "scheme=backward_euler"], 2,
     ["--refined-grid", "grid"]),
    (["fit", "fits/data", "--table", "--stiff"], 2, ["--table", "grid option"]),
    (["fit", "fits/data", "--table", "--refined-grid"], 2, ["--refined-grid", "--table"]),
    (["solve", "--lam", "1", "--pe", "300", "--refine", "--tolerance", "0"], 1,
     ["tolerance", "0"]),
    # (arguments, exit code, words the one-line message must contain)
    (["solve", "--d-s", "abc", "--d-l", "2", "--v-r", "1", "--L", "1"], 1, ["--d-s", "abc"]),
    (["solve", "--d-s", "1in", "--d-l", "2", "--v-r", "1", "--L", "1"], 1,
     ["unknown unit", "'in'"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "-1", "--L", "1"], 1, ["--v-r", "> 0"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "0"], 1, ["--L", "> 0"]),
    (["solve", "--d-s", "2", "--d-l", "1", "--v-r", "1", "--L", "1"], 1, ["d_l", "d_s"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--L", "1"], 2, ["--q", "--v-r"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--q", "1e-3", "--L", "1"], 2,
     ["--q", "not allowed"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--alpha", "95"], 1,
     ["alpha", "95"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--m-dot", "18", "--L", "1"], 2, ["--solid-fraction"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--lam", "1"], 2,
     ["either"]),
    (["solve", "--lam", "1"], 2, ["--pe"]),
    (["solve", "--lam", "1", "--pe", "-3"], 1, ["pe", "-3"]),
    (["solve", "--lam", "nan", "--pe", "3"], 1, ["lam", "finite"]),
    (["solve", "--lam", "1", "--pe", "3", "--c0", "1.5"], 1, ["c0", "1.5"]),
    (["solve", "--lam", "1", "--pe", "3", "--num-x", "0"], 1, ["num_x", "0"]),
    (["solve", "--lam", "1", "--pe", "3", "--num-z", "x"], 1, ["--num-z"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "scheme=rk4"], 1,
     ["--grid scheme: scheme", "'rk4'"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "scheme=tr_bdf2"], 1,
     ["--grid scheme:", "tr_bdf2", "flux"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "colour=red"], 2, ["--grid", "'colour'"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "num_x=24"], 2, ["--grid", "--num-x"]),
    # a value the field does not take is a bad value (1), as --num-z x is and scheme=rk4
    (["solve", "--lam", "1", "--pe", "3", "--grid", "newton_iterations=3.5"], 1,
     ["--grid newton_iterations", "3.5"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "bound_tolerance=x"], 1,
     ["--grid bound_tolerance", "'x'"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "scheme"], 2, ["--grid", "FIELD=VALUE"]),
    (["solve", "--lam", "1", "--pe", "300", "--richardson", "--refine"], 2,
     ["--richardson", "--refine"]),
    (["solve", "--lam", "1", "--pe", "3", "--num-x", "5", "--num-z", "4", "--richardson"], 1,
     ["5 × 4", "no half grid for an extrapolation", "num_x >= 8"]),
    (["solve", "--lam", "1", "--pe", "3", "--grid", "grading=front", "--grid", "grading=uniform"],
     2, ["--grid grading", "twice"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--constants", "C_X=1"], 1,
     ["C_X"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--constants", "C_S=-1"],
     1, ["C_S", "> 0"]),
    (["solve", "--lam", "1", "--pe", "3", "--png", "/nonexistent-folder/f.png"], 1,
     ["does not exist"]),
    (["frobnicate"], 2, ["invalid choice"]),
    ([], 2, ["no command"]),
    (["bench", "no-such-benchmark"], 1, ["no-such-benchmark"]),
    (["bench", "--batch", "0"], 1, ["--batch", "0"]),
]


def _assert_one_line_error(capsys, argv, code, words):
    """Run the CLI; it must exit with ``code`` and one stderr line naming every word."""
    got, out, err = run(capsys, *argv)
    assert got == code
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("segjax: error: "), err
    for word in words:
        assert word in lines[0]
    return out, err


@pytest.mark.parametrize("argv, code, words", BAD_INPUTS, ids=lambda v: " ".join(v)
                         if isinstance(v, list) else None)
def test_bad_input_one_line_and_exit_code(capsys, argv, code, words):
    out, err = _assert_one_line_error(capsys, argv, code, words)
    assert "Traceback" not in err and out == ""


def test_stiff_option_is_the_preset_and_keeps_its_gradings():
    """``--stiff`` gives ``Grid.stiff()``; a size option changes the size only (the front
    stations and moving nodes stay)."""
    from segjax._cli.common import grid_from
    from segjax._cli.main import build_parser

    base = ["solve", "--lam", "1", "--pe", "1", "--stiff"]
    assert grid_from(build_parser().parse_args(base)) == segjax.Grid.stiff()
    sized = grid_from(build_parser().parse_args([*base, "--num-z", "64"]))
    assert sized == dataclasses.replace(segjax.Grid.stiff(), num_z=64)


def test_grid_option_reaches_every_field_of_the_grid(capsys):
    """``--grid FIELD=VALUE`` sets a field of ``segjax.Grid`` after the preset and the sizes:
    the value is the library's on that grid, and the JSON names the scheme it used."""
    from segjax._cli.common import grid_from
    from segjax._cli.main import build_parser

    args = build_parser().parse_args(["solve", "--lam", "1", "--pe", "1", "--stiff", "--num-x",
                                      "64", "--grid", "scheme=backward_euler", "--grid",
                                      "bound_tolerance=1e-6", "--grid", "retry_iterations=none"])
    assert grid_from(args) == dataclasses.replace(
        segjax.Grid.stiff(), num_x=64, scheme="backward_euler", bound_tolerance=1e-6)
    r = solve_json(capsys, "--lam", 0.83, "--pe", 19.4, "--grid", "scheme=backward_euler",
                   "--grid", "grading=uniform")
    grid = segjax.Grid(num_x=48, num_z=24, scheme="backward_euler", grading="uniform")
    assert r["grid"]["scheme"] == "backward_euler" and r["grid"]["grading"] == "uniform"
    expected = float(segjax.intensity(0.83, 19.4, grid=grid, warn=False))
    assert r["intensity"] == expected
    assert abs(expected - float(segjax.intensity(0.83, 19.4, grid=segjax.Grid(num_x=48,
                                                                             num_z=24),
                                                 warn=False))) > 1e-4  # the field mattered


def test_grid_option_reads_every_field_by_its_type():
    """Each field of ``segjax.Grid`` that ``--grid`` takes reads back its own default written
    as text (so every field's type has a reader; a field added with a new type fails here)."""
    from segjax._cli.common import GRID_FIELDS_WITH_OPTIONS, grid_field

    for field in dataclasses.fields(segjax.Grid):
        if field.name in GRID_FIELDS_WITH_OPTIONS:
            continue
        value = field.default
        text = ("none" if value is None else str(value).lower() if isinstance(value, bool)
                else repr(value) if isinstance(value, float) else str(value))
        name, parsed = grid_field(f"{field.name}={text}")
        assert name == field.name and parsed == value and type(parsed) is type(value), field


def test_richardson_option_is_the_librarys_extrapolation(capsys):
    """``solve --richardson``: I_d is ``intensity(..., richardson=True)`` on the grid, the
    plain value and the half grid are reported, and the text names both."""
    grid = segjax.Grid(num_x=48, num_z=24)
    r = solve_json(capsys, "--lam", 0.83, "--pe", 19.4, "--richardson")
    expected, status = segjax.intensity(0.83, 19.4, grid=grid, richardson=True,
                                        return_status=True, warn=False)
    assert r["intensity"] == float(expected) and r["resolved"] == bool(status.resolved)
    assert r["richardson"] == {"plain_intensity": float(segjax.intensity(0.83, 19.4, grid=grid,
                                                                         warn=False)),
                               "order": 2, "half_grid": "24 x 12"}
    assert abs(r["intensity"] - r["richardson"]["plain_intensity"]) > 1e-5  # it extrapolated
    code, out, _ = run(capsys, "solve", "--lam", 0.83, "--pe", 19.4, *GRID, "--richardson")
    assert code == 0 and "extrapolated (order 2)" in out and "24 × 12" in out


def test_extrapolation_warning_is_one_line(capsys):
    """R = 4 > 3: the library warns once, as a single 'segjax: warning:' line."""
    code, _, err = run(capsys, "solve", "--d-s", 1, "--d-l", 4, "--v-r", 2, "--L", 0.5, *GRID)
    assert code == 0
    lines = [ln for ln in err.splitlines() if "extrapolated" in ln]
    assert len(lines) == 1 and lines[0].startswith("segjax: warning: ")


def test_shell_sees_one_line_and_the_exit_code():
    """As a user runs it: ``python -m segjax`` with a bad value, no traceback."""
    result = subprocess.run(
        [sys.executable, "-m", "segjax", "solve", "--lam", "1", "--pe", "0"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith("segjax: error: --pe: pe must be")


def test_help_lists_the_subcommands(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for command in ("paper", "solve", "phase", "fit", "bench"):
        assert f"    {command}" in out


# -- bench ----------------------------------------------------------------------------------
def test_bench_table_reports_the_library_value(capsys):
    code, out, err = run(capsys, "bench", "--quick", "--batch", "4")
    assert code == 0, err
    row = next(ln for ln in out.splitlines() if ln.startswith("| 48 × 24"))
    value = float(row.strip("| \n").split("|")[-1])
    np.testing.assert_allclose(value, segjax.intensity(0.83, 19.4, grid=SMALL), atol=5e-7)


def test_bench_runs_a_script_main_with_its_arguments(capsys, tmp_path):
    (tmp_path / "echo_args.py").write_text(
        "import json, sys\n"
        "def main(argv=None):\n"
        "    print(json.dumps(argv))\n"
        "    return 3\n")
    (tmp_path / "helper_without_main.py").write_text("X = 1\n")
    code, out, _ = run(capsys, "bench", "--dir", tmp_path, "--list")
    assert code == 0 and out.split() == ["echo_args"]
    code, out, _ = run(capsys, "bench", "--dir", tmp_path, "echo_args", "--quick", "7")
    assert code == 3 and json.loads(out) == ["--quick", "7"]


# -- paper ----------------------------------------------------------------------------------
def test_paper_quick_end_to_end(capsys, tmp_path):
    """`segjax paper --quick`: the cases through the library, 7 figures, a refit, a report."""
    from segjax._cli.paper import PAPER_CASES
    from segjax.plotting import QUICK_GRID

    out = tmp_path / "segjax-output"
    code, stdout, err = run(capsys, "paper", "--quick", "--out", out, "--no-progress")
    assert code == 0, err
    report = out / "report.md"
    assert stdout.strip() == str(report)
    assert not (out / "run.incomplete").exists()  # a finished run carries no marker
    assert not list(out.rglob("*.tmp")) and not list(out.rglob("*.incomplete"))
    # The cases table: Λ, Pe from the scaling laws, I_d from the solver, SI units.
    rows = list(csv.reader((out / "cases.csv").read_text().splitlines()))[1:]
    assert [r[0] for r in rows] == [c.label for c in PAPER_CASES]
    values = np.array([[float(v) for v in r[1:12]] for r in rows])
    d_s, d_l, q, L = (np.array([getattr(c, n) for c in PAPER_CASES]) for n in
                      ("d_s", "d_l", "q", "L"))
    lam, pe = segjax.dimensionless(d_s, d_l, q, L)
    np.testing.assert_allclose(values[:, 8], lam, rtol=1e-14)
    np.testing.assert_allclose(values[:, 9], pe, rtol=1e-14)
    np.testing.assert_allclose(values[:, 10], segjax.intensity(lam, pe, grid=QUICK_GRID),
                               rtol=1e-12)
    np.testing.assert_allclose(values[:, 4], q / (L * math.cos(math.radians(24.0))), rtol=1e-14)
    # Figures 7–11 and the (Λ, Pe) map, as PNG, each shown in the report.
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) == 7
    text = report.read_text()
    for png in pngs:
        assert png.read_bytes()[:4] == b"\x89PNG"
        assert f"(figures/{png.name})" in text
    # The refit: the shipped data were made at the paper's constants; it must find them.
    record = json.loads((out / "fit" / "fit_report.json").read_text())
    for name, entry in record["constants"].items():
        assert abs(entry["value"] - entry["paper"]) < 3 * entry["standard_error"], name
        assert f"| {name} | {entry['paper']:.4g} | {entry['value']:.4g} |" in text
    assert "0.178 mm" in text  # the |S| the text states for Fig. 4, beside eq. 8's value


def test_paper_does_not_clobber_an_earlier_run(capsys, tmp_path, monkeypatch):
    """A second run goes to OUT-2 (and says so); --overwrite reuses OUT; the library refuses."""
    import segjax._cli.paper as paper

    out = tmp_path / "segjax-output"
    out.mkdir()
    (out / "report.md").write_text("earlier run")
    with pytest.raises(ValueError, match="not empty"):
        paper.reproduce_paper(out, quick=True)
    assert (out / "report.md").read_text() == "earlier run"

    targets = []

    def record(target, **options):
        targets.append((Path(target), options["overwrite"]))
        Path(target).mkdir(exist_ok=True)
        (Path(target) / "report.md").write_text("new run")
        return paper.PaperRun(Path(target), Path(target) / "report.md", None, None, [], None, {})

    monkeypatch.setattr(paper, "reproduce_paper", record)
    code, _, err = run(capsys, "paper", "--quick", "--out", out)
    assert code == 0 and targets[-1] == (tmp_path / "segjax-output-2", False)
    assert "segjax-output-2" in err and "--overwrite" in err
    code, _, _ = run(capsys, "paper", "--quick", "--out", out)
    assert targets[-1] == (tmp_path / "segjax-output-3", False)
    code, _, _ = run(capsys, "paper", "--quick", "--out", out, "--overwrite")
    assert targets[-1] == (out, True)
    assert (out / "report.md").read_text() == "new run"  # only when told to


def test_next_free_directory(tmp_path):
    from segjax._cli.paper import next_free_directory

    base = tmp_path / "out"
    assert next_free_directory(base) == base
    base.mkdir()
    assert next_free_directory(base) == base  # empty: usable
    (base / "x").write_text("")
    (tmp_path / "out-2").mkdir()
    (tmp_path / "out-2" / "y").write_text("")
    assert next_free_directory(base) == tmp_path / "out-3"
    (tmp_path / "out-3").write_text("")  # a file takes the name: passed over, not an error
    assert next_free_directory(base) == tmp_path / "out-4"
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="not a folder"):
        next_free_directory(tmp_path / "file")


# -- phase ----------------------------------------------------------------------------------
def phase_available():
    return have("segjax._phase") and have("segjax._contour")


needs_phase = pytest.mark.skipif(not phase_available(), reason="segjax._phase not there yet")


@needs_phase
def test_phase_map_without_the_safeguard_counts_impossible_values(capsys):
    """Without the safeguard a map over stiff heaps held I_d up to 1.26 and NaN, and its summary
    gave that range as the map's, without a word. Now the library warns (naming the first
    case), the summary's range is of the possible values, and it counts the others."""
    code, out, err = run(capsys, "phase", "--x", "lam:1:43.288:2", "--y", "pe:20:23.1:2",
                         "--no-safeguard", "--num-x", 32, "--num-z", 16, "--no-progress")
    assert code == 0
    assert "I_d is NaN or outside [0, 1] at" in err and "safeguard=False" in err
    line = out.splitlines()[0]
    assert re.search(r"I_d NaN or outside \[0, 1\] at [1-4] \(see the warning\)", line), line
    low, high = (float(v) for v in re.search(r": ([0-9.]+) … ([0-9.]+);", line).groups())
    assert 0.0 <= low <= high <= 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the safeguarded map: no such warning
        m = segjax.phase_map("lam", [1.0, 43.288], "pe", [20.0, 23.1], progress=False,
                             grid=segjax.Grid(num_x=32, num_z=16))
    assert np.all((m.intensity >= 0.0) & (m.intensity <= 1.0))


def test_phase_map_csv_equals_the_solver(capsys, tmp_path):
    """The map's CSV: (Λ, Pe) from the laws at each (v_r, L), I_d from the solver."""
    csv_path, png = tmp_path / "map.csv", tmp_path / "map.png"
    code, out, err = run(capsys, "phase", "--x", "v_r:0.5:20:4", "--y", "L:30cm:1m:3:lin",
                         "--d-s", 1, "--d-l", 2, *GRID, "--csv", csv_path, "--png", png,
                         "--no-progress")
    assert code == 0, err
    rows = np.array([[float(v) for v in r[:5]]
                     for r in csv.reader(csv_path.read_text().splitlines()[1:])])
    v_r, L = rows[:, 0], rows[:, 1]
    np.testing.assert_allclose(np.unique(v_r), np.geomspace(0.5e-3, 20e-3, 4), rtol=1e-14)
    np.testing.assert_allclose(np.unique(L), np.linspace(0.3, 1.0, 3), rtol=1e-14)
    q = segjax.flow_rate_from_rise_velocity(v_r, L, 24.0)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, q, L)
    np.testing.assert_allclose(rows[:, 2], lam, rtol=1e-12)
    np.testing.assert_allclose(rows[:, 3], pe, rtol=1e-12)
    np.testing.assert_allclose(rows[:, 4], segjax.intensity(lam, pe, grid=SMALL, warn=False),
                               atol=1e-12)
    assert png.read_bytes()[:4] == b"\x89PNG"
    code, _, err = run(capsys, "phase", "--x", "v_r:0.5:20:4", "--y", "L:0.3:1:3",
                       "--d-s", 1, "--d-l", 2, *GRID, "--csv", csv_path)
    assert code == 1 and "exists" in err
    # On (Λ, Pe) axes no two columns share a name (the header read "lam,pe,lam,pe,…").
    code, _, err = run(capsys, "phase", "--x", "lam:0.1:1:2", "--y", "pe:10:100:2", *GRID,
                       "--csv", csv_path, "--overwrite", "--no-progress")
    assert code == 0, err
    header, *lines = csv_path.read_text().splitlines()
    assert header.split(",")[:4] == ["x_lam", "y_pe", "lam", "pe"]
    rows = np.array([[float(v) for v in r[:4]] for r in csv.reader(lines)])
    np.testing.assert_array_equal(rows[:, 0], rows[:, 2])
    np.testing.assert_array_equal(rows[:, 1], rows[:, 3])


def test_solve_refine_keeps_a_resolved_condition_on_its_grid(capsys):
    """Where the grid resolves the condition, ``--refine`` keeps its value, makes no estimate
    and says so; the value is the plain solve's."""
    plain = solve_json(capsys, "--lam", 0.3, "--pe", 10)
    refined = solve_json(capsys, "--lam", 0.3, "--pe", 10, "--refine")
    assert plain["resolved"] and refined["resolved"]
    assert refined["intensity"] == pytest.approx(plain["intensity"], rel=0, abs=1e-13)
    assert (refined["grid"]["num_x"], refined["grid"]["num_z"]) == (48, 24)
    assert refined["refinement"] == {"tolerance": 1e-3, "first_grid": "48 x 24",
                                     "error_estimate": None, "resolved_by": "status"}
    code, out, _ = run(capsys, "solve", "--lam", 0.3, "--pe", 10, *GRID, "--refine")
    assert code == 0 and "resolved on the first grid" in out


def test_solve_refine_with_a_picture_refines_the_deposit_too(capsys, tmp_path):
    """``--refine --png``: the drawn deposit's grid is chosen for its L1 error as well; the
    JSON says so, and the value is ``refined_deposit``'s."""
    png = tmp_path / "heap.png"
    code, out, err = run(capsys, "solve", "--lam", 0.3, "--pe", 10, *GRID, "--refine", "--png",
                         png, "--json")
    assert code == 0, err
    r = json.loads(out)
    expected = segjax.refined_deposit(0.3, 10.0, grid=SMALL)
    assert r["refinement"]["deposit_tolerance"] == 2e-3
    error = float(expected.deposit_error)
    assert r["refinement"]["deposit_error_estimate"] == (error if np.isfinite(error) else None)
    assert r["intensity"] == pytest.approx(float(expected.intensity), rel=0, abs=1e-13)
    assert r["grid"]["num_x"] == expected.grids[int(expected.level)].num_x
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_solve_refine_reaches_the_tolerance_at_high_peclet(capsys):
    """At (Λ, Pe) = (1, 300) the default grid is 5.5e-2 below the converged 0.725080:
    ``--refine`` climbs to a finer grid, and its value and estimate are honest."""
    code, out, err = run(capsys, "solve", "--lam", 1, "--pe", 300, "--refine", "--json")
    assert code == 0, err
    r = json.loads(out)
    error = abs(r["intensity"] - 0.725080)
    assert r["resolved"] and r["grid"]["num_x"] > 96
    assert error <= 1e-3 and error <= r["refinement"]["error_estimate"] <= 1e-3
    assert r["refinement"]["resolved_by"] == "estimate"


def test_refined_map_summary_says_how_each_point_was_accepted():
    """A point that its status on a finer grid accepted may carry an estimate above the
    tolerance (at (Λ, Pe, c0) = (1, 31.6, 0.9): 1.5e-3 on 512 × 64, true error 3.6e-4); the
    summary gives the largest estimate where the estimate accepted, the status-accepted points
    apart, and the estimates of the points that missed — not one "largest estimate" above the
    tolerance beside "0 point(s) did not reach the tolerance"."""
    import types

    from segjax._cli.phase import _refinement_line
    from segjax._refine import accepted, default_ladder

    grids = default_ladder()
    level = np.array([0, 1, 1, 2, 4])
    error = np.array([np.nan, 4e-4, 1.5e-3, 9e-4, 2e-3])
    status_resolved = np.array([True, False, True, False, False])
    result = types.SimpleNamespace(level=level, error=error, tolerance=1e-3, grids=grids,
                                   resolved=accepted(status_resolved, error, 1e-3))
    line = _refinement_line(result)
    assert "refined: 4 point(s)" in line and "(4, 2, 1, 1 per grid)" in line
    assert "where it accepted the point 9.0e-04" in line
    assert "1 point(s) accepted by their status on a finer grid" in line
    assert "up to 1.5e-03" in line
    assert "1 point(s) did not reach the tolerance (estimates up to 2.0e-03)" in line
    # all accepted by their estimates: no status clause, nothing missed
    result.error, result.resolved = error.clip(max=1e-3), np.ones(5, bool)
    line = _refinement_line(result)
    assert "status" not in line and line.endswith("0 point(s) did not reach the tolerance")
    # below 1e-3 the status accepts nothing by itself: every point climbs
    result.level, result.tolerance = np.array([1, 1, 1, 2, 4]), 5e-4
    result.error = np.array([3e-4, 4e-4, 1.5e-3, 9e-4, 2e-3])
    result.resolved = accepted(status_resolved, result.error, 5e-4)
    line = _refinement_line(result)
    assert "status" not in line and "3 point(s) did not reach the tolerance" in line


@pytest.mark.slow
def test_phase_refine_reports_each_points_grid_and_estimate(capsys, tmp_path):
    """``--refine`` at Pe ≈ 1000, where the default grid resolves no point: every point is
    refined, accepted with an estimate within the tolerance, and the summary says so."""
    csv_path = tmp_path / "map.csv"
    code, out, err = run(capsys, "phase", "--x", "lam:1:10:3", "--y", "pe:900:1000:2",
                         "--refine", "--csv", csv_path, "--no-progress")
    assert code == 0, err
    header, *lines = csv_path.read_text().splitlines()
    assert header.endswith(",resolved,grid,error_estimate")
    rows = list(csv.reader(lines))
    assert len(rows) == 6
    for row in rows:
        assert row[6] != "96x48" and row[5] == "True"
        assert float(row[7]) <= 1e-3
    assert "refined: 6 point(s)" in out and "0 point(s) did not reach" in out
    # the contour of a refined map: each point with its estimate
    code, _, err = run(capsys, "phase", "--x", "lam:1:10:3", "--y", "pe:900:1000:2",
                       "--refine", "--level", "0.9", "--csv", csv_path, "--overwrite",
                       "--no-progress")
    assert code == 0, err
    header, *lines = csv_path.read_text().splitlines()
    assert header.endswith(",resolved,converged,error_estimate") and lines
    for row in csv.reader(lines):
        assert row[6] == "True" and float(row[8]) <= 1e-3


def test_phase_scene_grid_table_takes_refine_and_stiff(capsys, tmp_path):
    """[grid] refine and tolerance act as --refine --tolerance (on a map its grid resolves
    everywhere no point climbs), table as --table; a value that is not true/false, or accurate
    with stiff, is a one-line error."""
    scene = tmp_path / "scene.toml"
    body = ("[x]\nname = 'lam'\nmin = 0.1\nmax = 0.3\nnum = 2\n"
            "[y]\nname = 'pe'\nmin = 5\nmax = 10\nnum = 2\n"
            "[grid]\nnum_x = 48\nnum_z = 24\n")
    scene.write_text(body + "refine = true\ntolerance = 2e-3\n")
    code, out, err = run(capsys, "phase", scene, "--no-progress")
    assert code == 0, err
    assert "refined: 0 point(s)" in out and "≤ 0.002" in out
    scene.write_text(body + "table = true\n")  # as --table: every point off the table
    code, out, err = run(capsys, "phase", scene, "--no-progress")
    assert code == 0 and "off the table: 4 of 4 points" in out, err
    for extra, words in (("refine = 'yes'\n", ["refine", "true or false"]),
                         ("table = 1\n", ["table", "true or false"]),
                         ("accurate = true\nstiff = true\n", ["accurate", "stiff"])):
        scene.write_text(body + extra)
        code, _, err = run(capsys, "phase", scene, "--no-progress")
        assert code == 1 and all(w in err for w in words), err
        assert len(err.strip().splitlines()) == 1


@needs_phase
def test_phase_scene_contour_points_are_on_the_level(capsys, tmp_path):
    """A TOML scene: the contour I_d = 1/e; each printed point re-solved gives 1/e ± 1e-4."""
    scene = tmp_path / "scene.toml"
    scene.write_text(
        "[x]\nname = 'v_r'\nmin = '0.3 mm/s'\nmax = 30\nnum = 6\n"
        "[y]\nname = 'L'\nmin = 0.2\nmax = 2\nnum = 3\n"
        "[fixed]\nd_s = 1\nd_l = '2 mm'\nalpha = 24\n"
        "[contour]\nlevels = [0.36787944117144233]\n"
        f"[grid]\nnum_x = 48\nnum_z = 24\n[output]\ncsv = '{tmp_path / 'c.csv'}'\n")
    code, out, err = run(capsys, "phase", scene, "--no-progress")
    assert code == 0, err
    rows = list(csv.reader((tmp_path / "c.csv").read_text().splitlines()))[1:]
    assert len(rows) == 3  # one crossing per L
    v_r = np.array([float(r[2]) for r in rows])
    L = np.array([float(r[4]) for r in rows])
    lam, pe = segjax.dimensionless(1e-3, 2e-3, segjax.flow_rate_from_rise_velocity(v_r, L), L)
    np.testing.assert_allclose(segjax.intensity(lam, pe, grid=SMALL, warn=False),
                               math.exp(-1), atol=1e-4)
    assert np.all(np.diff(v_r) > 0)  # a longer heap needs a faster fill to stay mixed
    # The options override the scene: another level.
    code, out, _ = run(capsys, "phase", scene, "--level", "0.2", "--csv", tmp_path / "d.csv")
    assert code == 0 and "I_d = 0.2:" in out


PHASE_BAD = [
    (["phase", "--y", "L:0.1:1"], 2, ["x axis"]),
    (["phase", "--x", "v_r:1", "--y", "L:0.1:1"], 1, ["NAME:MIN:MAX"]),
    (["phase", "--x", "speed:1:2", "--y", "L:0.1:1", "--d-s", "1", "--d-l", "2"], 1,
     ["axis name", "speed"]),
    (["phase", "--x", "v_r:2:1", "--y", "L:0.1:1", "--d-s", "1", "--d-l", "2"], 1,
     ["min < max"]),
    (["phase", "--x", "v_r:1:2:1", "--y", "L:0.1:1", "--d-s", "1", "--d-l", "2"], 1, ["num"]),
    (["phase", "--x", "v_r:1:2:4:cubic", "--y", "L:0.1:1", "--d-s", "1", "--d-l", "2"], 1,
     ["scale"]),
    (["phase", "--x", "v_r:1in:2:4", "--y", "L:0.1:1", "--d-s", "1", "--d-l", "2"], 1,
     ["unknown unit"]),
    (["phase", "--x", "v_r:1:2", "--y", "L:0.1:1", "--d-s", "1"], 1, ["d_s", "d_l"]),
    (["phase", "--x", "v_r:1:2", "--y", "L:0.1:1", "--d-s", "1", "--d-l", "2", "--L", "1"], 1,
     ["L"]),
    (["phase", "/nonexistent/scene.toml"], 1, ["/nonexistent/scene.toml"]),
]


@needs_phase
@pytest.mark.parametrize("argv, code, words", PHASE_BAD, ids=lambda v: " ".join(v)
                         if isinstance(v, list) else None)
def test_phase_bad_input(capsys, argv, code, words):
    _assert_one_line_error(capsys, argv, code, words)


def test_phase_scene_grid_table_takes_every_field_of_the_grid(capsys, tmp_path):
    """A scene's [grid] table sets any field of ``segjax.Grid`` that ``--grid`` takes, as TOML
    values: the map's CSV is the library's on that grid, ``--grid`` on the command line wins
    over the scene, and a value of the wrong type, a name or combination that Grid refuses, or
    an unknown key, is one error line naming the table and the field."""
    from segjax._cli.common import grid_from
    from segjax._cli.main import build_parser
    from segjax._cli.phase import _settings

    scene, csv_path = tmp_path / "scene.toml", tmp_path / "map.csv"
    body = ("[x]\nname = 'lam'\nmin = 0.83\nmax = 3\nnum = 2\n"
            "[y]\nname = 'pe'\nmin = 19.4\nmax = 30\nnum = 2\n"
            "[grid]\nnum_x = 48\nnum_z = 24\n")
    scene.write_text(body + "scheme = 'backward_euler'\ngrading = 'uniform'\n"
                            "bound_tolerance = 1e-6\nretry_iterations = 'none'\n")
    grid = segjax.Grid(num_x=48, num_z=24, scheme="backward_euler", grading="uniform",
                       bound_tolerance=1e-6, retry_iterations=None)
    args = build_parser().parse_args(["phase", str(scene)])
    _settings(args)
    assert grid_from(args) == grid
    args = build_parser().parse_args(["phase", str(scene), "--grid", "scheme=crank_nicolson"])
    _settings(args)
    assert grid_from(args) == dataclasses.replace(grid, scheme="crank_nicolson")
    code, _, err = run(capsys, "phase", scene, "--csv", csv_path, "--no-progress")
    assert code == 0, err
    rows = np.array([[float(v) for v in r[2:5]]
                     for r in csv.reader(csv_path.read_text().splitlines()[1:])])
    assert rows.shape == (4, 3)
    expected = segjax.intensity(rows[:, 0], rows[:, 1], grid=grid, warn=False)
    np.testing.assert_allclose(rows[:, 2], expected, rtol=0, atol=1e-12)
    default = segjax.intensity(rows[:, 0], rows[:, 1], grid=segjax.Grid(num_x=48, num_z=24),
                               warn=False)
    assert np.max(np.abs(expected - default)) > 1e-4  # the scene's fields mattered
    for extra, words in (("scheme = 3\n", ["[grid]", "scheme", "a name"]),
                         ("newton_iterations = 2.5\n", ["[grid]", "newton_iterations",
                                                         "whole number"]),
                         ("scheme = 'rk4'\n", ["[grid]", "scheme", "rk4"]),
                         ("schema = 'backward_euler'\n", ["[grid]", "'schema'", "scheme"])):
        scene.write_text(body + extra)
        code, _, err = run(capsys, "phase", scene, "--no-progress")
        assert code == 1 and all(w in err for w in words), (extra, err)
        assert len(err.strip().splitlines()) == 1, err


def test_phase_map_picture_centres_cells_on_the_points_and_hatches_the_unresolved():
    """The PNG's cells: each map point in the middle of its cell (the geometric middle on a
    log axis, where matplotlib's own edges were arithmetic middles, the first one negative),
    the axes ending at the outer edges; every point that is not resolved hatched, and counted
    in the title; log-axis labels plain numbers."""
    from segjax._cli.phase import map_figure
    from segjax._phase import phase_map
    from segjax.plotting import cell_edges

    m = phase_map("lam", np.array([0.3, 30.0]), "pe", np.array([10.0, 1000.0]), grid=SMALL,
                  progress=False)
    resolved = np.asarray(m.resolved)
    assert resolved.any() and not resolved.all()
    figure = map_figure(m, [], log=(True, True))
    ax = figure.axes[0]
    hatched = [c for c in ax.collections if c.get_hatch()]
    assert len(hatched) == 1 and len(hatched[0].get_paths()) == int((~resolved).sum())
    assert f"{int((~resolved).sum())} of 4" in ax.get_title()
    assert "conservative" not in ax.get_title()
    # On Grid.stiff() (--stiff) the title says that its status is conservative.
    stiff = dataclasses.replace(m, setup=dataclasses.replace(m.setup, grid=segjax.Grid.stiff()))
    title = map_figure(stiff, [], log=(True, True)).axes[0].get_title()
    assert "Grid.stiff()'s status is conservative" in title and "--refine" in title
    for path, (j, i) in zip(hatched[0].get_paths(), np.argwhere(~resolved), strict=True):
        box = path.get_extents()  # each hatched cell is the cell of its point
        assert np.sqrt(box.x0 * box.x1) == pytest.approx(float(m.x[i]), rel=1e-12)
        assert np.sqrt(box.y0 * box.y1) == pytest.approx(float(m.y[j]), rel=1e-12)
    np.testing.assert_allclose(ax.get_xlim(), cell_edges(np.asarray(m.x), log=True)[[0, -1]])
    # Two values on a linear axis are drawn linear (their one ratio is not a log spacing).
    linear = map_figure(m, [], log=(False, True)).axes[0]
    assert linear.get_xscale() == "linear" and linear.get_yscale() == "log"
    np.testing.assert_allclose(linear.get_xlim(), cell_edges(np.asarray(m.x))[[0, -1]])
    assert ax.xaxis.get_major_formatter()(10.0) == "10"
    ax.xaxis.get_minor_formatter().set_locs([3.0])
    assert "10^" not in ax.xaxis.get_minor_formatter()(3.0)
    # A contour's points that are not resolved are marked, in the legend too.
    contour = segjax.intensity_contour(m, 0.9, along="x")
    loose = ~np.asarray(contour.resolved, bool)
    assert loose.any()
    ax = map_figure(m, [contour], log=(True, True)).axes[0]
    marked = [line for line in ax.get_lines() if "not resolved" in line.get_label()]
    assert len(marked) == 1 and len(marked[0].get_xdata()) == int(loose.sum())
    # Every contour is drawn, beyond the palette's five colours too (a sixth one was dropped
    # when the colours ran out), each with a dark outline (white on yellow cells).
    from matplotlib import colors, patheffects

    many = [contour._replace(level=level)
            for level in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7)]
    ax = map_figure(m, many, log=(True, True)).axes[0]
    drawn = [line for line in ax.get_lines()
             if line.get_label().startswith("$I_d$") and "not resolved" not in line.get_label()]
    assert [line.get_label() for line in drawn] == [f"$I_d$ = {c.level:.3g}" for c in many]
    for line in drawn:
        (stroke,) = line.get_path_effects()
        assert isinstance(stroke, patheffects.withStroke)
        assert colors.to_rgb(stroke._gc["foreground"]) == (0.0, 0.0, 0.0)
    # A level the map never crosses is named in the legend as such, with no line drawn (it
    # had an entry that looked like a contour).
    empty = np.array([])
    missing = contour._replace(level=0.999, x=empty, y=empty, intensity=empty,
                               resolved=empty.astype(bool), converged=empty.astype(bool))
    ax = map_figure(m, [contour, missing], log=(True, True)).axes[0]
    (entry,) = [line for line in ax.get_lines() if "0.999" in line.get_label()]
    assert entry.get_label() == "$I_d$ = 0.999: not crossed" and not len(entry.get_xdata())
    assert "$I_d$ = 0.999: not crossed" in [t.get_text() for t in ax.get_legend().get_texts()]


@needs_phase
def test_phase_bad_scene_file(capsys, tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text("[x\nname = 'v_r'\n")
    code, _, err = run(capsys, "phase", broken)
    assert code == 1 and "broken.toml" in err and "TOML" in err
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[axes]\nname = 'v_r'\n")
    code, _, err = run(capsys, "phase", unknown)
    assert code == 1 and "'axes'" in err


# -- fit ------------------------------------------------------------------------------------
FITS = Path(__file__).resolve().parents[1] / "fits" / "data"
needs_fitting = pytest.mark.skipif(not (have("segjax.fitting") and FITS.is_dir()),
                                   reason="segjax.fitting or fits/data not there yet")


def _copy_set(name, folder):
    import shutil

    source = next(FITS.rglob(f"{name}.json"))
    folder.mkdir(exist_ok=True)
    for path in (source, source.with_suffix(".csv")):
        if path.exists():
            shutil.copy(path, folder / path.name)
    return folder / source.name


FIT_GRID = [*GRID, "--no-safeguard", "--max-steps", "30", "--no-progress"]


def _deposits(tmp_path):
    data = tmp_path / "data"
    for name in ("fig7a_deposit_1_1.5mm", "fig7b_deposit_1_2mm"):
        _copy_set(name, data)
    return data


@needs_fitting
def test_fit_writes_a_report_and_names_the_degeneracy(capsys, tmp_path):
    """Deposits only: one warning line names the undetermined combination, ≈ (2, 1, 0, 3, 0)/√14
    in (log C_S, log C_δ, log β_δ, log C_D, log β_D); the report is written, never replaced."""
    data, out = _deposits(tmp_path), tmp_path / "report"
    code, stdout, err = run(capsys, "fit", data, "--out", out, *FIT_GRID)
    assert code == 0, err
    warning = [line for line in err.splitlines() if "undetermined" in line]
    assert len(warning) == 1 and warning[0].startswith("segjax: warning: ")
    record = json.loads((out / "fit_report.json").read_text())
    assert record["determined"] is False and record["identifiability"]["rank"] == 4
    vectors = np.array(record["identifiability"]["eigenvectors_columns"], dtype=float)
    weakest = vectors[:, 0]  # eigenvalues ascending
    expected = np.array([2.0, 1.0, 0.0, 3.0, 0.0]) / math.sqrt(14.0)
    assert abs(weakest @ expected) > math.cos(math.radians(3.0))
    assert (out / "fit_report.png").read_bytes()[:4] == b"\x89PNG"
    assert "poorly determined" in stdout
    code, _, err = run(capsys, "fit", data, "--out", out)
    assert code == 1 and "exists" in err and "--overwrite" in err


@pytest.mark.slow
@needs_fitting
def test_fit_with_a_constant_held_is_determined(capsys, tmp_path):
    """Holding C_delta removes the ridge: every other constant gets a finite error bar."""
    data, out = _deposits(tmp_path), tmp_path / "report"
    code, _, err = run(capsys, "fit", data, "--out", out, "--fix", "C_delta", *FIT_GRID)
    assert code == 0, err
    record = json.loads((out / "fit_report.json").read_text())
    assert record["determined"] is True and record["constants"]["C_delta"]["fixed"]
    assert record["constants"]["C_delta"]["value"] == segjax.PAPER_CONSTANTS.C_delta
    assert all(c["standard_error"] is not None for c in record["constants"].values())


@needs_fitting
def test_fit_bad_files_one_line(capsys, tmp_path):
    bad = tmp_path / "bad"
    sidecar = _copy_set("fig7b_deposit_1_2mm", bad)
    csv_path = sidecar.with_suffix(".csv")
    lines = csv_path.read_text().splitlines()
    lines[2] = "0.1,abc"
    csv_path.write_text("\n".join(lines) + "\n")
    code, _, err = run(capsys, "fit", bad, "--out", tmp_path / "out")
    assert code == 1
    (line,) = err.strip().splitlines()
    assert line.startswith("segjax: error: ") and "line 3" in line and "abc" in line
    code, _, err = run(capsys, "fit", tmp_path / "nothing-here", "--out", tmp_path / "out")
    assert code == 1 and len(err.strip().splitlines()) == 1
    good = _deposits(tmp_path)
    code, _, err = run(capsys, "fit", good, "--fix", "C_X", "--out", tmp_path / "out")
    assert code == 1 and "C_X" in err and len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "fit", good, "--fix", "C_S=x", "--out", tmp_path / "out")
    assert code == 1 and "C_S=x" in err


def test_phase_help_scene_example_means_what_it_says(tmp_path):
    """The scene file shown in 'segjax phase --help' parses to its stated SI values."""
    import textwrap

    from segjax._cli.main import build_parser
    from segjax._cli.phase import _SCENE_EXAMPLE, _axis_values, _settings

    scene = tmp_path / "scene.toml"
    scene.write_text(textwrap.dedent(_SCENE_EXAMPLE))
    settings = _settings(build_parser().parse_args(["phase", str(scene)]))
    (x_name, x), (y_name, y) = settings["axes"]
    x, y = _axis_values(*x), _axis_values(*y)
    assert (x_name, y_name) == ("v_r", "L")
    np.testing.assert_allclose(x, np.geomspace(1e-4, 0.1, 24), rtol=1e-14)
    np.testing.assert_allclose(y, np.geomspace(0.1, 30.0, 24), rtol=1e-14)
    assert settings["fixed"] == {"d_s": 1e-3, "d_l": 2e-3, "alpha_deg": 24.0}
    assert settings["levels"] == [0.3679, 0.2] and settings["png"] == "fig9.png"


def _kinematic_data(folder):
    """δ, D and |S| sweeps (no march: the sampler compiles in seconds), written as files."""
    from segjax.fitting import synthetic_set, write_observation_set

    rng = np.random.default_rng(4)
    for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "5%")):
        write_observation_set(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                            x=np.geomspace(4e-4, 6e-3, 5), uncertainty=sigma,
                                            rng=rng), folder)
    return folder


POSTERIOR_SIZES = ["--chains", "2", "--draws", "40", "--warmup", "40", "--num-x", "16",
                   "--num-z", "8", "--no-safeguard", "--no-progress"]


@needs_fitting
@pytest.mark.slow  # 46 s; tests/test_posterior.py checks the posterior itself by default
def test_fit_posterior_writes_report_corner_bands_and_diagnostics(capsys, tmp_path):
    pytest.importorskip("blackjax")
    data, out = _kinematic_data(tmp_path / "data"), tmp_path / "report"
    code, stdout, err = run(capsys, "fit", data, "--out", out, "--posterior", *POSTERIOR_SIZES)
    assert code == 0, err
    record = json.loads((out / "posterior_report.json").read_text())
    diagnostics = record["diagnostics"]
    assert len(diagnostics["rhat"]) == 5 and diagnostics["divergences"] >= 0
    # 2 × 40 draws cannot reach 100 effective draws per chain: the check fails, loudly.
    assert not diagnostics["passed"] and "posterior draws fail their checks" in err
    assert "R-hat" in stdout and "ESS bulk" in stdout  # the diagnostics table
    for name in ("C_S", "C_delta", "beta_delta", "C_D", "beta_D"):
        c = record["constants"][name]
        assert c["interval_90"][0] <= c["median"] <= c["interval_90"][1]
        assert c["interval_90"][0] <= c["fit"] <= c["interval_90"][1]  # near-Gaussian here
    case = record["predictive"]["fig7_R2"]["critical_rise_velocity_m_per_s"]
    assert case["interval_90"][0] < case["median"] < case["interval_90"][1]
    for png in ("posterior_corner.png", "posterior_bands.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    code, _, err = run(capsys, "fit", data, "--out", out, "--posterior", *POSTERIOR_SIZES)
    assert code == 1 and "exists" in err  # nothing replaced without --overwrite


@needs_fitting
@pytest.mark.parametrize("option, value, words", [
    ("--chains", "0", "--chains: num_chains must be an integer >= 1; got 0"),
    ("--draws", "1", "--draws: num_samples must be an integer >= 4; got 1"),
    ("--prior-width", "0", "--prior-width: log_width must be a finite number > 0"),
])
def test_fit_posterior_options_are_checked_before_the_fit(capsys, tmp_path, option, value,
                                                          words):
    """They were checked by the sampler, after the fit had written its report, under their
    Python names (num_chains); the corrected rerun then met that report ('exists')."""
    data, out = _kinematic_data(tmp_path / "data"), tmp_path / "out"
    code, _, err = run(capsys, "fit", data, "--out", out, "--posterior", option, value)
    assert code == 1 and words in err
    assert not out.exists()


@needs_fitting
def test_a_fit_beside_an_earlier_posterior_report_says_it_is_not_its_own(capsys, tmp_path):
    """A fit without --posterior into a folder that holds an earlier run's posterior files
    left them beside the new report without a word: the folder read as one run."""
    data, out = _kinematic_data(tmp_path / "data"), tmp_path / "out"
    out.mkdir()
    (out / "posterior_report.json").write_text("{}")
    code, _, err = run(capsys, "fit", data, "--out", out, "--no-progress")
    assert code == 0, err
    assert "posterior_report.json is from an earlier run with --posterior, not from this fit" in err
    assert (out / "posterior_report.json").read_text() == "{}"  # left as it was


@needs_fitting
def test_fit_posterior_without_blackjax_names_the_extra(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "blackjax", None)
    data = _kinematic_data(tmp_path / "data")
    code, _, err = run(capsys, "fit", data, "--out", tmp_path / "out", "--posterior")
    assert code == 1 and "segjax[bayes]" in err
    assert not (tmp_path / "out").exists()  # refused before any work


@pytest.mark.slow  # ~25 s; the posterior command's report is checked by the test above
@needs_fitting
def test_fit_posterior_refits_from_the_fit_not_from_the_paper(capsys, tmp_path, monkeypatch):
    """Without a grid option the posterior is sampled on its own grid, after a refit there:
    that refit starts from the fit just made (itself started from --constants)."""
    pytest.importorskip("blackjax")
    from segjax import fitting

    starts, real_fit = [], fitting.fit

    def spy(*args, **kwargs):
        starts.append(kwargs.get("initial"))
        return real_fit(*args, **kwargs)

    monkeypatch.setattr(fitting, "fit", spy)
    monkeypatch.setattr(fitting, "POSTERIOR_GRID", segjax.Grid(num_x=16, num_z=8,
                                                               safeguard=False))
    data, out = _kinematic_data(tmp_path / "data"), tmp_path / "report"
    guess = "C_S=0.3,C_delta=3.5,beta_delta=0.4,C_D=0.05,beta_D=1.3"
    code, _, err = run(capsys, "fit", data, "--out", out, "--posterior", "--constants", guess,
                       "--chains", "2", "--draws", "20", "--warmup", "20", "--no-progress")
    assert code == 0, err
    assert len(starts) == 2, starts  # the fit, then the refit on the posterior's grid
    assert starts[0].C_delta == 3.5
    fitted = json.loads((out / "fit_report.json").read_text())["constants"]
    np.testing.assert_allclose(np.array(starts[1]), [fitted[n]["value"] for n in
                                                     segjax.CONSTANT_NAMES], rtol=1e-12)


# -- what an audit of the subcommands found --------------------------------------------------
def test_phase_dtype_option_beats_the_scene(capsys, tmp_path):
    """A scene's [grid] dtype = 'float32' beat an explicit --dtype float64 (the option's
    default could not be told from the option given)."""
    scene, a, b = tmp_path / "scene.toml", tmp_path / "a.csv", tmp_path / "b.csv"
    scene.write_text("[x]\nname = 'lam'\nmin = 0.5\nmax = 2\nnum = 2\n"
                     "[y]\nname = 'pe'\nmin = 10\nmax = 40\nnum = 2\n"
                     "[grid]\nnum_x = 48\nnum_z = 24\ndtype = 'float32'\n")
    assert run(capsys, "phase", scene, "--csv", a, "--no-progress")[0] == 0
    assert run(capsys, "phase", scene, "--csv", b, "--dtype", "float64", "--no-progress")[0] == 0
    column = [[float(r["intensity"]) for r in csv.DictReader(p.read_text().splitlines())]
              for p in (a, b)]
    lam, pe = np.meshgrid([0.5, 2.0], [10.0, 40.0])
    np.testing.assert_allclose(column[1], np.ravel(segjax.intensity(lam, pe, grid=SMALL,
                                                                    warn=False)), rtol=1e-14)
    assert np.max(np.abs(np.array(column[0]) - column[1])) > 1e-9  # the scene's float32


def test_solve_says_which_species_and_labels_its_picture(capsys, tmp_path, monkeypatch):
    """A negative --lam solves the large particles; the picture said c_s and the text and
    JSON did not say which species."""
    import matplotlib.axes

    labels, original = [], matplotlib.axes.Axes.set_ylabel

    def record(self, text, *args, **kwargs):
        labels.append(text)
        return original(self, text, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "set_ylabel", record)
    code, out, _ = run(capsys, "solve", "--lam", -1, "--pe", 19.4, "--c0", 0.3, *GRID,
                       "--png", tmp_path / "large.png")
    assert code == 0 and "c0 = 0.3 (large particles)" in out
    assert any("c_l" in text for text in labels) and not any("c_s" in t for t in labels)
    code, out, _ = run(capsys, "solve", "--lam", -1, "--pe", 19.4, "--c0", 0.3, *GRID, "--json")
    assert json.loads(out)["species"] == "large"
    code, out, _ = run(capsys, "solve", "--lam", 1, "--pe", 19.4, *GRID, "--json")
    assert json.loads(out)["species"] == "small"


def test_unresolved_solve_names_refine_and_the_table_where_it_reaches(capsys, tmp_path):
    """An unresolved solve's verdict names --refine; --table only where the table holds the
    condition (the large species through its feed: 1 − 0.95 = 0.05 lies outside [0.1, 0.9])
    and only I_d is asked for (--png draws a field the table does not hold)."""
    def verdict(*extra):
        code, out, _ = run(capsys, "solve", *GRID, *extra)
        assert code == 0
        return next(ln for ln in out.splitlines() if ln.startswith("grid"))

    line = verdict("--lam", 1, "--pe", 300)
    assert "NOT resolved" in line and "--refine re-solves" in line and "--table reads" in line
    for extra in (("--lam", 300, "--pe", 3000), ("--lam", -1, "--pe", 300, "--c0", 0.95),
                  ("--lam", 1, "--pe", 300, "--png", tmp_path / "f.png")):
        line = verdict(*extra)
        assert "NOT resolved" in line and "--refine re-solves" in line
        assert "--table" not in line


def test_solve_on_backward_euler_says_why_it_is_not_resolved(capsys):
    """The reason was empty ('NOT resolved: ; a finer grid resolves it'), and no finer
    backward-Euler grid ever is; the JSON status now carries first_order."""
    code, out, _ = run(capsys, "solve", "--lam", 0.1, "--pe", 1, *GRID, "--grid",
                       "scheme=backward_euler")
    line = next(ln for ln in out.splitlines() if ln.startswith("grid"))
    assert code == 0 and "NOT resolved: every x step is backward Euler" in line
    assert "a finer grid resolves it" not in line
    code, out, _ = run(capsys, "solve", "--lam", 0.1, "--pe", 1, *GRID, "--grid",
                       "scheme=backward_euler", "--json")
    assert json.loads(out)["status"]["first_order"] is True


def test_solve_refine_reports_the_dtype_that_gave_the_value(capsys, monkeypatch):
    """--refine with --dtype float32 printed float32 while the ladder's float64 grids gave
    the value (bitwise the float64 run's). A ladder of two small float64 rungs stands for the
    default one (which took 45 s to climb here)."""
    import segjax._refined

    ladder = (segjax.Grid(num_x=64, num_z=32), segjax.Grid(num_x=128, num_z=64))
    monkeypatch.setattr(segjax._refined, "default_ladder", lambda: ladder)
    code, out, _ = run(capsys, "solve", "--lam", 1, "--pe", 300, "--refine", "--dtype",
                       "float32", "--json")
    record = json.loads(out)
    assert code == 0 and record["grid"]["num_x"] == 128 and record["grid"]["dtype"] == "float64"


@pytest.mark.parametrize("argv, code, words", [
    (["phase", "--x", "lam:0.5:5:3", "--y", "pe:10:100:2", "--png", ""], 1,
     "--png '' names no file"),
    (["phase", "--x", "lam:0.5:5:3", "--y", "pe:10:100:2", "--constants", "C_S=0.5"], 2,
     "has no effect on a (lam, pe) map"),
    (["solve", "--lam", "1", "--pe", "10", "--alpha", "30"], 2,
     "--alpha has no effect with --lam/--pe"),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "0.5", "--rho", "2600"], 2,
     "--rho convert a mass feed"),
    (["solve", "--lam", "1", "--pe", "10", "--png", "/proc/segjax-test.png"], 1,
     "takes no new file"),
])
def test_options_that_did_nothing_or_failed_late_are_refused(capsys, argv, code, words):
    """Each ran without a word (an empty --png wrote nothing; --constants, --alpha and --rho
    changed nothing) or failed only after the work, naming a temporary file."""
    if "/proc/segjax-test.png" in argv and not Path("/proc").is_dir():
        pytest.skip("no /proc")
    got, _, err = run(capsys, *argv)
    assert got == code and words in err, err
    assert len(err.strip().splitlines()) == 1


def test_a_dangling_link_as_output_is_refused_before_the_work(capsys, tmp_path):
    link = tmp_path / "dangling.png"
    link.symlink_to(tmp_path / "missing-target.png")
    code, _, err = run(capsys, "solve", "--lam", 1, "--pe", 10, *GRID, "--png", link)
    assert code == 1 and "is a link to a missing file" in err


def test_scene_constants_must_be_numbers(capsys, tmp_path):
    """[constants] C_S = "0.3,C_D=2" was spliced into a NAME=VALUE list and set C_D = 2."""
    scene = tmp_path / "scene.toml"
    scene.write_text("[x]\nname = 'v_r'\nmin = 0.1\nmax = 10\nnum = 2\n"
                     "[y]\nname = 'L'\nmin = 0.2\nmax = 2\nnum = 2\n"
                     "[fixed]\nd_s = 1\nd_l = 2\n[constants]\nC_S = '0.3,C_D=2'\n"
                     "[grid]\nnum_x = 48\nnum_z = 24\n")
    code, _, err = run(capsys, "phase", scene, "--no-progress")
    assert code == 1 and "scene [constants]: C_S must be a number" in err


def test_a_contour_csv_that_crosses_nothing_says_so(capsys, tmp_path):
    code, _, err = run(capsys, "phase", "--x", "lam:0.5:5:3", "--y", "pe:10:100:2", *GRID,
                       "--level", "0.999", "--csv", tmp_path / "c.csv", "--no-progress")
    assert code == 0
    assert "cross no point of the map" in err and "leave out --level to write the map" in err


@pytest.mark.parametrize("argv, words", [
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--alpha", "95"],
     "--alpha: alpha_deg must be in [0, 90)"),
    (["solve", "--d-s", "1", "--d-l", "2", "--m-dot", "18", "--L", "1", "--solid-fraction",
      "0", "--gap", "9", "--width", "0.4"], "--solid-fraction: f must be in (0, 1]"),
    (["solve", "--d-s", "1", "--d-l", "2", "--L", "0.5", "--v-r", "1e-20"],
     "the condition d_s = 0.001 m, d_l = 0.002 m, q = 4.56773e-24 m²/s, L = 0.5 m gives lam"),
])
def test_errors_name_the_option_or_the_condition_given(capsys, argv, words):
    """They named alpha_deg, f, or a Λ the user never typed."""
    code, _, err = run(capsys, *argv)
    assert code == 1 and words in err, err


def test_a_tiny_intensity_is_not_printed_as_zero(capsys):
    code, out, _ = run(capsys, "solve", "--lam", 1, "--pe", 19.4, "--c0", 1e-9, *GRID)
    line = next(ln for ln in out.splitlines() if ln.startswith("I_d"))
    value = float(line.split("=")[1].split()[0])
    assert code == 0 and 0 < value < 1e-6 and "c0 = 1e-09" in line
    expected = float(segjax.intensity(1.0, 19.4, c0=1e-9, grid=SMALL, warn=False))
    assert value == pytest.approx(expected, rel=1e-3)


def test_a_rise_velocity_far_outside_the_validated_range_warns(capsys):
    """--rho 2.5 meant as g/cm³ gave v_r = 7.4 m/s, without a word."""
    code, _, err = run(capsys, "solve", "--d-s", 1, "--d-l", 2, "--m-dot", 50, "--L", 0.5,
                       "--rho", 2.5, "--solid-fraction", 0.6, "--gap", 9, "--width", 0.5, *GRID)
    assert code == 0 and "rise velocity v_r = q / (L cos α) = 7407.41 mm/s is outside" in err
    code, _, err = run(capsys, "solve", "--d-s", 1, "--d-l", 2, "--v-r", 2, "--L", 0.5, *GRID)
    assert code == 0 and "unit slip" not in err


@pytest.mark.parametrize("spec", ["", ","])
def test_empty_constants_are_refused(capsys, spec):
    """'' was read as the current folder ('is a folder'), ',' as the paper's constants."""
    code, _, err = run(capsys, "solve", "--d-s", 1, "--d-l", 2, "--v-r", 1, "--L", 0.5,
                       "--constants", spec, *GRID)
    assert code == 1 and "gives no constant" in err


def test_a_scene_feed_outside_the_unit_interval_names_the_scene(capsys, tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text("c0 = 1.0\n[x]\nname = 'lam'\nmin = 0.5\nmax = 2\nnum = 2\n"
                     "[y]\nname = 'pe'\nmin = 10\nmax = 40\nnum = 2\n")
    code, _, err = run(capsys, "phase", scene)
    assert code == 1 and f"{scene}: c0 must be in (0, 1)" in err


@pytest.mark.parametrize("command", [
    ["phase", "--x", "lam:0.5:1:2", "--y", "pe:5:10:2", "--no-progress"],
    ["solve", "--lam", "1", "--pe", "10"],
], ids=["phase", "solve"])
def test_refine_names_the_first_grid_settings_its_ladder_does_not_take(capsys, command):
    """--refine with --dtype float32, --no-safeguard or --grid fields re-solved its points on
    the ladder's float64, safeguarded Grid.stiff() grids without a word (the phase map's
    refinement line names only the ladder's sizes)."""
    code, _, err = run(capsys, *command, "--refine", "--dtype", "float32", "--no-safeguard",
                       "--grid", "grading=cosine")
    assert code == 0
    assert "dtype=float32, grading=cosine, safeguard=False apply to the first grid only" in err
    code, _, err = run(capsys, *command, "--refine")
    assert code == 0 and "first grid only" not in err


def _table_data(tmp_path) -> Path:
    """A folder of the shipped data files the table can fit: I_d, δ, D and |S| (no deposit)."""
    data = tmp_path / "data"
    data.mkdir()
    for path in (Path(__file__).resolve().parents[1] / "fits" / "data").rglob("*"):
        if path.is_file() and "deposit" not in path.name:
            (data / path.name).write_bytes(path.read_bytes())
    return data


def test_fit_table_fits_intensity_and_kinematic_data_off_the_table(tmp_path, capsys):
    """``segjax fit --table`` on the shipped I_d, δ, D and |S| files: the report says the
    model was the table, and its constants are those of ``fit(grid="table")``."""
    data = _table_data(tmp_path)
    code, out, err = run(capsys, "fit", data, "--table", "--out", tmp_path / "out",
                         "--no-progress")
    assert code == 0, err
    assert "tabulated intensity" in out
    report = json.loads((tmp_path / "out" / "fit_report.json").read_text())
    assert report["fit"]["grid"]["kind"] == "tabulated_intensity"
    expected = segjax.fit(segjax.load_observations(data), grid="table", progress=False)
    for name in segjax.CONSTANT_NAMES:
        assert report["constants"][name]["value"] == pytest.approx(
            getattr(expected.constants, name), rel=1e-9)
    code, out, err = run(capsys, "fit", Path(__file__).resolve().parents[1] / "fits" / "data",
                         "--table", "--out", tmp_path / "refused")
    assert code == 1 and "Traceback" not in err
    assert "grid='table'" in err and "fig3_deposit" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "refused").exists()


def test_phase_table_reads_the_table_inside_its_domain_and_solves_outside(capsys, tmp_path):
    """``segjax phase --table``: the CSV's in-domain points come off the table (grid 'table',
    the library's ``tabulated_intensity``), the others are solved on the map's grid as without
    it; the summary counts them; refinement below the table's accuracy is one error line."""
    csv = tmp_path / "map.csv"
    code, out, err = run(capsys, "phase", "--x", "lam:1e-3:1e3:6", "--y", "pe:0.1:1e4:6",
                         *GRID, "--table", "--csv", csv,
                         "--no-progress")
    assert code == 0, err
    assert "off the table: 16 of 36 points" in out and "solved on 48 × 24" in out
    rows = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding="utf-8")
    read = rows["grid"] == "table"
    inside = (rows["lam"] >= 1e-2) & (rows["lam"] <= 1e2) & (rows["pe"] >= 1) & (rows["pe"] <= 1e3)
    np.testing.assert_array_equal(read, inside)
    np.testing.assert_allclose(rows["intensity"][read],
                               segjax.tabulated_intensity(rows["lam"][read], rows["pe"][read]),
                               rtol=0, atol=1e-15)
    solved = segjax.intensity(rows["lam"][~read], rows["pe"][~read], warn=False,
                              grid=segjax.Grid(num_x=48, num_z=24))
    np.testing.assert_allclose(rows["intensity"][~read], solved, rtol=1e-12, atol=1e-15)
    assert rows["resolved"][read].all()
    code, out, err = run(capsys, "phase", "--x", "lam:0.1:10:3", "--y", "pe:1:100:3",
                         "--table", "--refine", "--tolerance", "1e-4", "--no-progress")
    assert code == 1 and "--tolerance 0.0001" in err and "leave out --table" in err
    assert len(err.strip().splitlines()) == 1


def test_phase_summary_counts_the_unresolved_and_names_the_table_where_it_reaches(capsys,
                                                                                    tmp_path):
    """Without --table or --refine the summary counts the unresolved points, names --refine,
    and --table with the count of them inside the table's domain (Λ ∈ [1e-2, 1e2],
    Pe ∈ [1, 1e3]; counted here from the map's CSV). With --table the line goes."""
    csv = tmp_path / "map.csv"
    argv = ["phase", "--x", "lam:1e-3:1e3:6", "--y", "pe:0.1:1e4:6", *GRID, "--no-progress"]
    code, out, err = run(capsys, *argv, "--csv", csv)
    assert code == 0, err
    rows = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding="utf-8")
    unresolved = ~rows["resolved"]
    inside = (rows["lam"] >= 1e-2) & (rows["lam"] <= 1e2) & (rows["pe"] >= 1) & (rows["pe"] <= 1e3)
    assert 0 < np.sum(unresolved & inside) < np.sum(unresolved)
    line = next(ln for ln in out.splitlines() if ln.startswith("unresolved at"))
    assert line.startswith(f"unresolved at {np.sum(unresolved)} points") and "--refine" in line
    assert f"at the {np.sum(unresolved & inside)} of them inside its domain" in line
    code, table_out, _ = run(capsys, *argv, "--table")
    assert code == 0 and "unresolved at" not in table_out
    code, out, _ = run(capsys, "phase", "--x", "lam:1e2:1e3:2", "--y", "pe:1e4:1e5:2", *GRID,
                       "--no-progress")
    line = next(ln for ln in out.splitlines() if ln.startswith("unresolved at"))
    assert "--table" not in line


@pytest.mark.slow  # 45 s; the posterior on the table is checked by tests/test_fit_table.py
def test_fit_table_posterior_samples_on_the_table(tmp_path, capsys):
    """``segjax fit --table --posterior``: the sampler runs on the fit's table (the report
    names it), and its I_d and v_r* draws at the paper's Fig. 7 cases come off the table."""
    pytest.importorskip("blackjax")
    data = _table_data(tmp_path)
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, "fit", data, "--table", "--posterior", "--chains", "2",
                         "--draws", "100", "--warmup", "100", "--out", out_dir, "--no-progress")
    assert code == 0, err
    report = json.loads((out_dir / "posterior_report.json").read_text())
    assert report["grid"]["kind"] == "tabulated_intensity"
    assert "tabulated intensity" in report["summary"]
    cases = report["predictive"]
    assert cases and all(isinstance(case, dict) for case in cases.values())
    for case in cases.values():
        low, high = case["I_d"]["interval_90"]
        assert low <= case["I_d"]["median"] <= high
        rate = case["critical_rise_velocity_m_per_s"]
        assert rate["interval_90"][0] < rate["median"] < rate["interval_90"][1]


def test_solve_table_prints_the_tables_value_and_refuses_what_it_cannot_do(capsys):
    """``segjax solve --table``: I_d is the library's ``tabulated_intensity`` (a physical
    condition through the scaling laws, and the large species through its feed); outside the
    table, and with options that need a solve, one error line."""
    code, out, err = run(capsys, "solve", "--d-s", "1", "--d-l", "2", "--v-r", "1.8", "--L",
                         "0.5", "--table", "--json")
    assert code == 0, err
    record = json.loads(out)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, record["q"], 0.5)
    assert record["intensity"] == pytest.approx(float(segjax.tabulated_intensity(lam, pe)),
                                                abs=1e-15)
    assert record["model"]["kind"] == "tabulated_intensity" and "grid" not in record
    code, out, err = run(capsys, "solve", "--lam", "-1", "--pe", "300", "--c0", "0.3",
                         "--table", "--json")
    assert code == 0, err
    assert json.loads(out)["intensity"] == pytest.approx(
        float(segjax.tabulated_intensity(1.0, 300.0, c0=0.7)), abs=1e-15)
    for argv, exit_code, words in (
            (["--lam", "1", "--pe", "3000", "--table"], 1, ["pe", "3000", "leave out --table"]),
            (["--lam", "1", "--pe", "30", "--table", "--refine"], 2, ["--table", "--refine"]),
            (["--lam", "1", "--pe", "30", "--table", "--num-x", "20"], 2, ["grid option"])):
        code, out, err = run(capsys, "solve", *argv)
        assert code == exit_code and len(err.strip().splitlines()) == 1, err
        assert all(word in err for word in words), err


def test_scene_with_a_byte_order_mark_and_a_percent_solid_fraction(capsys, tmp_path):
    """A scene saved with a UTF-8 byte-order mark reads as without it; --solid-fraction takes
    a percentage as the data files do; a dimensionless axis's range message ends cleanly."""
    text = ('[x]\nname = "lam"\nmin = 0.1\nmax = 1\nnum = 2\n[y]\nname = "pe"\nmin = 1\n'
            'max = 10\nnum = 2\n[grid]\nnum_x = 24\nnum_z = 12\n')
    plain, marked = tmp_path / "plain.toml", tmp_path / "marked.toml"
    plain.write_text(text, encoding="utf-8")
    marked.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    outputs = []
    for scene in (plain, marked):
        code, out, err = run(capsys, "phase", scene, "--no-progress")
        assert code == 0, err
        outputs.append(out)
    assert outputs[0] == outputs[1]
    condition = ["solve", "--d-s", "1mm", "--d-l", "2mm", "--m-dot", "18.4", "--gap", "9mm",
                 "--width", "0.44", "--L", "0.44", *GRID, "--json"]
    _, percent, _ = run(capsys, *condition, "--solid-fraction", "60%")
    _, fraction, _ = run(capsys, *condition, "--solid-fraction", "0.6")
    assert json.loads(percent)["intensity"] == json.loads(fraction)["intensity"]
    code, _, err = run(capsys, "phase", "--x", "lam:-1:1:3", "--y", "pe:1:10:3", *GRID,
                       "--no-progress")
    assert code == 1 and "lam values must be in [0, inf); got -1.0" in err
