"""Regenerate fits/: simulate the paper's parameter sets, fit the MF theory, write README.md.

    python fits/make_fits.py                      # everything (resumes: finished runs are kept)
    python fits/make_fits.py --stage simulate     # only the simulations
    python fits/make_fits.py --stage fit          # only the fits and README (from fits/runs/)

Runs: the packaged scenes paper-fig1-* (r_n = 0.95, mu = inf, r_t^m from -1 to 1),
paper-fig2-* (mu = 0.5) and paper-fig3-* (r_t^m = 0.4 with several mu; mu = 0.5, r_t^m = 0.4
with several r_n), phi = 0.34, xi0 = 1, equilibration 5, duration 20, samples every 0.1. The
soft-sphere simulator (roughgas.simulate) runs Fig. 1 at --N1 particles (default 11025, the
paper's N) and Figs. 2-3 at --N particles (default 2000: the 2-core machine's budget); the
DSMC engine (roughgas.dsmc: the homogeneous, molecularly chaotic gas the MF theory assumes)
runs every scene at --N-dsmc (default 11025) as a reference that separates the closure's errors
from those of spatial correlations; the event-driven engine (roughgas.ed: the hard-disc gas itself,
the paper's method; --engines ed) runs every scene at the same N.
Run directories: fits/runs/<engine>/<scene>/ (temperatures.csv, meta.json, temperatures.png,
as `roughgas simulate` writes them; `roughgas fit fits/runs/soft/<scene>` refits one).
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


def simulate(engines, N1, N, log=print, runs=RUNS, only=None, duration=None, N_dsmc=11025):
    import importlib

    from roughgas.output import write_run

    for engine in engines:
        module = importlib.import_module({"soft": "roughgas.simulate", "dsmc": "roughgas.dsmc", "ed": "roughgas.ed"}[engine])
        done = {}
        names = paper_scenes() if only is None else [n for n in only if n in paper_scenes()]
        # Fig. 1 first: it is the set the paper's main claim rests on.
        for name in names:
            scene = scene_for(name, engine, N1, N, N_dsmc)
            if duration is not None:
                scene = scene.replace(**{"protocol.duration": duration})
            out = runs / engine / name
            key = _key(scene)
            if (out / "temperatures.csv").is_file() and (out / "meta.json").is_file():
                done.setdefault(key, out)
                log(f"[{engine}] {name}: kept (N = {scene.particles.N})")
                continue
            if key in done:
                # The same physical scene (e.g. paper-fig3-rn0.95 = paper-fig2-rtm0.4): reuse the run.
                shutil.copytree(done[key], out, dirs_exist_ok=True)
                log(f"[{engine}] {name}: same scene as {done[key].name}, copied")
                continue
            t0 = time.time()
            out.mkdir(parents=True, exist_ok=True)
            kwargs = dict(checkpoint_dir=out / "checkpoint", resume=True) if engine == "soft" else {}
            result = module.run(scene, **kwargs)
            write_run(out, scene, result)
            shutil.rmtree(out / "checkpoint", ignore_errors=True)
            done[key] = out
            log(f"[{engine}] {name}: N = {scene.particles.N}, {time.time() - t0:.0f} s")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stage", choices=["all", "simulate", "fit"], default="all")
    p.add_argument("--engines", default="soft,dsmc,ed", help="comma-separated: soft,dsmc,ed (default all three)")
    p.add_argument("--N1", type=int, default=11025, help="N for the soft-sphere Fig. 1 runs (default 11025)")
    p.add_argument("--N-dsmc", type=int, default=11025, help="N for every DSMC run (default 11025)")
    p.add_argument("--N", type=int, default=2000, help="N for the soft-sphere Figs. 2-3 runs (default 2000)")
    p.add_argument("--runs", type=Path, default=RUNS, help="run directories (default fits/runs)")
    p.add_argument("--only", help="comma-separated scene names, run in this order (default all paper scenes)")
    p.add_argument("--duration", type=float, help="override the scenes' duration (smoke tests)")
    args = p.parse_args(argv)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]

    def log(msg):
        print(time.strftime("%H:%M:%S"), msg, flush=True)

    if args.stage in ("all", "simulate"):
        only = None if args.only is None else args.only.split(",")
        simulate(engines, args.N1, args.N, log, args.runs, only, args.duration, args.N_dsmc)
    if args.stage in ("all", "fit"):
        from fits_report import report  # noqa: E402  (fits/fits_report.py)

        report(args.runs, HERE if args.runs == RUNS else args.runs, engines, log)


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    main()
