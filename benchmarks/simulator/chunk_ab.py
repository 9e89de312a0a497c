"""Compiled-chunk speed of the soft-sphere engine at two code versions, in ONE process, alternating.

The peer scenes of ``peer.py`` (N = 11025, phi = 0.34, started at the MF steady temperatures,
1 time unit of smooth equilibration, then driven), run by the engine of revision REV (its ``src``
extracted into a temporary directory as the package ``roughgas_rev``) and by the checked-out tree
(``roughgas``), each through its own ``SoftSphere`` engine. Both equilibrate and drive one sample
(compiling), then the timed rounds alternate: REV drives SAMPLES sample intervals, then the tree
does, ROUNDS times. A shared host's load then hits both alike: the median of the per-round ratios
is the number to read. Each side advances its own state; equal results (the last T_tr to all
digits, the collision count, the window redos after every round) show the same trajectory.

    python benchmarks/simulator/chunk_ab.py [REV] [ROUNDS] [SAMPLES]    # writes chunk_ab.json/.md (~5 min)

Environment: AB_SCENES (default paper-fig3-mu0.5,paper-fig1-rtm-1), AB_MODELS (default
cundall_strack,impulse_ratio). Wall seconds per unit of simulated time of the compiled chunks
(``SoftSphere.drive``: the chunk function and its host checks), compile excluded, and the process
CPU seconds per unit of simulated time (both cores; steadier than wall time on a loaded host).
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import HERE, machine, markdown_table, save

REPO = HERE.parent.parent
SCENES = os.environ.get("AB_SCENES", "paper-fig3-mu0.5,paper-fig1-rtm-1").split(",")
MODELS = os.environ.get("AB_MODELS", "cundall_strack,impulse_ratio").split(",")


def setup(pkg: str, name: str, model: str):
    """(engine, plan, state) of the peer scene in package ``pkg``, equilibrated, one sample driven."""
    mf = importlib.import_module(pkg + ".meanfield")
    scenes = importlib.import_module(pkg + ".scenes")
    output = importlib.import_module(pkg + ".output")
    soft = importlib.import_module(pkg + ".engines._soft")
    scene = scenes.load_scene(name)
    ss = mf.steady_state(output.driven_meanfield_params(scene), "paper")
    scene = scene.replace(**{"protocol.duration": 4.0, "protocol.equilibration_time": 1.0,
                             "protocol.initial_temperature": float(ss.T_tr_eq),
                             "protocol.initial_spin_temperature": float(ss.T_rot_eq),
                             "collision.tangential_model": model})
    eng = soft.SoftSphere()
    plan = eng.prepare([scene])
    st = eng.initial_state(plan)
    for d in plan.equilibration_chunks:
        st = eng.equilibrate(plan, st, d)
    st = eng.switch_on(plan, st)
    st, _ = eng.drive(plan, st, 1)
    return [eng, plan, st]


def main(rev: str = "98536a9", rounds: int = 5, samples: int = 4) -> None:
    rounds, samples = int(rounds), int(samples)
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], capture_output=True, text=True,
                            check=True).stdout.strip()
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "src"], capture_output=True, text=True,
                           check=True).stdout.split("\n")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "src/roughgas"], capture_output=True,
                                 check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        os.rename(Path(tmp) / "src" / "roughgas", Path(tmp) / "roughgas_rev")  # relative imports only
        sys.path.insert(0, tmp)
        for name in SCENES:
            for model in MODELS:
                sides = {"rev": setup("roughgas_rev", name, model), "tree": setup("roughgas", name, model)}
                num = sides["tree"][1].numerics
                sim_t = samples * num.steps_per_sample * num.dt
                per_time = {"rev": [], "tree": []}
                cpu_time = {"rev": [], "tree": []}
                loads, same = [], True
                for _ in range(rounds):
                    last = {}
                    for side in ("rev", "tree"):
                        eng, plan, st = sides[side]
                        t0, c0 = time.perf_counter(), time.process_time()
                        st, obs = eng.drive(plan, st, samples)
                        per_time[side].append((time.perf_counter() - t0) / sim_t)
                        cpu_time[side].append((time.process_time() - c0) / sim_t)
                        sides[side][2] = st
                        last[side] = (repr(float(obs["T_tr"][0, -1])), int(np.asarray(st.z.collisions)[0]),
                                      int(np.asarray(st.z.fallbacks)[0]))
                    loads.append(os.getloadavg()[0])
                    same &= last["rev"] == last["tree"]
                ratios = [a / b for a, b in zip(per_time["rev"], per_time["tree"])]
                cpu_ratios = [a / b for a, b in zip(cpu_time["rev"], cpu_time["tree"])]
                rows.append(dict(scene=name, model=model, N=sides["tree"][1].scenes[0].particles.N, dt=num.dt,
                                 rev_s_per_time=float(np.median(per_time["rev"])),
                                 tree_s_per_time=float(np.median(per_time["tree"])),
                                 speedup=float(np.median(ratios)), speedup_min=min(ratios), speedup_max=max(ratios),
                                 cpu_speedup=float(np.median(cpu_ratios)), cpu_speedup_min=min(cpu_ratios),
                                 cpu_speedup_max=max(cpu_ratios),
                                 rounds=rounds, per_round_rev=per_time["rev"], per_round_tree=per_time["tree"],
                                 cpu_per_round_rev=cpu_time["rev"], cpu_per_round_tree=cpu_time["tree"],
                                 same_trajectory=bool(same), last=last["tree"], load_min=min(loads),
                                 load_max=max(loads)))
                print(rows[-1], flush=True)
    cols = [("scene", "scene"), ("model", "tangential model"), ("rev_s_per_time", f"{commit} wall s / time unit"),
            ("tree_s_per_time", f"{head} wall s / time unit"), ("speedup", "speed-up (median of rounds)"),
            ("speedup_min", "min"), ("speedup_max", "max"),
            ("cpu_speedup", "CPU-second speed-up (median)"), ("cpu_speedup_min", "min"), ("cpu_speedup_max", "max"),
            ("same_trajectory", "same trajectory"),
            ("load_min", "load min"), ("load_max", "load max")]
    table = (f"Compiled chunks of the peer scenes (N = 11025, windowed), {commit} against {head}"
             f"{' + uncommitted src' if any(dirty) else ''}, one process, {rounds} alternating rounds of {samples} "
             f"sample intervals each (medians; 2 shared cores):\n\n" + markdown_table(rows, cols))
    save("chunk_ab", dict(machine=machine(), rev=commit, tree=head, uncommitted_src=[d for d in dirty if d],
                          samples=samples, rows=rows), table)
    print(table)


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
