"""A warm start: JAX's persistent compilation cache in a per-user folder.

Most of the time of a first ``segjax paper`` or ``segjax fit`` goes into XLA compiling the
march, the phase-map chunks and the fit's Jacobian. JAX can keep the compiled executables on
disk and reuse them in the next process with the same shapes, flags and jax version (the key
covers all three, so a stale entry is never used). :func:`enable_compilation_cache` points JAX
at a folder for this; the ``segjax`` command does it by default, the library only when asked.

The folder, in this order:

1. ``path`` passed to :func:`enable_compilation_cache`;
2. the environment variable ``SEGJAX_CACHE_DIR``;
3. the per-user cache folder of the platform, with ``segjax/jax-compilation`` below it:
   ``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux, ``~/Library/Caches`` on macOS,
   ``%LOCALAPPDATA%`` on Windows.

``SEGJAX_COMPILATION_CACHE=0`` (or ``segjax --no-cache ...``) turns it off. The cache only
stores compiled code, never results: a cached and an uncached run compute the same numbers.
Deleting the folder is always safe.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

CACHE_DIR_ENV = "SEGJAX_CACHE_DIR"
"""Environment variable naming the cache folder (overrides the per-user default)."""

CACHE_SWITCH_ENV = "SEGJAX_COMPILATION_CACHE"
"""Environment variable; ``0`` turns the persistent compilation cache off."""

_SWITCH_OFF = {"0", "false", "no", "off"}
_SWITCH_ON = {"1", "true", "yes", "on"}

MIN_COMPILE_SECONDS = 0.0
"""Compilations shorter than this are not stored (JAX's own default is 1 s; the march's
smaller programs compile in 0.1–0.5 s each, and together they are most of a cold start)."""


def default_cache_dir() -> Path:
    """The per-user folder of the compilation cache (see the module docstring)."""
    named = os.environ.get(CACHE_DIR_ENV)
    if named:
        return Path(named).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "segjax" / "jax-compilation"


def cache_enabled_by_environment() -> bool:
    """False when ``SEGJAX_COMPILATION_CACHE`` is ``0``, ``false``, ``no`` or ``off``; True
    for ``1``, ``true``, ``yes``, ``on`` or unset; any other value warns and counts as on."""
    value = os.environ.get(CACHE_SWITCH_ENV, "1").strip().lower()
    if value not in _SWITCH_OFF | _SWITCH_ON:
        warnings.warn(f"{CACHE_SWITCH_ENV}={value!r} is not one of "
                      f"{', '.join(sorted(_SWITCH_OFF | _SWITCH_ON))}; the compilation cache "
                      "stays on", stacklevel=2)
    return value not in _SWITCH_OFF


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep JAX's compiled programs in ``path`` and reuse them in later processes.

    Call it once, best before the first computation (programs compiled earlier in the process
    are not stored). It changes JAX's global configuration for the whole process.

    Args:
        path: the cache folder (created); default :func:`default_cache_dir`.

    Returns:
        The folder in use, or None when ``SEGJAX_COMPILATION_CACHE=0`` turned it off or the
        folder cannot be created (then nothing changes and JAX compiles as usual).
    """
    if path is not None and (not isinstance(path, (str, os.PathLike)) or not str(path).strip()):
        raise ValueError("path must name a folder (a non-empty str or os.PathLike), or be None "
                         f"for the default folder; got {path!r}")
    if not cache_enabled_by_environment():
        return None
    import jax

    folder = Path(path).expanduser() if path is not None else default_cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        warnings.warn(f"the compilation cache folder {str(folder)!r} cannot be used ({error}); "
                      "compiling without a persistent cache", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
