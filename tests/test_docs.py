"""The documentation: it builds in strict mode, and its examples run and print what they say.

- ``mkdocs build --strict`` (offline, a few seconds): a broken reference, a missing page, or a
  public name without a docstring or missing from the API reference fails the build
  (``docs/hooks.py``). Skipped, saying so, where mkdocs is not installed (the ``test`` extra
  installs it).
- The ``>>>`` examples of the public docstrings and of the documentation pages run as
  doctests; ``docs/api/solver.md`` carries more examples of ``solve`` and ``intensity``.
"""

import doctest
import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

DOCTESTED = [  # (module, function) whose docstring examples run here
    ("segjax._solve", "solve"),
    ("segjax._solve", "intensity"),
    ("segjax._kinematics", "kinematics"),
    ("segjax._kinematics", "dimensionless"),
    ("segjax._phase", "phase_map"),
    ("segjax._critical", "critical_rise_velocity"),
    ("segjax.fitting._optimize", "fit"),
    ("segjax.fitting._data", "load_observations"),
    ("segjax.plotting", "explore"),
    ("segjax.plotting", "cell_edges"),
]
PAGES_WITH_EXAMPLES = sorted(p for p in (ROOT / "docs").rglob("*.md")
                             if ">>>" in p.read_text(encoding="utf-8"))


def _mkdocs(tmp_path, config=ROOT / "mkdocs.yml", cwd=ROOT):
    pytest.importorskip("mkdocs", reason="mkdocs is not installed (pip install -e '.[docs]')")
    pytest.importorskip("mkdocstrings", reason="mkdocstrings is not installed")
    pytest.importorskip("material", reason="mkdocs-material is not installed")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config),
                           "-d", str(tmp_path / "site")], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_docs_build_strict(tmp_path):
    result = _mkdocs(tmp_path)
    assert result.returncode == 0, result.stderr[-4000:]
    assert (tmp_path / "site" / "api" / "solver" / "index.html").is_file()
    page = (tmp_path / "site" / "api" / "solver" / "index.html").read_text(encoding="utf-8")
    assert "segjax.solve" in page and "return_field" in page  # rendered from the docstring


def test_docs_build_fails_on_an_undocumented_public_name(tmp_path):
    """The check can fail: the same site with one ``:::`` entry removed does not build."""
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", copy / "docs")
    for name in ("segjax", "fits", "benchmarks"):
        (copy / name).symlink_to(ROOT / name)
    shutil.copy(ROOT / "mkdocs.yml", copy / "mkdocs.yml")
    page = copy / "docs" / "api" / "kinematics.md"
    page.write_text(page.read_text(encoding="utf-8").replace("::: segjax.GRAVITY\n", ""),
                    encoding="utf-8")
    result = _mkdocs(tmp_path, config=copy / "mkdocs.yml", cwd=copy)
    assert result.returncode != 0
    assert "segjax.GRAVITY is missing from the API reference" in result.stderr


@pytest.mark.parametrize("module, name", DOCTESTED, ids=[n for _, n in DOCTESTED])
def test_docstring_examples(module, name):
    function = getattr(importlib.import_module(module), name)
    tests = doctest.DocTestFinder(recurse=False).find(function, name)
    assert tests and tests[0].examples, f"{module}.{name} has no docstring example"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in tests:
        runner.run(test)
    assert runner.failures == 0, f"{module}.{name}: {runner.failures} example(s) failed"


@pytest.mark.parametrize("page", PAGES_WITH_EXAMPLES,
                         ids=[str(p.relative_to(ROOT)) for p in PAGES_WITH_EXAMPLES])
def test_page_examples(page):
    result = doctest.testfile(str(page), module_relative=False, optionflags=doctest.ELLIPSIS,
                              verbose=False, report=True)
    assert result.attempted > 0
    assert result.failed == 0, f"{page.name}: {result.failed} example(s) failed"


def test_pages_cover_solve_and_intensity():
    text = (ROOT / "docs" / "api" / "solver.md").read_text(encoding="utf-8")
    assert ">>> solution = segjax.solve(" in text and "segjax.intensity(" in text
