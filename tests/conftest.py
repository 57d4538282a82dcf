"""Test configuration: float64 and strict promotion, as the library's numerics assume; compiled
programs dropped between test modules once the process holds many memory mappings."""

import gc
import os

os.environ.setdefault("MPLBACKEND", "agg")
# The command enables JAX's persistent compilation cache; tests that run it in this process
# must not write into the user's cache folder (tests/test_cache.py turns it on where tested).
os.environ.setdefault("SEGJAX_COMPILATION_CACHE", "0")

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

MAP_COUNT_LIMIT = 20_000
"""Memory mappings of the test process above which the compiled programs are dropped after a
test module. Each compiled solve holds about 220 of them (XLA's CPU code and data; measured:
16 small grids 445 → 3962 mappings, 657 after ``jax.clear_caches()``), and the whole suite in
one process compiles enough to reach Linux's default limit of 65 530 (``vm.max_map_count``)
near its end: there the next compilation crashed the process (SIGSEGV or SIGABRT in
``backend_compile_and_load``)."""


def _map_count() -> int:
    try:
        with open("/proc/self/maps") as maps:
            return sum(1 for _ in maps)
    except OSError:  # no /proc (not Linux): no such limit to keep below
        return 0


@pytest.fixture(autouse=True, scope="module")
def _drop_compiled_programs_when_many():
    yield
    if _map_count() > MAP_COUNT_LIMIT:
        jax.clear_caches()
        gc.collect()
