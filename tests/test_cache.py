"""The warm start: the persistent compilation cache's folder, its off switches, and that a
cached run of the command computes what an uncached one does."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

from segjax import _cache

ROOT = Path(__file__).resolve().parents[1]


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(_cache.CACHE_DIR_ENV, str(tmp_path / "mine"))
    assert _cache.default_cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(_cache.CACHE_DIR_ENV)
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert _cache.default_cache_dir() == tmp_path / "xdg" / "segjax" / "jax-compilation"


@pytest.mark.parametrize("value", ["0", "false", "off", " No "])
def test_switched_off_by_the_environment(monkeypatch, tmp_path, value):
    monkeypatch.setenv(_cache.CACHE_SWITCH_ENV, value)
    before = jax.config.jax_compilation_cache_dir
    assert _cache.enable_compilation_cache(tmp_path / "cache") is None
    assert jax.config.jax_compilation_cache_dir == before
    assert not (tmp_path / "cache").exists()


def test_enable_points_jax_at_the_folder(monkeypatch, tmp_path):
    monkeypatch.delenv(_cache.CACHE_SWITCH_ENV, raising=False)
    before = jax.config.jax_compilation_cache_dir
    try:
        folder = _cache.enable_compilation_cache(tmp_path / "cache")
        assert folder == tmp_path / "cache" and folder.is_dir()
        assert jax.config.jax_compilation_cache_dir == str(folder)
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def _solve(cache: Path, *flags):
    env = dict(os.environ, SEGJAX_CACHE_DIR=str(cache),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop(_cache.CACHE_SWITCH_ENV, None)
    result = subprocess.run([sys.executable, "-m", "segjax", *flags, "solve", "--lam", "0.83",
                             "--pe", "19.4", "--num-x", "24", "--num-z", "12", "--json"],
                            env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


@pytest.mark.slow  # 11 s (three commands); the library's switch is checked above by default
def test_command_writes_the_cache_unless_told_not_to(tmp_path):
    uncached = _solve(tmp_path / "off", "--no-cache")
    assert not (tmp_path / "off").exists()  # --no-cache: nothing read or written
    cold = _solve(tmp_path / "on")
    entries = [p for p in (tmp_path / "on").rglob("*") if p.is_file()]
    assert entries, "the command wrote no compiled program to the cache"
    warm = _solve(tmp_path / "on")
    assert cold == uncached == warm  # the cache holds code, never results
