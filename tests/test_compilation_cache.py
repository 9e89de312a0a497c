"""roughgas._cache: the CLI's persistent compilation cache (on by default, off on request)."""

import os
import subprocess
import sys

import jax

from roughgas._cache import CACHE_ENV, enable_compilation_cache


def test_off_and_an_existing_jax_cache_leave_the_configuration_alone(monkeypatch, tmp_path):
    before = jax.config.jax_compilation_cache_dir
    for off in ("off", "0", ""):
        monkeypatch.setenv(CACHE_ENV, off)
        assert enable_compilation_cache() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path))
    assert enable_compilation_cache() == tmp_path
    assert jax.config.jax_compilation_cache_dir == before


def test_a_compilation_is_written_to_the_folder_and_read_back(tmp_path):
    # a fresh process (the cache must be configured before its first compilation): the second
    # process finds the first one's executable, i.e. the folder is what JAX reads and writes
    code = ("import sys, jax, jax.numpy as jnp; from roughgas._cache import enable_compilation_cache;"
            "enable_compilation_cache(sys.argv[1]);"
            "print(float(jax.jit(lambda x: jnp.sin(x) * 3.0)(jnp.float64(0.5))))")
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", CACHE_ENV)}
    outs, entries = [], []
    for _ in range(2):
        r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "xla")], env=env, capture_output=True,
                           text=True, check=True)
        outs.append(r.stdout.strip())
        entries.append(sorted(p.name for p in (tmp_path / "xla").iterdir()))
    assert entries[0], "nothing was cached"
    # the second process compiled nothing new (it loaded the first one's entries) and got the
    # same value, 3 sin 0.5 = 1.4382766158126088 (to round-off)
    assert entries[1] == entries[0]
    assert outs[0] == outs[1] and abs(float(outs[0]) - 1.4382766158126088) < 1e-14
