"""DSMC throughput: collisions per second after compilation, single scenes and vmapped batches.

    python benchmarks/engines/throughput.py                 # the current engine: results/throughput.json
    python benchmarks/engines/throughput.py --engine-rev 51ac806 --tag before
    XLA_FLAGS=--xla_cpu_multi_thread_eigen=false python benchmarks/engines/throughput.py --tag after_1thread
    python benchmarks/engines/throughput.py --table         # throughput_table.md from the JSON files

Each configuration runs once to compile, then REPEATS times timed (wall clock and process CPU
time; the best of the repeats is kept, with the 1-minute load average at that moment: the
machine is shared, so CPU time per collision is the steadier number). Scene:
paper-fig2-rtm0.4 (r_n = 0.95, r_t^m = 0.4, mu = 0.5, phi = 0.34) for 10 time units, no
equilibration; collisions counted over all scenes of the batch. ``--engine-rev REV`` loads
src/roughgas/dsmc.py as it was at git revision REV (the pre-change engine) as
``roughgas._dsmc_other``; its rows use its own default dt_factor.

Every engine is recorded by where its source came from, never by a temporary path: a
revision as ``src/roughgas/dsmc.py@<commit>`` with the sha256 of that source, the installed
engine as ``current`` with the checkout's commit and uncommitted src/ files (``machine``).

``--goal [FILE ...]``: the issue-5 metric, info["collisions_per_s"] (collisions over the driven
chunks that did not compile, divided by their wall time) of ``run_batch`` at N = 11025, the
median of GOAL_REPEATS runs, for one scene and (as a separate number) summed over a vmapped
batch of 8; the engines (each REV a git revision whose src/roughgas/dsmc.py is loaded,
"current" the installed one, "sequential"/"ntc" the installed one with that method) run
interleaved in one process so that they see the same machine load:

    python benchmarks/engines/throughput.py --goal 46a5fe2 current --tag 2cores
    taskset -c 0 python benchmarks/engines/throughput.py --goal 46a5fe2 current --tag 1core
    # -> results/throughput_goal_<tag>.json
    python benchmarks/engines/throughput.py --goal ntc sequential --tag methods   # the two methods
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from _machine import machine  # noqa: E402
REPEATS = 3
GOAL_REPEATS = 7
CONFIGS = ((11025, 1), (11025, 8), (1000, 32), (2000, 1))  # (N, batch)


ENGINE_SOURCE = "src/roughgas/dsmc.py"


def _engine(rev, name="_dsmc_other"):
    """(label, module): the installed dsmc (rev None) or ENGINE_SOURCE at git revision ``rev``.

    The label names the source by commit and content hash, so a result file says which code
    it measured on any machine."""
    import roughgas  # noqa: F401  (float64, package context for the relative imports)

    if rev is None:
        from roughgas import dsmc

        return "current", dsmc
    commit = subprocess.run(["git", "rev-parse", "--short", f"{rev}^{{commit}}"], capture_output=True, text=True,
                            cwd=HERE, check=True).stdout.strip()
    source = subprocess.run(["git", "show", f"{commit}:{ENGINE_SOURCE}"], capture_output=True, cwd=HERE,
                            check=True).stdout
    label = f"{ENGINE_SOURCE}@{commit} (sha256 {hashlib.sha256(source).hexdigest()[:16]})"
    with tempfile.NamedTemporaryFile("wb", suffix=".py", delete=False) as f:
        f.write(source)
    spec = importlib.util.spec_from_file_location(f"roughgas.{name}", f.name)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[f"roughgas.{name}"] = mod
    spec.loader.exec_module(mod)
    os.unlink(f.name)
    return label, mod


def measure(rev, tag):
    from roughgas.io import write_json_atomic
    from roughgas.scenes import load_scene

    label, dsmc = _engine(rev)
    rows = []
    for N, B in CONFIGS:
        scenes = [load_scene("paper-fig2-rtm0.4").replace(**{
            "particles.N": N, "protocol.duration": 10.0, "protocol.equilibration_time": 0.0,
            "protocol.seed": s}) for s in range(B)]
        dsmc.run_batch(scenes)
        best = None
        for _ in range(REPEATS):
            w0, c0 = time.perf_counter(), time.process_time()
            res = dsmc.run_batch(scenes)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            coll = sum(int(r.collisions[-1]) for r in res)
            row = {"tag": tag, "engine": label, "N": N, "batch": B, "dt_factor": res[0].info["dt_factor"],
                   "kick_sawtooth": res[0].info.get("kick_sawtooth"), "collisions": coll, "wall_s": wall,
                   "cpu_s": cpu, "collisions_per_s": coll / wall, "collisions_per_cpu_s": coll / cpu,
                   "loadavg": os.getloadavg()[0]}
            if best is None or row["collisions_per_cpu_s"] > best["collisions_per_cpu_s"]:
                best = row
        rows.append(best)
        print(best, flush=True)
    write_json_atomic(HERE / "results" / f"throughput_{tag}.json", {"machine": machine(), "rows": rows})


def goal(revs, tag):
    import statistics

    from roughgas.io import write_json_atomic
    from roughgas.scenes import load_scene

    import functools
    import types

    def entry(i, p):
        if p in ("sequential", "ntc"):  # the installed engine with that method
            return p, types.SimpleNamespace(run_batch=functools.partial(_engine(None)[1].run_batch, method=p))
        return _engine(None if p == "current" else p, f"_dsmc_goal{i}")

    engines = [entry(i, p) for i, p in enumerate(revs)]
    rows = []
    for B in (1, 8):
        scenes = [load_scene("paper-fig2-rtm0.4").replace(**{
            "particles.N": 11025, "protocol.duration": 10.0, "protocol.equilibration_time": 0.0,
            "protocol.seed": s}) for s in range(B)]
        for _, mod in engines:
            mod.run_batch(scenes)  # compile
        rates = {p: [] for p, _ in engines}
        loads = []
        for _ in range(GOAL_REPEATS):
            for p, mod in engines:
                rates[p].append(mod.run_batch(scenes)[0].info["collisions_per_s"])
            loads.append(os.getloadavg()[0])
        for p, _ in engines:
            row = {"engine": p, "N": 11025, "batch": B, "median_collisions_per_s": statistics.median(rates[p]),
                   "runs": rates[p], "loadavg": [min(loads), max(loads)]}
            rows.append(row)
            print(f"{p:30s} batch {B}: median {row['median_collisions_per_s']:.3g} collisions/s "
                  f"(runs {min(rates[p]):.3g}..{max(rates[p]):.3g}; load {min(loads):.1f}-{max(loads):.1f})", flush=True)
    write_json_atomic(HERE / "results" / f"throughput_goal_{tag}.json", {"machine": machine(), "rows": rows})


def table():
    from roughgas.io import write_text_atomic

    rows = []
    for tag in ("before", "after", "before_1thread", "after_1thread"):
        f = HERE / "results" / f"throughput_{tag}.json"
        if f.is_file():
            rows += json.loads(f.read_text())["rows"]
    lines = ["| engine | N | batch | dt_factor | kick_sawtooth | collisions | wall s | collisions/s (wall) | "
             "collisions per CPU s | load avg |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ks = "every step" if r["kick_sawtooth"] is None else f"{r['kick_sawtooth']:g}"
        lines.append(f"| {r['tag']} | {r['N']} | {r['batch']} | {r['dt_factor']:g} | {ks} | {r['collisions']:.3g} | "
                     f"{r['wall_s']:.2f} | {r['collisions_per_s']:.3g} | {r['collisions_per_cpu_s']:.3g} | "
                     f"{r['loadavg']:.1f} |")
    write_text_atomic(HERE / "throughput_table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--engine-rev", default=None, metavar="REV", help="git revision of src/roughgas/dsmc.py")
    ap.add_argument("--tag", default="after")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--goal", nargs="+", metavar="REV", default=None,
                    help="engines: git revisions, 'current', 'sequential' or 'ntc'")
    a = ap.parse_args()
    if a.goal:
        goal(a.goal, a.tag)
    elif a.table:
        table()
    else:
        measure(a.engine_rev, a.tag)


if __name__ == "__main__":
    main()
