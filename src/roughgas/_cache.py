"""JAX's persistent compilation cache for the command line.

A CLI run compiles its chunk functions, the mean-field solvers and many small eager kernels
afresh in every process: for the dilute scene (N = 1024, 25 time units) 74 s of an 87 s run
were compilation and 14.5 s the simulation itself. With the cache, a second run of a scene
of the same shapes loads the compiled executables from disk (bit for bit the same program,
so the same results). The library does not switch it on by itself (no hidden global state);
the CLI does, and ``enable_compilation_cache`` does it for a script or notebook.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable naming the cache folder; set it to "off" (or "0", "") to disable.
CACHE_ENV = "ROUGHGAS_COMPILATION_CACHE"


def default_cache_dir() -> Path:
    """$XDG_CACHE_HOME/roughgas/xla (default ~/.cache/roughgas/xla)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "roughgas" / "xla"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``path`` and return the folder used.

    ``path`` None: $ROUGHGAS_COMPILATION_CACHE if set ("off", "0" or "" disable: returns None),
    else a JAX_COMPILATION_CACHE_DIR already set is kept as it is (returned), else
    ``default_cache_dir()``. Every compilation is cached (minimum compile time 0: the small eager
    kernels add up to ~20 s per run). Call it before the first compilation of the process.
    """
    import jax

    if path is None:
        env = os.environ.get(CACHE_ENV)
        if env is not None:
            if env.strip().lower() in ("", "0", "off", "false", "no"):
                return None
            path = env
        elif os.environ.get("JAX_COMPILATION_CACHE_DIR"):
            return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
        else:
            path = default_cache_dir()
    folder = Path(path).expanduser()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        # an unwritable home (a read-only container) only costs the compilations: run without
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
