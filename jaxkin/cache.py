"""Compile once per machine: JAX's persistent compilation cache in a user cache directory.

A jitted jaxkin program (FK of a robot, a batched IK solve) takes seconds to compile and, by
default, is compiled again in every new Python process. JAX can store the compiled
executables on disk and load them instead of compiling; `enable_compilation_cache` turns that
on with settings that suit kinematics (every program is kept, however quick its compile):

    import jaxkin
    jaxkin.enable_compilation_cache()          # before the first jit call of the script

The ``jaxkin`` command line does this by default (``--no-cache`` or ``JAXKIN_NO_CACHE=1`` opt
out). Tracing still happens in every process; only XLA's compilation is skipped.

The directory is, in order: the ``path`` argument, ``$JAXKIN_CACHE_DIR``,
``$XDG_CACHE_HOME/jaxkin/xla``, ``~/.cache/jaxkin/xla``. It is created private to the user
(mode 0700): JAX loads executables from it, so whoever can write to it can run code as you.
Delete it at any time; entries are keyed by the program, the JAX/jaxlib version, the device
and the compiler flags, so stale ones are never loaded by mistake.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DISABLE_ENV", "default_cache_dir", "enable_compilation_cache"]

DISABLE_ENV = "JAXKIN_NO_CACHE"
"""Environment variable: set to 1 to keep the ``jaxkin`` command from using the cache."""


def default_cache_dir() -> Path:
    """The directory `enable_compilation_cache()` uses when given no path (module docstring)."""
    explicit = os.environ.get("JAXKIN_CACHE_DIR")
    if explicit:
        return Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "jaxkin" / "xla"


def enable_compilation_cache(
    path: str | os.PathLike | None = None, *, min_compile_time_s: float = 0.0
) -> Path:
    """Turn on JAX's persistent compilation cache for this process.

    Sets ``jax_compilation_cache_dir`` and lowers ``jax_persistent_cache_min_compile_time_secs``
    (JAX's default keeps only programs that took over 1 s to compile; jaxkin's small FK and
    Jacobian programs would never be kept). Call it before the first compilation; calling it
    again with another path switches directories.

    Args:
        path: cache directory (default: `default_cache_dir()`); created if missing.
        min_compile_time_s: programs that compile faster than this are not written.
    Returns:
        The cache directory in use.
    Raises:
        OSError: the directory cannot be created.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    directory = Path(path).expanduser() if path is not None else default_cache_dir()
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    if jax.config.jax_compilation_cache_dir != str(directory):
        compilation_cache.reset_cache()  # a cache opened on another directory is dropped
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return directory
