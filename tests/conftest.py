"""Shared pytest configuration.

Importing roughgas switches JAX to float64 once for the whole session. Fixtures that compile
(solvers, steppers) live at session or module scope so each compiles once.

XLA compilation is most of the suite's CPU time, and the same computation is compiled in
several processes: the two pytest-xdist workers (the README's ``-n 2``), the CLI and sharding
subprocesses, and separate ``jax.jit`` wrappers of one function. So the session turns on JAX's
persistent compilation cache in a fresh temporary folder (an executable compiled once is
loaded by the others, bit for bit the same program), shared with the workers and subprocesses
through the environment, and removed when the session ends: every run starts cold, so its
time is what CI measures. A JAX_COMPILATION_CACHE_DIR already set is used as it is.
"""

import atexit
import os
import shutil
import tempfile

if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    # before jax is imported: it reads the variable at import (and so do the workers and
    # subprocesses, which inherit it); the process that made the folder removes it at exit
    _cache = tempfile.mkdtemp(prefix="roughgas-test-xla-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)

import pytest  # noqa: E402

import roughgas  # noqa: E402, F401  (x64 on before any test builds an array)

#: Full-size physics runs only with ROUGHGAS_FULL=1; CI runs the same tests at reduced size.
FULL = os.environ.get("ROUGHGAS_FULL") == "1"


@pytest.fixture(scope="session")
def full_size() -> bool:
    return FULL
