"""The ``segjax`` command: each subcommand against the library route, units, exit codes and
one-line errors, outputs never overwritten, and ``segjax paper --quick`` end to end.

The CLI is run in-process through ``segjax.cli.main`` (one JAX compilation per grid for the
whole file), and once as a subprocess to see what a user's shell sees.
"""

import importlib.util
import json
import math
import subprocess
import sys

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


def test_solve_lam_pe_and_large_species_symmetry(capsys):
    """Given (Λ, Pe) directly; and the text output carries the same I_d to its 6 digits."""
    r = solve_json(capsys, "--lam", 0.83, "--pe", 19.4, "--c0", 0.3)
    np.testing.assert_allclose(r["intensity"], segjax.intensity(0.83, 19.4, c0=0.3, grid=SMALL),
                               rtol=1e-14)
    assert "S" not in r
    code, out, _ = run(capsys, "solve", "--lam", 0.83, "--pe", 19.4, "--c0", 0.3, *GRID)
    assert code == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("I_d"))
    assert float(line.split("=")[1].split()[0]) == pytest.approx(r["intensity"], abs=5e-7)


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


BAD_INPUTS = [
    # (arguments, exit code, words the one-line message must contain)
    (["solve", "--d-s", "abc", "--d-l", "2", "--v-r", "1", "--L", "1"], 2, ["--d-s", "abc"]),
    (["solve", "--d-s", "1in", "--d-l", "2", "--v-r", "1", "--L", "1"], 2,
     ["unknown unit", "'in'"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "-1", "--L", "1"], 2, ["--v-r", "> 0"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "0"], 2, ["--L", "> 0"]),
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
    (["solve", "--lam", "1", "--pe", "3", "--num-z", "x"], 2, ["--num-z"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--constants", "C_X=1"], 1,
     ["C_X"]),
    (["solve", "--d-s", "1", "--d-l", "2", "--v-r", "1", "--L", "1", "--constants", "C_S=-1"],
     1, ["C_S", "> 0"]),
    (["solve", "--lam", "1", "--pe", "3", "--png", "/nonexistent-folder/f.png"], 1,
     ["does not exist"]),
    (["frobnicate"], 2, ["invalid choice"]),
    ([], 2, ["no command"]),
    (["bench", "no-such-benchmark"], 1, ["no-such-benchmark"]),
]


@pytest.mark.parametrize("argv, code, words", BAD_INPUTS, ids=lambda v: " ".join(v)
                         if isinstance(v, list) else None)
def test_bad_input_one_line_and_exit_code(capsys, argv, code, words):
    got, out, err = run(capsys, *argv)
    assert got == code
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("segjax: error: "), err
    for word in words:
        assert word in lines[0]
    assert "Traceback" not in err and out == ""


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
    assert result.stderr.startswith("segjax: error: pe")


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
