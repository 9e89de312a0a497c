"""A CLI run twice with one fresh persistent compilation cache (roughgas._cache).

    .venv/bin/python benchmarks/simulator/compile_cache.py [SCENE ...]   # default: dilute demo

Each scene runs `roughgas simulate SCENE` twice in fresh processes sharing a new, empty cache
folder; records the process's wall and user CPU time, the run's own wall_s and compile_s
(meta.json), and whether the two temperatures.csv are byte-identical (a cached executable is
the same program). Writes compile_cache.json / .md.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import machine, markdown_table, save


def run_twice(scene: str) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROUGHGAS_COMPILATION_CACHE=str(Path(tmp) / "cache"))
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        for i in (1, 2):
            out = Path(tmp) / f"run{i}"
            load = os.getloadavg()[0]
            u0 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", "import sys; from roughgas.cli import main; sys.exit(main())", "simulate", scene, "--no-progress", "--out", str(out)],
                           env=env, check=True, capture_output=True)
            wall = time.perf_counter() - t0
            user = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - u0
            meta = json.loads((out / "meta.json").read_text())
            rows.append({"scene": scene, "run": "first (empty cache)" if i == 1 else "second (cached)",
                         "process_wall_s": wall, "process_user_s": user, "run_wall_s": meta["wall_s"],
                         "compile_s": meta["compile_s"], "load": load})
        same = (Path(tmp) / "run1" / "temperatures.csv").read_bytes() == (Path(tmp) / "run2" / "temperatures.csv").read_bytes()
        for r in rows:
            r["identical_csv"] = same
    return rows


def main(argv=None):
    scenes = (argv if argv is not None else sys.argv[1:]) or ["dilute", "demo"]
    rows = [r for s in scenes for r in run_twice(s)]
    cols = [("scene", "scene"), ("run", "run"), ("process_wall_s", "process wall s"),
            ("process_user_s", "process user CPU s"), ("compile_s", "compile s (meta.json)"),
            ("identical_csv", "same temperatures.csv"), ("load", "load")]
    save("compile_cache", {"machine": machine(), "rows": rows}, markdown_table(rows, cols))
    print(markdown_table(rows, cols))


if __name__ == "__main__":
    main()
