"""``roughgas simulate``: run a scene with an engine and write a run directory.

DIR/temperatures.csv, DIR/meta.json and DIR/temperatures.png are described in
``roughgas.output.write_run``; checkpoints of long runs are kept in DIR, so ``--resume``
continues an interrupted run from its last checkpoint with the same trajectory.
"""

from __future__ import annotations

import argparse
import sys

HELP = """Simulate a randomly driven 2D gas of rough spheres and compare it with mean-field theory.
SCENE is a scene .toml file or a packaged scene name (`roughgas scenes` lists them). Units:
diameter, mass and k_B = 1 unless the scene says otherwise; times in sigma sqrt(m / T) for T = 1.
Writes DIR/temperatures.csv (t,T_tr,T_rot,collisions[,T_tr_local]), DIR/meta.json (scene,
contact parameters, timings, measured steady state with blocking errors, MF steady states)
and DIR/temperatures.png (T/T^eq against t/t_c, simulation and MF theory)."""

def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a scene and write temperatures, meta.json and a plot",
                       description=HELP)
    p.add_argument("scene", metavar="SCENE", help="scene .toml file or packaged scene name")
    p.add_argument("--out", required=True, metavar="DIR", help="run directory (created; checkpoints live here too)")
    p.add_argument("--N", type=int, help="override [particles] N (number of particles)")
    p.add_argument("--duration", type=float, help="override [protocol] duration (time after driving starts)")
    p.add_argument("--seed", type=int, help="override [protocol] seed")
    p.add_argument("--stepping", choices=("windowed", "uniform"),
                   help="override [numerics] stepping of the soft engine: windowed (default: fine steps only "
                        "near contacts, same trajectory) or uniform (every disc every step)")
    p.add_argument("--tangential-model", metavar="MODEL",
                   help="override [collision] tangential_model of the soft engine: impulse_ratio (default: binary "
                        "contacts return the hard-sphere rule) or cundall_strack (the DEM spring with Coulomb cap)")
    p.add_argument("--engine", default="soft", metavar="NAME",
                   help="simulation engine (roughgas.engines): soft = soft-sphere DEM (default), "
                        "dsmc = direct simulation Monte Carlo, ed = event-driven hard discs")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: on when stderr is a terminal)")
    p.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint in DIR (refused if DIR has none or it is another run's)")
    p.add_argument("--force-memory", action="store_true",
                   help="run even when the estimated memory exceeds what the machine has available")
    p.set_defaults(func=run)


def engine_run(name: str):
    """``f(scene, *, progress, checkpoint_dir, resume, allow_large) -> RunResult``: engine ``name``
    of the registry (``roughgas.engines``) under the protocol driver."""
    from ..engines import get_engine, run as drive

    engine = get_engine(name)

    def run_one(scene, **kwargs):
        return drive(engine, [scene], **kwargs)[0]

    return run_one


def scene_with_overrides(args):
    from ..scenes import load_scene

    scene = load_scene(args.scene)
    overrides = {"particles.N": args.N, "protocol.duration": args.duration, "protocol.seed": args.seed,
                 "numerics.stepping": getattr(args, "stepping", None),
                 "collision.tangential_model": getattr(args, "tangential_model", None)}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return scene.replace(**overrides) if overrides else scene


def run(args) -> int:
    from .._progress import Progress
    from ..io import check_output_path

    check_output_path(args.out, "--out", directory=True)  # before compiling anything
    # one set of bars for the whole wait: imports, the engine's phases, then writing the outputs
    bar = Progress(enabled=sys.stderr.isatty() if args.progress is None else args.progress, prefix="roughgas simulate")
    bar.phase("starting (imports)")
    try:
        from ..output import summary_lines, write_run

        scene = scene_with_overrides(args)
        result = engine_run(args.engine)(scene, progress=bar, checkpoint_dir=args.out, resume=args.resume,
                                         allow_large=args.force_memory)
        bar.phase("writing (CSV, meta.json, plot with MF curves)")
        meta = write_run(args.out, scene, result)
    finally:
        bar.close()
    print("\n".join(summary_lines(args.out, meta)))
    return 0
