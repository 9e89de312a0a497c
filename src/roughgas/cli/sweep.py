"""``roughgas sweep``: the mean-field steady state over a grid of (r_n, r_t^m, mu)."""

from __future__ import annotations

from pathlib import Path

HELP = """Sweep the mean-field (MF) theory over the grid rn x rtm x mu with one vmapped, jitted
evaluation (sharded across devices when several are visible). Grids: a list 'a,b,c' (mu may
contain inf) or a range 'start:stop:num' or 'start:stop:num:log'. Writes a tidy CSV (one row
per grid point: rn,rtm,mu,r_t_eff,R,gamma,T_tr_eq,T_rot_eq,t_c,slow_rate,fast_rate; inf
written as inf) and a heat map of R and T_tr^eq over rtm x mu (one row per rn, at most 4).
Units: diameter, mass, k_B = 1 unless given; temperatures are energies, times in sigma sqrt(m/T)
for T = 1. With --t-end the curves T_tr(t), T_rot(t) are integrated for every point too
(tidy CSV --curves-out: rn,rtm,mu,t,T_tr,T_rot)."""


def register(sub) -> None:
    from ..meanfield import closure_names
    from .theory import add_physics_arguments

    p = sub.add_parser("sweep", help="MF steady state over a grid of (rn, rtm, mu): CSV and heat map", description=HELP)
    g = p.add_argument_group("grids (a list 'a,b,c', a range 'start:stop:num[:log]', or both: '0.01:100:33:log,inf')")
    g.add_argument("--rn", default="0.95", help="grid of normal restitution r_n in [0, 1] (default 0.95)")
    g.add_argument("--rtm", default="-1:1:41",
                   help="grid of r_t^m in [-1, 1] (default -1:1:41; write --rtm=-1:1:41 for a leading minus)")
    g.add_argument("--mu", default="0.01:100:33:log,inf",
                   help="grid of friction mu >= 0, inf allowed (default 0.01:100:33:log,inf)")
    add_physics_arguments(p, skip=("rn", "rtm", "mu"))
    p.add_argument("--closure", default="paper", choices=closure_names(), help="MF closure (default paper)")
    p.add_argument("--out", required=True, help="tidy CSV of the steady state per grid point")
    p.add_argument("--plot", help="heat map PNG (default: beside --out, suffix .png)")
    p.add_argument("--t-end", type=float, help="also integrate the curves from t = 0 to this time")
    p.add_argument("--samples", type=int, default=51, help="curve samples with --t-end (default 51)")
    p.add_argument("--curves-out", help="tidy CSV of the curves (needs --t-end)")
    p.add_argument("--T0", type=float, default=1.0, help="T_tr(0) for the curves (default 1)")
    p.add_argument("--Trot0", type=float, default=0.0, help="T_rot(0) for the curves (default 0)")
    p.add_argument("--max-memory", type=float, metavar="GIB",
                   help="refuse grids estimated to need more memory than this [GiB] (default: the available memory)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from .. import __version__
    from .._validate import ParameterError
    from ..io import check_output_path, distinct_paths, write_csv_atomic
    from ..parameters import PARAMETERS
    from ..sweep import parse_grid, save_heatmap, theory_grid, tidy
    from .theory import check_times

    plot = args.plot or str(Path(args.out).with_suffix(".png"))
    check_output_path(args.out, "--out")
    check_output_path(plot, "--plot")
    if args.curves_out:
        if args.t_end is None:
            raise ParameterError("--curves-out needs --t-end")
        check_output_path(args.curves_out, "--curves-out")
    distinct_paths(**{"--out": args.out, "--plot": plot, "--curves-out": args.curves_out})
    rn, rtm, mu = (parse_grid(getattr(args, k), k) for k in ("rn", "rtm", "mu"))
    ts = None
    if args.t_end is not None:
        check_times(args.t_end, args.samples)
        ts = np.linspace(0.0, args.t_end, args.samples)
    fixed = {par.name: getattr(args, par.short) for par in PARAMETERS if par.short not in ("rn", "rtm", "mu")}
    max_memory = None if args.max_memory is None else args.max_memory * 2.0**30
    result = theory_grid(rn, rtm, np.sort(mu), closure=args.closure, fixed=fixed, ts=ts, T_tr0=args.T0,
                         T_rot0=args.Trot0, max_memory=max_memory)
    settings = {par.short: getattr(args, par.short) for par in PARAMETERS if par.short not in ("rn", "rtm", "mu")}
    header = {
        "roughgas": f"{__version__} sweep: mean-field steady state per grid point (closure {args.closure})",
        "closure": args.closure,
        "parameters": settings,
        "grids": {"rn": args.rn, "rtm": args.rtm, "mu": args.mu},
        "units": {"rn": "-", "rtm": "-", "mu": "-", "r_t_eff": "-", "R": "- (T_rot_eq / T_tr_eq)", "gamma": "-",
                  "T_tr_eq": "energy", "T_rot_eq": "energy", "t_c": "time", "slow_rate": "1/time",
                  "fast_rate": "1/time"},
        "note": "diameter, mass, k_B = 1 unless given; inf written as inf",
    }
    write_csv_atomic(args.out, tidy(result), header=header)
    save_heatmap(result, plot, title=f"MF steady state ({args.closure} closure), $\\phi$ = {args.phi:g}, "
                                     f"$\\xi_0$ = {args.xi0:g}")
    n = result["R"].size
    print(f"sweep ({args.closure}): {n} points on {result['devices']} device(s) in {result['wall_s']:.3g} s")
    print(f"  wrote {args.out} and {plot}")
    if args.curves_out:
        S = ts.size
        cols = {k: np.repeat(np.asarray(result[k]).ravel(), S) for k in ("rn", "rtm", "mu")}
        cols["t"] = np.tile(ts, n)
        cols["T_tr"] = result["T_tr"].reshape(-1)
        cols["T_rot"] = result["T_rot"].reshape(-1)
        write_csv_atomic(args.curves_out, cols, header={
            "roughgas": f"{__version__} sweep: mean-field curves per grid point from T_tr(0) = {args.T0:g}, "
                        f"T_rot(0) = {args.Trot0:g} (closure {args.closure})",
            "closure": args.closure, "parameters": settings,
            "units": {"rn": "-", "rtm": "-", "mu": "-", "t": "time", "T_tr": "energy", "T_rot": "energy"},
        })
        print(f"  wrote {args.curves_out}")
    return 0
