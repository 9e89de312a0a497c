"""``roughgas theory``: the mean-field steady state, and optionally the integrated curves."""

from __future__ import annotations

import sys

import numpy as np

from . import float_or_inf

HELP = """Mean-field (MF) theory of a randomly driven 2D layer of rough spheres.
Units: diameter sigma = 1 and mass m = 1 unless given, k_B = 1; temperatures are energies per
degree of freedom, xi0 in velocity/sqrt(time), times in the same time unit (sigma sqrt(m/T) for T = 1)."""


def add_physics_arguments(p) -> None:
    """The MF parameters, shared by the theory, fit and sweep subcommands."""
    g = p.add_argument_group("physical parameters")
    g.add_argument("--rn", type=float, default=0.95, help="normal restitution r_n in [0, 1] (default 0.95)")
    g.add_argument("--rtm", type=float, default=0.4, help="maximum tangential restitution r_t^m in [-1, 1] (default 0.4)")
    g.add_argument("--mu", type=float_or_inf, default=0.5, help="Coulomb friction mu >= 0, 'inf' allowed (default 0.5)")
    g.add_argument("--phi", type=float, default=0.34, help="area fraction in (0, 0.9069) (default 0.34)")
    g.add_argument("--xi0", type=float, default=1.0, help="driving amplitude xi0 >= 0 [velocity/sqrt(time)] (default 1)")
    g.add_argument("--diameter", type=float, default=1.0, help="particle diameter sigma [length] (default 1)")
    g.add_argument("--mass", type=float, default=1.0, help="particle mass m (default 1)")
    g.add_argument("--q", type=float, default=0.4, help="inertia factor I/(m a^2) (default 2/5, solid sphere)")


def params_from_args(args):
    from ..meanfield import MeanFieldParams

    return MeanFieldParams(
        normal_restitution=args.rn,
        max_tangential_restitution=args.rtm,
        friction=args.mu,
        area_fraction=args.phi,
        driving_amplitude=args.xi0,
        diameter=args.diameter,
        mass=args.mass,
        inertia_factor=args.q,
    )


def register(sub) -> None:
    from ..meanfield import closure_names

    p = sub.add_parser("theory", help="mean-field steady state and temperature curves", description=HELP)
    add_physics_arguments(p)
    p.add_argument("--closure", default="paper", choices=closure_names(),
                   help="how finite friction enters: 'paper' (r_t -> impact-averaged <r_t>, default), "
                        "'constant' (r_t = r_t^m, the mu = inf theory), 'coulomb' (per-collision Coulomb r_t averaged "
                        "over Gaussian velocities and spins; closest to DSMC at finite mu)")
    p.add_argument("--json", action="store_true", help="print the steady state as one JSON object")
    c = p.add_argument_group("integrated curves (optional)")
    c.add_argument("--t-end", type=float, help="integrate from t = 0 to this time [time units]")
    c.add_argument("--out", help="CSV file for the curves (columns t,T_tr,T_rot); needs --t-end")
    c.add_argument("--plot", help="PNG file: T/T^eq against t/t_c; needs --t-end")
    c.add_argument("--T0", type=float, default=1.0, help="T_tr(0) > 0 (default 1)")
    c.add_argument("--Trot0", type=float, default=0.0, help="T_rot(0) >= 0 (default 0)")
    c.add_argument("--samples", type=int, default=201, help="number of output times (default 201)")
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import meanfield as mf
    from .._validate import ParameterError
    from ..io import to_json, write_csv_atomic

    params = params_from_args(args)
    ss = mf.steady_state(params, args.closure)
    result = ss.as_dict()
    result["closure"] = args.closure
    result["params"] = {"rn": args.rn, "rtm": args.rtm, "mu": args.mu, "phi": args.phi, "xi0": args.xi0,
                        "diameter": args.diameter, "mass": args.mass, "q": args.q}
    if (args.out or args.plot) and args.t_end is None:
        raise ParameterError("--out and --plot need --t-end (the end time of the integration)")
    if args.t_end is not None:
        if not args.t_end > 0:
            raise ParameterError(f"--t-end = {args.t_end:g} must be > 0")
        if args.samples < 2:
            raise ParameterError(f"--samples = {args.samples} must be >= 2")
        if args.plot and not (0 < float(ss.T_tr_eq) < np.inf):
            # T/T^eq against t/t_c is undefined without a finite steady state (it drew an
            # empty figure): say so instead of writing a blank plot.
            raise ParameterError(
                "--plot draws T/T^eq against t/t_c and needs a finite steady state "
                "(xi0 > 0 and dissipation, gamma > 0); use --out for the curves"
            )
        ts = np.linspace(0.0, args.t_end, args.samples)
        curves = mf.solve(params, ts, T_tr0=args.T0, T_rot0=args.Trot0, closure=args.closure)
        if args.out:
            write_csv_atomic(args.out, {"t": ts, "T_tr": curves.T_tr, "T_rot": curves.T_rot})
            result["curves"] = args.out
        if args.plot:
            from ..plotting import save_rescaled_temperatures

            save_rescaled_temperatures(
                args.plot,
                [dict(t=ts, T_tr=curves.T_tr, T_rot=curves.T_rot, T_tr_eq=ss.T_tr_eq, T_rot_eq=ss.T_rot_eq,
                      t_c=ss.t_c, label=f"MF ({args.closure})")],
                title=f"r_n={args.rn:g}, r_t^m={args.rtm:g}, mu={args.mu:g}, phi={args.phi:g}",
            )
            result["plot"] = args.plot
    if args.json:
        sys.stdout.write(to_json(result))
    else:
        units = {"T_tr_eq": "energy", "T_rot_eq": "energy", "omega": "1/time", "t_c": "time",
                 "paper_rate": "1/time", "slow_rate": "1/time", "fast_rate": "1/time"}
        print(f"mean-field steady state (closure '{args.closure}')")
        for k, v in ss.as_dict().items():
            print(f"  {k:<10} {v:.10g} {units.get(k, '')}".rstrip())
        for k in ("curves", "plot"):
            if k in result:
                print(f"  wrote {result[k]}")
    return 0
