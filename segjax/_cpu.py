"""Running on a CPU: all cores, and a choice of XLA's code generation.

By default JAX sees one CPU device, and a batched solve runs on one core (the march's small
array operations are not split across threads). Two settings of XLA, which must be made
before JAX starts its backend, change that:

- ``--xla_force_host_platform_device_count=N`` gives N CPU devices; ``segjax.phase_map``
  then shards its chunks over them, one core each;
- ``--xla_cpu_use_fusion_emitters=false --xla_cpu_prefer_vector_width=512`` selects XLA's
  older loop emitters with wide vectors, which ran an earlier batched march 1.2–1.7× faster on
  one device and 1.1–2.6× on two (``benchmarks/bench_solve.py``, a batch of 1024, the 2-core
  AVX-512 CPU; results agree with the default code to ≤ 1e-15). On the current march they
  no longer pay for most grids: the default grid ran 5–25 % faster without them in the last
  runs of that benchmark, ``Grid.stiff()`` 14 % faster with them (README, "Accuracy and cost").

:func:`configure_cpu` sets both, keeping whatever the user already put in ``XLA_FLAGS``. The
flags are XLA's, checked against the jax versions that ``pyproject.toml`` allows (a test runs
them); the ``segjax`` command line applies them unless ``SEGJAX_CPU_DEFAULTS=0``.
"""

from __future__ import annotations

import os
import warnings

CODEGEN_FLAGS = ("--xla_cpu_use_fusion_emitters=false", "--xla_cpu_prefer_vector_width=512")
"""XLA CPU code-generation flags measured faster for the march (see the module docstring)."""

_DEVICE_COUNT_FLAG = "--xla_force_host_platform_device_count"


def _backends_initialized() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - a jax without the private module
        return True
    return bool(xla_bridge.backends_are_initialized())


def cpu_flags(devices: int | None = None, *, codegen: bool = True, current: str = "") -> str:
    """The ``XLA_FLAGS`` string that :func:`configure_cpu` would set.

    Args:
        devices: number of CPU devices (default: the number of cores, ``os.cpu_count()``).
        codegen: also add :data:`CODEGEN_FLAGS`.
        current: the flags already set; those it names are kept as they are.
    """
    if devices is None:
        devices = os.cpu_count() or 1
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise ValueError(f"devices must be a positive integer; got {devices!r}")
    flags = current.split()
    named = {flag.split("=", 1)[0] for flag in flags}
    wanted = [f"{_DEVICE_COUNT_FLAG}={devices}"] + (list(CODEGEN_FLAGS) if codegen else [])
    flags += [flag for flag in wanted if flag.split("=", 1)[0] not in named]
    return " ".join(flags)


def configure_cpu(devices: int | None = None, *, codegen: bool = True) -> bool:
    """Use all cores (one CPU device each) and, with ``codegen``, XLA's older loop emitters.

    Call it before JAX computes anything (right after ``import segjax``): it sets
    ``XLA_FLAGS`` (see the module docstring), leaving flags that are already set alone.

    Args:
        devices: number of CPU devices (default: the number of cores).
        codegen: also set :data:`CODEGEN_FLAGS`.

    Returns:
        True if the flags were set; False, with a warning, if JAX's backend had already
        started (then nothing changes).
    """
    if not isinstance(codegen, bool):
        raise ValueError(f"codegen must be True or False; got {codegen!r}")
    value = cpu_flags(devices, codegen=codegen, current=os.environ.get("XLA_FLAGS", ""))
    if _backends_initialized():
        warnings.warn("segjax.configure_cpu() called after JAX started its backend; it has no "
                      "effect (call it before the first computation)", stacklevel=2)
        return False
    os.environ["XLA_FLAGS"] = value
    return True
