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
