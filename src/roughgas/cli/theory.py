"""``roughgas theory``: the mean-field steady state, and optionally the integrated curves."""

from __future__ import annotations

import math
import sys

import numpy as np

from . import float_or_inf

HELP = """Mean-field (MF) theory of a randomly driven 2D layer of rough spheres.
Units: diameter sigma = 1 and mass m = 1 unless given, k_B = 1; temperatures are energies per
degree of freedom, xi0 in velocity/sqrt(time), times in the same time unit (sigma sqrt(m/T) for T = 1)."""


def add_physics_arguments(p, skip=()) -> None:
    """The MF parameters as flags --rn --rtm --mu --phi --xi0 --diameter --mass --q, from the
    one parameter table (roughgas.parameters: names, ranges, units, defaults); ``skip``: short
    names another command defines its own way (sweep's grids)."""
    from ..parameters import PARAMETERS

    g = p.add_argument_group("physical parameters")
    for par in PARAMETERS:
        if par.short in skip:
            continue
        g.add_argument(f"--{par.short}", type=float_or_inf if par.allow_inf else float, default=par.default,
                       help=par.help())


def params_from_args(args):
    """MeanFieldParams from the flags of ``add_physics_arguments`` (validated by its construction)."""
    from ..meanfield import MeanFieldParams
    from ..parameters import PARAMETERS

    return MeanFieldParams(**{par.name: getattr(args, par.short) for par in PARAMETERS})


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
    c.add_argument("--plot", help="PNG file: T/T^eq against t/t_c (at --xi0 0: free cooling against "
                                   "1 + t/t_0 with Haff's law); needs --t-end")
    c.add_argument("--T0", type=float, default=1.0, help="T_tr(0) > 0 (default 1)")
    c.add_argument("--Trot0", type=float, default=0.0, help="T_rot(0) >= 0 (default 0)")
    c.add_argument("--samples", type=int, default=201, help="number of output times (default 201)")
    p.set_defaults(func=run)


def check_times(t_end, samples, flag="--t-end") -> None:
    """--t-end must be a finite time > 0 and --samples >= 2 (ParameterError naming the flag)."""
    from .._validate import ParameterError

    if not (math.isfinite(t_end) and t_end > 0):
        raise ParameterError(f"{flag} = {t_end:g} must be a finite time > 0 (allowed range (0, inf))")
    if samples < 2:
        raise ParameterError(f"--samples = {samples} must be >= 2")


def run(args) -> int:
    from .. import __version__
    from .. import meanfield as mf
    from .._validate import ParameterError
    from ..io import check_output_path, distinct_paths, to_json, write_csv_atomic
    from ..parameters import PARAMETERS

    params = params_from_args(args)
    if (args.out or args.plot) and args.t_end is None:
        raise ParameterError("--out and --plot need --t-end (the end time of the integration)")
    for flag, path in (("--out", args.out), ("--plot", args.plot)):
        if path:
            check_output_path(path, flag)
    distinct_paths(**{"--out": args.out, "--plot": args.plot})
    if args.t_end is not None:
        check_times(args.t_end, args.samples)
    ss = mf.steady_state(params, args.closure)
    result = ss.as_dict()
    result["closure"] = args.closure
    result["params"] = {par.short: getattr(args, par.short) for par in PARAMETERS}
    if args.t_end is not None:
        free_cooling = args.xi0 == 0.0
        hcs = mf.homogeneous_cooling_state(params, args.closure) if free_cooling else None
        if args.plot and free_cooling and not hcs["k"] > 0:
            raise ParameterError(
                "--plot at xi0 = 0 draws free cooling against 1 + t/t_0 (Haff's law) and needs "
                "dissipation (Haff's k > 0: r_n < 1 or rough, frictional collisions); use --out for the curves"
            )
        if args.plot and not free_cooling and not (0 < float(ss.T_tr_eq) < np.inf):
            # T/T^eq against t/t_c is undefined without a finite steady state (it drew an
            # empty figure): say so instead of writing a blank plot.
            raise ParameterError(
                "--plot draws T/T^eq against t/t_c and needs a finite steady state "
                "(xi0 > 0 and dissipation, gamma > 0); use --out for the curves"
            )
        ts = np.linspace(0.0, args.t_end, args.samples)
        curves = mf.solve(params, ts, T_tr0=args.T0, T_rot0=args.Trot0, closure=args.closure)
        if args.out:
            write_csv_atomic(args.out, {"t": ts, "T_tr": curves.T_tr, "T_rot": curves.T_rot}, header={
                "roughgas": f"{__version__} theory: mean-field curves T_tr(t), T_rot(t) from t = 0",
                "units": {"t": "time", "T_tr": "energy", "T_rot": "energy"},
                "note": "diameter, mass, k_B = 1 unless given; temperatures are energies per degree of freedom",
                "closure": args.closure,
                "parameters": dict(result["params"], T0=args.T0, Trot0=args.Trot0),
                "steady_state": ss.as_dict(),
            })
            result["curves"] = args.out
        if args.plot and free_cooling:
            # the figure of a free-cooling run directory (output.write_run), without simulation
            from ..plotting import save_free_cooling

            t_0 = 2.0 / (hcs["k"] * math.sqrt(args.T0))  # Haff's time for T_tr(0) = --T0
            save_free_cooling(
                args.plot, None, (ts, {args.closure: (np.asarray(curves.T_tr), np.asarray(curves.T_rot))}),
                {args.closure: {"R_hcs": hcs["R"], "t_0": t_0}}, args.closure,
                title=(f"$r_n$ = {args.rn:g}, $r_t^m$ = {args.rtm:g}, $\\mu$ = {args.mu:g}, $\\phi$ = {args.phi:g}"),
            )
            result["plot"] = args.plot
            result["haff"] = {"R_hcs": hcs["R"], "k": hcs["k"], "t_0": t_0}
        elif args.plot:
            from ..plotting import save_rescaled_temperatures

            save_rescaled_temperatures(
                args.plot,
                [dict(t=ts, T_tr=curves.T_tr, T_rot=curves.T_rot, T_tr_eq=ss.T_tr_eq, T_rot_eq=ss.T_rot_eq,
                      t_c=ss.t_c, label=f"MF ({args.closure})")],
                title=(f"$r_n$ = {args.rn:g}, $r_t^m$ = {args.rtm:g}, $\\mu$ = {args.mu:g}, $\\phi$ = {args.phi:g}, "
                       f"$\\xi_0$ = {args.xi0:g}"),
                scale_note=(f"$T^{{eq}}$, $t_c$: MF {args.closure} closure, $T_{{tr}}^{{eq}}$ = {float(ss.T_tr_eq):.4g}, "
                            f"$t_c$ = {float(ss.t_c):.4g}"),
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
