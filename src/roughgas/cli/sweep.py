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

    p = sub.add_parser("sweep", help="MF steady state over a grid of (rn, rtm, mu): CSV and heat map", description=HELP)
    p.add_argument("--rn", default="0.95", help="grid of normal restitution r_n (default 0.95)")
    p.add_argument("--rtm", default="-1:1:41", help="grid of r_t^m (default -1:1:41; write --rtm=-1:1:41 for a leading minus)")
    p.add_argument("--mu", default="0.01:100:33:log,inf",
                   help="grid of mu; a range may be followed by ',inf' (default 0.01:100:33:log,inf)")
    p.add_argument("--closure", default="paper", choices=closure_names(), help="MF closure (default paper)")
    p.add_argument("--phi", type=float, default=0.34, help="area fraction (default 0.34)")
    p.add_argument("--xi0", type=float, default=1.0, help="driving amplitude xi0 (default 1)")
    p.add_argument("--diameter", type=float, default=1.0, help="particle diameter (default 1)")
    p.add_argument("--mass", type=float, default=1.0, help="particle mass (default 1)")
    p.add_argument("--q", type=float, default=0.4, help="inertia factor I/(m a^2) (default 2/5)")
    p.add_argument("--out", required=True, help="tidy CSV of the steady state per grid point")
    p.add_argument("--plot", help="heat map PNG (default: beside --out, suffix .png)")
    p.add_argument("--t-end", type=float, help="also integrate the curves from t = 0 to this time")
    p.add_argument("--samples", type=int, default=51, help="curve samples with --t-end (default 51)")
    p.add_argument("--curves-out", help="tidy CSV of the curves (needs --t-end)")
    p.add_argument("--T0", type=float, default=1.0, help="T_tr(0) for the curves (default 1)")
    p.add_argument("--Trot0", type=float, default=0.0, help="T_rot(0) for the curves (default 0)")
    p.set_defaults(func=run)


def _grid_with_inf(text, name):
    import numpy as np

    from ..sweep import parse_grid

    parts = [s for s in text.split(",")]
    ranges = [s for s in parts if ":" in s]
    values = [s for s in parts if ":" not in s and s.strip()]
    out = [parse_grid(r, name) for r in ranges]
    if values:
        out.append(parse_grid(",".join(values), name))
    return np.concatenate(out)


def run(args) -> int:
    import numpy as np

    from .._validate import ParameterError
    from ..io import write_csv_atomic
    from ..sweep import save_heatmap, theory_grid, tidy

    rn, rtm, mu = (_grid_with_inf(getattr(args, k), k) for k in ("rn", "rtm", "mu"))
    if args.curves_out and args.t_end is None:
        raise ParameterError("--curves-out needs --t-end")
    ts = None
    if args.t_end is not None:
        if not args.t_end > 0:
            raise ParameterError(f"--t-end = {args.t_end:g} must be > 0")
        if args.samples < 2:
            raise ParameterError(f"--samples = {args.samples} must be >= 2")
        ts = np.linspace(0.0, args.t_end, args.samples)
    fixed = dict(area_fraction=args.phi, driving_amplitude=args.xi0, diameter=args.diameter, mass=args.mass,
                 inertia_factor=args.q)
    result = theory_grid(rn, rtm, np.sort(mu), closure=args.closure, fixed=fixed, ts=ts, T_tr0=args.T0,
                         T_rot0=args.Trot0)
    write_csv_atomic(args.out, tidy(result))
    plot = args.plot or str(Path(args.out).with_suffix(".png"))
    save_heatmap(result, plot, title=f"MF steady state ({args.closure} closure), phi = {args.phi:g}, xi0 = {args.xi0:g}")
    n = result["R"].size
    print(f"sweep ({args.closure}): {n} points on {result['devices']} device(s) in {result['wall_s']:.3g} s")
    print(f"  wrote {args.out} and {plot}")
    if args.curves_out:
        S = ts.size
        cols = {k: np.repeat(np.asarray(result[k]).ravel(), S) for k in ("rn", "rtm", "mu")}
        cols["t"] = np.tile(ts, n)
        cols["T_tr"] = result["T_tr"].reshape(-1)
        cols["T_rot"] = result["T_rot"].reshape(-1)
        write_csv_atomic(args.curves_out, cols)
        print(f"  wrote {args.curves_out}")
    return 0
