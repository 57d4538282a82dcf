"""The notebooks and the README, executed: what a newcomer runs must run and say true things.

Each notebook runs top to bottom in a fresh ``python3`` Jupyter kernel (nbclient) of this
interpreter, with ``SEGJAX_QUICK=1`` (small grids) and ``MPLBACKEND=agg``; the numbers it
prints are then checked: mass balance, the c_l = 1 − c_s symmetry, contour accuracy, the
degeneracy direction of a deposits-only fit, the recovered constants, the order of the scheme.
The README's API example is executed too, and its two set-up commands are checked verbatim.
"""

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import segjax

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
SETUP_COMMANDS = (
    "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/segjax paper",
    "python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && .venv/bin/python -m pytest -q",
)


def _kernel_name():
    """'python3' if Jupyter can start it with this interpreter; skip the tests otherwise."""
    pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    try:
        spec = KernelSpecManager().get_kernel_spec("python3")
    except NoSuchKernel:
        pytest.skip("no 'python3' Jupyter kernel: python -m ipykernel install --sys-prefix")
    if spec.argv[0] not in ("python", "python3", sys.executable):
        pytest.skip(f"the 'python3' kernel runs {spec.argv[0]}, not this interpreter")
    return "python3"


def run_notebook(name, monkeypatch) -> str:
    """Execute notebooks/``name`` in a fresh kernel; return its printed text (stdout)."""
    return printed(execute_notebook(name, monkeypatch))


def printed(notebook) -> str:
    """The text an executed notebook printed (stdout)."""
    return "".join(output.get("text", "") for cell in notebook.cells
                   if cell.cell_type == "code" for output in cell.get("outputs", [])
                   if output.get("output_type") == "stream" and output.get("name") == "stdout")


def execute_notebook(name, monkeypatch):
    """Execute notebooks/``name`` in a fresh kernel; return the executed notebook."""
    import nbclient
    import nbformat

    kernel = _kernel_name()
    monkeypatch.setenv("SEGJAX_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "agg")
    notebook = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(notebook, kernel_name=kernel, timeout=600,
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    return notebook


def number_after(text, label):
    """The number that follows ``label`` in ``text``."""
    match = re.search(re.escape(label) + r"\s*([-+0-9.eE]+)", text)
    assert match, f"{label!r} not printed"
    return float(match.group(1))


def test_quickstart(monkeypatch):
    notebook = execute_notebook("01_quickstart.ipynb", monkeypatch)
    text = printed(notebook)
    assert abs(number_after(text, "∫ c(x, −1) dx − c0 =")) <= 1e-12  # mass balance
    assert number_after(text, "max |c_l − (1 − c_s)| =") <= 1e-12  # species symmetry
    lam, pe = segjax.dimensionless(1e-3, 2e-3, 8.2e-4, 0.5)
    np.testing.assert_allclose(number_after(text, "Λ ="), lam, rtol=1e-4)
    np.testing.assert_allclose(number_after(text, "Pe ="), pe, rtol=1e-4)
    # The live explorer: moved to v_r = 10 mm/s from code, it shows the I_d of that heap.
    quick = segjax.Grid(num_x=48, num_z=24)
    q = segjax.flow_rate_from_rise_velocity(10e-3, 0.5)
    expected = float(segjax.intensity(*segjax.dimensionless(1e-3, 2e-3, q, 0.5), grid=quick))
    np.testing.assert_allclose(number_after(text, "explorer at v_r = 10 mm/s: I_d ="),
                               expected, atol=1e-8)
    (shown,) = [cell for cell in notebook.cells if cell.cell_type == "code"
                and cell.source.rstrip().endswith("\nheap")]
    bundle = next(o["data"] for o in shown.outputs if o.get("output_type") == "execute_result")
    assert bundle["image/png"]  # the static fallback travels with the widget
    try:
        import ipywidgets  # noqa: F401
    except ImportError:
        pass
    else:  # the sliders: a widget view in the kernel's output
        assert "application/vnd.jupyter.widget-view+json" in bundle


@pytest.mark.slow  # 17 s; the quickstart notebook stays in the default run
def test_phase_diagrams(monkeypatch):
    text = run_notebook("02_phase_diagrams.ipynb", monkeypatch)
    assert number_after(text, "max |I_d − 1/e| =") <= 1e-4  # contours by root finds
    # the whole plane: every point off the table and resolved; the grid alone is not
    assert "table: 100% read, resolved at 100%" in text
    assert number_after(text, "grid alone: resolved at") < 100
    assert number_after(text, "largest |I_d(grid) − I_d(table)| =") > 1e-3
    rates = [float(v) for v in re.findall(r"mixed above v_r\* = ([0-9.]+) mm/s", text)]
    assert len(rates) >= 3 and all(np.diff(rates) > 0)  # longer heaps need faster filling


@pytest.mark.slow  # 18 s; the fit itself is checked by tests/test_fitting.py by default
@pytest.mark.skipif(not (ROOT / "fits" / "data").is_dir(), reason="no fits/data")
def test_recalibration(monkeypatch):
    pytest.importorskip("segjax.fitting")
    text = run_notebook("03_recalibration.ipynb", monkeypatch)
    assert "IdentifiabilityWarning" in text  # deposits alone: the ridge is reported
    assert number_after(text, "angle to (2, 1, 0, 3, 0)/√14:") < 3.0
    assert "determined: True" in text  # δ, D and |S| break the ridge
    pulls = [float(v) for v in re.findall(r"\(([-+][0-9.]+) σ\)", text)]
    assert len(pulls) == 5 and max(map(abs, pulls)) < 3.0  # the paper's constants recovered
    assert 0.0 < number_after(text, "largest σ(I_d):") < 0.05


@pytest.mark.slow  # 16 s; the orders it prints are tests of tests/test_solver.py
def test_error_vs_runtime(monkeypatch):
    text = run_notebook("04_error_vs_runtime.ipynb", monkeypatch)
    assert 1.7 <= number_after(text, "crank_nicolson: observed order") <= 2.4
    assert 0.7 <= number_after(text, "backward_euler: observed order") <= 1.3
    assert abs(number_after(text, "float32 − float64 on the same grid:")) < 1e-5


# -- the README -----------------------------------------------------------------------------
def _code_blocks(language):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def test_readme_setup_commands_verbatim():
    lines = [line.strip() for block in _code_blocks("bash") for line in block.splitlines()]
    for command in SETUP_COMMANDS:
        assert command in lines
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert SETUP_COMMANDS[1] in ci.splitlines()


def test_readme_api_example_is_true():
    """The ten lines run, and what their comments claim holds."""
    (block,) = _code_blocks("python")
    assert len([line for line in block.splitlines() if line.strip()]) <= 10
    namespace = {}
    exec(compile(block, "README.md", "exec"), namespace)
    solution = namespace["solution"]
    assert np.all(np.diff(np.asarray(solution.intensity)) < 0)  # I_d falls as v_r rises
    np.testing.assert_allclose(np.sum(solution.weights * solution.deposit, -1), 0.5, atol=1e-12)
    q = namespace["q"]
    np.testing.assert_allclose(q, namespace["v_r"] * 0.5 * math.cos(math.radians(24.0)),
                               rtol=1e-14)


@pytest.mark.slow  # 74 s on the 2-core CPU; the posterior module has its own tests
@pytest.mark.skipif(not (ROOT / "fits" / "data").is_dir(), reason="no fits/data")
def test_posterior(monkeypatch):
    pytest.importorskip("blackjax")
    text = run_notebook("05_posterior.ipynb", monkeypatch)
    ratios = [float(v) for v in re.findall(r"ratio ([0-9.]+)", text)]
    assert len(ratios) == 5 and all(0.7 < r < 1.4 for r in ratios)  # posterior ≈ delta method
    median = number_after(text, "v_r* posterior median")
    low, high = (float(v) for v in re.search(
        r"v_r\* delta method [0-9.]+ mm/s, 90% \[([0-9.]+), ([0-9.]+)\]", text).groups())
    assert low < median < high
    row = re.search(r"P\(mixed\) along v_r: \[([^\]]*)\]", text).group(1)
    probability = np.array([float(v) for v in row.split()])
    assert np.all((probability >= 0) & (probability <= 1))
    assert probability[0] < 0.5 < probability[-1]  # slow filling segregates, fast mixes
    assert 0.0 <= number_after(text, "P(mixed) =") <= 1.0
    # beyond the band, on the table: each true constant within 3 posterior sd of the median
    z = [float(v) for v in re.findall(r"\(truth − median\) / sd = ([-+0-9.]+)", text)]
    assert len(z) == 5 and max(map(abs, z)) < 3.0, z
    assert number_after(text, "table v_r* posterior median") > 0
