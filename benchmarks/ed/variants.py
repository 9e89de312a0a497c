"""Kernel variants tried for speed against this tree's kernel, alternating in one process (variants.json).

Each ``variants/NAME.patch`` is a change of ``src/roughgas/ed_kernel.py`` (a unified diff against
the kernel of the commit recorded in the result: 0d04f1c for variants.json, a9d1521 for
crossing_by_selects in variants_crossing.json; the kept ones are in the kernel since, so run the
script at that commit to repeat a table); the script applies it to a copy of this tree's
kernel, imports the copy as roughgas._ed_kernel_NAME (sharing the package's other modules) and
runs it and the unchanged kernel ("base") in turn from one driven steady state (N = 11025,
phi = 0.34, paper-fig2-rtm0.4: the state of speed.py), ``--time`` time units per run, ``--repeats``
rounds, each run timed by the thread's CPU time with the load average and a checksum of the final
positions (every variant is meant to keep the trajectory: equal checksums). On this shared host
single runs vary by up to 2x; the per-round ratio base CPU / variant CPU (the two runs seconds
apart) and its median over the rounds are the measurement.

    PYTHONPATH=src nice -n 5 python benchmarks/ed/variants.py [--time 2] [--repeats 10]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine  # noqa: E402
from profile import run  # noqa: E402
from speed import steady_start  # noqa: E402

from roughgas import ed_kernel as K  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

HERE = Path(__file__).resolve().parent


def patched_kernel(patch: Path):
    """This tree's ``roughgas.ed_kernel`` with ``patch`` applied, imported as roughgas._ed_kernel_<name>."""
    d = Path(tempfile.mkdtemp(prefix="ed_variant_"))
    f = d / f"_ed_kernel_{patch.stem}.py"
    subprocess.run(["patch", "-s", "-o", str(f), K.__file__, str(patch)], check=True)
    spec = importlib.util.spec_from_file_location(f"roughgas._ed_kernel_{patch.stem}", f)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--time", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--only", nargs="*", help="patch names (default: all of variants/)")
    ap.add_argument("--out", default=str(HERE / "variants.json"))
    args = ap.parse_args()
    patches = sorted((HERE / "variants").glob("*.patch"))
    if args.only:
        patches = [p for p in patches if p.stem in args.only]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()
    kernels = {"base": K} | {p.stem: patched_kernel(p) for p in patches}
    scene = load_scene("paper-fig2-rtm0.4")
    eng, plan, st = steady_start(scene)
    for kern in kernels.values():  # compile (or load from the cache) and warm
        run(kern, plan, st, 0.2)
    runs = {n: [] for n in kernels}
    for r in range(args.repeats):
        for name, kern in kernels.items():
            x = run(kern, plan, st, args.time)
            runs[name].append(x)
            print(r, name, json.dumps({k: x[k] for k in ("cpu_s", "collisions_per_cpu_s", "load1")}), flush=True)
    base = runs["base"]
    summary = {}
    for name, rs in runs.items():
        ratio = [b["cpu_s"] / x["cpu_s"] for b, x in zip(base, rs)]
        summary[name] = dict(median_cpu_s=float(np.median([x["cpu_s"] for x in rs])),
                             min_cpu_s=float(min(x["cpu_s"] for x in rs)),
                             speedup_median=float(np.median(ratio)),
                             speedup_quartiles=[float(np.percentile(ratio, 25)), float(np.percentile(ratio, 75))],
                             same_trajectory=len({x["final_pos_checksum"] for x in rs + base}) == 1)
    result = dict(machine=machine(), kernel_commit=commit, scene=scene.name, N=scene.particles.N, duration=args.time,
                  repeats=args.repeats, summary=summary, runs=runs)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
