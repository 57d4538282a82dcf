"""Test configuration: float64 and strict promotion, as the library's numerics assume."""

import os

os.environ.setdefault("MPLBACKEND", "agg")
# The command enables JAX's persistent compilation cache; tests that run it in this process
# must not write into the user's cache folder (tests/test_cache.py turns it on where tested).
os.environ.setdefault("SEGJAX_COMPILATION_CACHE", "0")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")


import gc  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _fresh_caches_per_module():
    """JAX's compiled-function caches emptied after each test module. Every module compiles
    its own grids; what the earlier modules left behind made the later ones slower (measured:
    tests/test_phase.py and tests/test_refine.py, then the batched-gradient test of
    tests/test_solver.py: 21 s after them, 9.5 s with the caches emptied between modules)."""
    yield
    jax.clear_caches()
    gc.collect()
