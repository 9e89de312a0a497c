"""Regenerate fits/: simulate the paper's parameter sets, fit the MF theory, write README.md.

    python fits/make_fits.py                      # everything (resumes: finished runs are kept)
    python fits/make_fits.py --stage simulate     # only the simulations
    python fits/make_fits.py --stage fit          # only the fits, figures and README (from fits/runs/)
    python fits/make_fits.py --stage fit --engines soft   # refit the soft-sphere runs only (others kept)
    python fits/make_fits.py --stage report       # only the figures and README (from results.json)

Runs: the packaged scenes paper-fig1-* (r_n = 0.95, mu = inf, r_t^m from -1 to 1),
paper-fig2-* (mu = 0.5) and paper-fig3-* (r_t^m = 0.4 with several mu; mu = 0.5, r_t^m = 0.4
with several r_n), phi = 0.34, xi0 = 1, equilibration 5, duration 20, samples every 0.1. The
soft-sphere simulator (roughgas.simulate) runs Fig. 1 at --N1 particles (default 11025, the
paper's N) and Figs. 2-3 at --N particles (default 2000: the 2-core machine's budget); the
DSMC engine (roughgas.dsmc: the homogeneous, molecularly chaotic gas the MF theory assumes)
runs every scene at --N-dsmc (default 11025) as a reference that separates the closure's errors
from those of spatial correlations; the event-driven engine (roughgas.ed: the hard-disc gas itself,
the paper's method; --engines ed) runs every scene at the same N.
Run directories: fits/runs/<engine>/<scene>/ (temperatures.csv, meta.json as `roughgas simulate`
writes them, with the code's git commit added as "code_commit"; `roughgas fit fits/runs/soft/<scene>`
refits one).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUNS = HERE / "runs"


def paper_scenes():
    from roughgas.scenes import list_scenes

    return [s for s in list_scenes() if s.startswith(("paper-fig1-", "paper-fig2-", "paper-fig3-"))]


def scene_for(name, engine, N1, N, N_dsmc=11025):
    from roughgas.scenes import load_scene

    scene = load_scene(name)
    if engine in ("dsmc", "ed"):
        n = N_dsmc
    else:
        n = N1 if name.startswith("paper-fig1-") else N
    return scene.replace(**{"particles.N": n})


def _key(scene):
    c = scene.collision
    return (scene.particles.N, c.normal_restitution, c.max_tangential_restitution, c.friction, scene.protocol.seed)


def _pending(engine, names, N1, N, N_dsmc, duration, runs, log):
    """The scenes of ``names`` still to simulate for ``engine`` (one per physical scene), and
    {name: the name whose run it copies} for the others (e.g. paper-fig3-rn0.95 is
    paper-fig2-rtm0.4); finished run directories are kept."""
    todo, same, by_key = [], {}, {}
    for name in names:
        scene = scene_for(name, engine, N1, N, N_dsmc)
        if duration is not None:
            scene = scene.replace(**{"protocol.duration": duration})
        out = runs / engine / name
        key = _key(scene)
        if (out / "temperatures.csv").is_file() and (out / "meta.json").is_file():
            by_key.setdefault(key, name)
            log(f"[{engine}] {name}: kept (N = {scene.particles.N})")
            continue
        if key in by_key:
            same[name] = by_key[key]
            continue
        by_key[key] = name
        todo.append((name, scene))
    return todo, same


def soft_batches(todo, batch, tn_spread=1.1):
    """Groups of (name, scene) to run as one vmapped soft-sphere batch: equal N, at most
    ``batch`` scenes, default contact times within a factor ``tn_spread`` (a batch runs at the
    smallest default t_n of its scenes, roughgas.simulate.run_batch: a colder scene in it runs
    at a shorter contact than its own default, at most 10% shorter by default: more accurate,
    and at most 10% more steps)."""
    from roughgas.simulate import default_contact_time

    groups = []
    for name, scene in sorted(todo, key=lambda x: (x[1].particles.N, default_contact_time(x[1]))):
        tn = default_contact_time(scene)
        g = groups[-1] if groups else None
        if (g and len(g["items"]) < batch and g["N"] == scene.particles.N and tn <= tn_spread * g["tn"]):
            g["items"].append((name, scene))
        else:
            groups.append({"N": scene.particles.N, "tn": tn, "items": [(name, scene)]})
    return [g["items"] for g in groups]


def code_commit(repo=HERE.parent) -> str | None:
    """The git commit of the code that runs (``<sha>-dirty`` when src/ has uncommitted changes),
    recorded in each new run's meta.json as "code_commit": the package version does not change
    when a contact law does. None outside a git checkout."""
    import subprocess

    try:
        sha = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "src"], capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return sha + ("-dirty" if dirty else "")


def _stamp(run_dir, commit):
    import json

    from roughgas.io import write_json_atomic

    meta = json.loads((run_dir / "meta.json").read_text())
    meta["code_commit"] = commit
    write_json_atomic(run_dir / "meta.json", meta)


def simulate(engines, N1, N, log=print, runs=RUNS, only=None, duration=None, N_dsmc=11025, batch=1):
    """Run every pending scene of every engine and write its run directory (resumable: finished
    runs are kept, an interrupted soft-sphere batch resumes from its checkpoint). Soft-sphere
    scenes run one by one in the order of ``only`` (default: one process reuses one compilation
    for every scene of equal N) or, with ``batch`` > 1, as vmapped batches of equal N
    (``soft_batches``: one compilation per batch size; at N = 1000 a batch of 8 ran 1.4x faster
    than its scenes one by one, README, but it runs at the smallest default t_n of its scenes)."""
    import importlib

    from roughgas.output import write_run

    names = paper_scenes() if only is None else [n for n in only if n in paper_scenes()]
    commit = code_commit()
    for engine in engines:
        module = importlib.import_module({"soft": "roughgas.simulate", "dsmc": "roughgas.dsmc", "ed": "roughgas.ed"}[engine])
        todo, same = _pending(engine, names, N1, N, N_dsmc, duration, runs, log)
        groups = soft_batches(todo, batch) if engine == "soft" and batch > 1 else [[x] for x in todo]
        for group in groups:
            t0 = time.time()
            scenes = [s for _, s in group]
            if engine == "soft":
                # One checkpoint per batch, named by its scenes: a rerun with the same pending
                # scenes resumes it.
                ckpt = runs / engine / (".batch-" + "+".join(n for n, _ in group))
                resume = (ckpt / "checkpoint.npz").is_file()
                results = module.run_batch(scenes, checkpoint_dir=ckpt, resume=resume)
            else:
                ckpt, results = None, [module.run(scenes[0])]
            for (name, scene), result in zip(group, results):
                (runs / engine / name).mkdir(parents=True, exist_ok=True)
                write_run(runs / engine / name, scene, result)
                _stamp(runs / engine / name, commit)
                # The run's own plot is not kept (fig1-3.png show every run; 100 kB each).
                (runs / engine / name / "temperatures.png").unlink(missing_ok=True)
            if ckpt is not None:
                shutil.rmtree(ckpt, ignore_errors=True)
            log(f"[{engine}] {', '.join(n for n, _ in group)}: N = {scenes[0].particles.N}, "
                f"{len(group)} scene(s) in {time.time() - t0:.0f} s")
        for name, src in same.items():
            # The same physical scene under another name: reuse the run.
            shutil.copytree(runs / engine / src, runs / engine / name, dirs_exist_ok=True)
            log(f"[{engine}] {name}: same scene as {src}, copied")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stage", choices=["all", "simulate", "fit", "report"], default="all",
                   help="fit: refit the runs of --engines (the other engines' rows of results.json are kept); "
                        "report: figures and README.md from results.json and runs/, no fitting")
    p.add_argument("--engines", default="soft,dsmc,ed", help="comma-separated: soft,dsmc,ed (default all three)")
    p.add_argument("--N1", type=int, default=11025, help="N for the soft-sphere Fig. 1 runs (default 11025)")
    p.add_argument("--N-dsmc", type=int, default=11025, help="N for every DSMC run (default 11025)")
    p.add_argument("--N", type=int, default=2000, help="N for the soft-sphere Figs. 2-3 runs (default 2000)")
    p.add_argument("--runs", type=Path, default=RUNS, help="run directories (default fits/runs)")
    p.add_argument("--only", help="comma-separated scene names, run in this order (default all paper scenes)")
    p.add_argument("--duration", type=float, help="override the scenes' duration (smoke tests)")
    p.add_argument("--batch", type=int, default=1,
                   help="soft-sphere scenes per vmapped batch of equal N (default 1: one by one, in --only's order)")
    args = p.parse_args(argv)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]

    def log(msg):
        print(time.strftime("%H:%M:%S"), msg, flush=True)

    if args.stage in ("all", "simulate"):
        only = None if args.only is None else args.only.split(",")
        simulate(engines, args.N1, args.N, log, args.runs, only, args.duration, args.N_dsmc, args.batch)
    if args.stage in ("all", "fit", "report"):
        from fits_report import report  # noqa: E402  (fits/fits_report.py)

        report(args.runs, HERE if args.runs == RUNS else args.runs, [] if args.stage == "report" else engines, log)


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    main()
