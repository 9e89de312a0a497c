"""Record, or compare against a recording, the trajectories of short runs of every engine/method.

The engine-contract refactor (issue 11) must leave every trajectory bitwise unchanged for a
fixed seed. ``record OUT.npz`` runs the scenes below on the code on PYTHONPATH and saves the
samples; ``compare REF.npz`` reruns them and reports, per array, whether it is identical
(max |difference| must be exactly 0). Run the recording on the code before the change and the
comparison after it, on the same machine and the same jax/numba versions.

    PYTHONPATH=OLD/src python benchmarks/engines/bitwise.py record ref.npz
    PYTHONPATH=NEW/src python benchmarks/engines/bitwise.py compare ref.npz [result.json]

Recorded for the engine contract (issue 11): results/bitwise_reference_a44ed35.npz from the
code at a44ed35 (before roughgas.engines), results/bitwise.json the comparison of the code
after it (41 of 41 arrays identical).
"""

from __future__ import annotations

import json
import sys

import numpy as np

SCENE = """
[particles]
N = {N}
area_fraction = 0.2
[collision]
normal_restitution = 0.9
max_tangential_restitution = 0.4
friction = 0.5
[protocol]
equilibration_time = 0.5
duration = 2.0
sample_interval = 0.05
seed = {seed}
[numerics]
steps_per_contact = 10
"""


def _scene(N, seed, **over):
    from roughgas.scenes import scene_from_toml

    s = scene_from_toml(SCENE.format(N=N, seed=seed), name=f"bitwise-{N}-{seed}")
    return s.replace(**over) if over else s


def cases():
    """name -> callable returning a list of RunResult."""
    from roughgas import dsmc, simulate

    def soft():
        return simulate.run_batch([_scene(64, 3), _scene(64, 4, **{"collision.friction": 0.2})])

    def soft_uniform():
        return [simulate.run(_scene(64, 5, **{"numerics.stepping": "uniform"}))]

    def seq():
        return dsmc.run_batch([_scene(65, 3), _scene(65, 4, **{"collision.friction": 0.2})])

    def ntc_one():
        return [dsmc.run(_scene(65, 3), method="ntc")]

    def ntc_batch():
        return dsmc.run_batch([_scene(64, 3), _scene(64, 4, **{"driving.xi0": 0.5})], method="ntc")

    return {"soft": soft, "soft_uniform": soft_uniform, "dsmc_sequential": seq, "dsmc_ntc": ntc_one,
            "dsmc_ntc_batch": ntc_batch}


def arrays() -> dict:
    out = {}
    for name, fn in cases().items():
        for i, r in enumerate(fn()):
            for key in ("t", "T_tr", "T_rot", "collisions"):
                out[f"{name}/{i}/{key}"] = np.asarray(r.T_tr if key == "T_tr" else getattr(r, key))
            for key, x in r.info.get("observables", {}).items():
                if np.ndim(x):
                    out[f"{name}/{i}/{key}"] = np.asarray(x)
    return out


def main(argv) -> int:
    mode, path = argv[:2]
    got = arrays()
    if mode == "record":
        np.savez(path, **got)
        print(f"recorded {len(got)} arrays in {path}")
        return 0
    ref = dict(np.load(path))
    report = {}
    for k in sorted(set(ref) | set(got)):
        if k not in ref or k not in got:
            report[k] = "missing in " + ("reference" if k not in ref else "new run")
        elif ref[k].shape != got[k].shape:
            report[k] = f"shape {ref[k].shape} vs {got[k].shape}"
        else:
            report[k] = float(np.max(np.abs(ref[k].astype(float) - got[k].astype(float)))) if ref[k].size else 0.0
    bad = {k: v for k, v in report.items() if v != 0.0}
    summary = {"arrays": len(report), "identical": len(report) - len(bad), "differ": bad}
    print(json.dumps(summary, indent=1))
    if len(argv) > 2:
        import subprocess

        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
        summary.update(reference=path, commit=commit, cases=sorted(cases()), max_abs_difference=report)
        with open(argv[2], "w") as fh:
            json.dump(summary, fh, indent=1)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
