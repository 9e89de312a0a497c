"""Kernel files (copies of ``src/roughgas/ed_kernel.py`` with one change each) alternating in one process.

Each file is imported as roughgas._edk_<stem> (sharing the package's other modules) and all run
``--time`` time units from speed.py's driven steady state (N = 11025, paper-fig2-rtm0.4) in turn,
``--repeats`` rounds, each timed by the thread's CPU time with the load average, the event counts
and a checksum of the final positions (equal checksums: the same trajectory). The first file is
the base; per file the median and range of the per-round ratios base CPU / file CPU and the
ratio of the smallest CPU times. On the shared host the noise of single runs is large: include an
identical copy of the base as a control (its ratios measure the noise). Used for
benchmarks/ed/session8_alternations.md.

    PYTHONPATH=src nice -n 5 python benchmarks/ed/alternate.py BASE.py VARIANT.py [CONTROL.py] [--time 2] [--repeats 10] [--profile]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from profile import run, split  # noqa: E402
from speed import steady_start  # noqa: E402

from roughgas.scenes import load_scene  # noqa: E402


def load(path: str):
    name = "roughgas._edk_" + Path(path).stem
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("kernels", nargs="+")
    ap.add_argument("--time", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--profile", action="store_true", help="one more run of each with the kernel's cycle profile")
    args = ap.parse_args()
    kerns = {Path(f).stem: load(f) for f in args.kernels}
    _, plan, st = steady_start(load_scene("paper-fig2-rtm0.4"))
    for k in kerns.values():  # compile (or load from the cache) and warm
        run(k, plan, st, 0.2)
    res = {n: [] for n in kerns}
    for r in range(args.repeats):
        for n, k in kerns.items():
            x = run(k, plan, st, args.time)
            res[n].append(x)
            print(r, n, json.dumps({k: x[k] for k in ("cpu_s", "collisions_per_cpu_s", "load1", "final_pos_checksum")}),
                  flush=True)
    base = res[next(iter(kerns))]
    for n, xs in res.items():
        rat = [b["cpu_s"] / x["cpu_s"] for b, x in zip(base, xs)]
        print(n, json.dumps({"median_ratio": float(np.median(rat)), "range": [min(rat), max(rat)],
                             "ratio_of_min_cpu": min(b["cpu_s"] for b in base) / min(x["cpu_s"] for x in xs),
                             "median_collisions_per_cpu_s": float(np.median([x["collisions_per_cpu_s"] for x in xs])),
                             "same_trajectory": len({x["final_pos_checksum"] for x in xs + base}) == 1}))
    if args.profile:
        for n, k in kerns.items():
            if hasattr(k, "PROFILE_NAMES"):
                s = split(run(k, plan, st, args.time, profile=True))
                print(n, {e: (round(v["share"], 3), round(v["ns_per_event"], 1)) for e, v in s.items() if e != "cycles_per_cpu_s"})


if __name__ == "__main__":
    main()
