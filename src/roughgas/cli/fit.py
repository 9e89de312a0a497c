"""``roughgas fit``: fit mean-field parameters to measured temperature curves (see roughgas.fit)."""

from __future__ import annotations

from pathlib import Path

HELP = """Fit mean-field (MF) parameters to temperature curves by gradient descent (optax L-BFGS) on
chi^2 of log T weighted by each sample's statistical error (estimated from the scatter of the
steady part). Each DATA is a run directory written by `roughgas simulate` (temperatures.csv +
meta.json) or a CSV with columns t,T_tr,T_rot and a scene file of the same name with suffix
.toml beside it; the scene gives the fixed parameters and the starting values. Several DATA are
fitted jointly: rtm and mu are shared by all runs, the other free parameters are per run.
Writes fit.json (estimates, standard_errors, loss, iterations, identifiability verdict, data
files) and a plot of data against the fitted theory beside it (same name, .png)."""


def register(sub) -> None:
    from ..fit import PARAMETER_NAMES
    from ..meanfield import closure_names

    p = sub.add_parser("fit", help="fit MF parameters (rtm, mu, ...) to temperature curves", description=HELP)
    p.add_argument("data", nargs="+", metavar="DATA", help="run directory or CSV (t,T_tr,T_rot) with a same-named .toml")
    p.add_argument("--free", default="rtm,mu",
                   help=f"comma-separated free parameters from {','.join(PARAMETER_NAMES)} (default rtm,mu)")
    p.add_argument("--shared", help="comma-separated free parameters shared by all runs (default: rtm,mu if free)")
    p.add_argument("--closure", default="paper", choices=closure_names(), help="MF closure (default paper)")
    p.add_argument("--out", required=True, help="output JSON file (the plot goes beside it, suffix .png)")
    p.add_argument("--steady-from", type=float, default=0.5,
                   help="fraction of each run after which it is steady, for the error estimate (default 0.5)")
    p.add_argument("--max-iter", type=int, default=500, help="L-BFGS iteration limit (default 500)")
    p.add_argument("--no-plot", action="store_true", help="do not write the plot")
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import fit as F
    from ..io import write_json_atomic

    loaded = [F.load_run(d) for d in args.data]
    runs = [r for r, _ in loaded]
    shared = None if args.shared is None else [s.strip() for s in args.shared.split(",") if s.strip()]
    result = F.fit(runs, args.free, args.closure, shared=shared, steady_from=args.steady_from, max_iter=args.max_iter)
    out = Path(args.out)
    doc = result.as_dict()
    doc["data"] = [str(d) for d in args.data]
    doc["scenes"] = [scene.name for _, scene in loaded]
    doc["steady_states"] = F.steady_states(result)
    if not args.no_plot:
        plot = out.with_suffix(".png")
        F.save_fit_plot(result, plot)
        doc["plot"] = str(plot)
    write_json_atomic(out, doc)
    est = ", ".join(f"{k} = {F._fmt(v) if not isinstance(v, list) else v}" for k, v in result.estimates.items())
    se = ", ".join(f"{k} = {F._fmt(v) if not isinstance(v, list) else v}" for k, v in result.standard_errors.items())
    print(f"fit ({result.closure}): {est}")
    print(f"  standard errors: {se}")
    print(f"  chi^2 = {result.loss:.6g} (per dof {result.chi2_per_dof:.4g}), {result.iterations} iterations, "
          f"stopped on {result.stop_reason}")
    print(f"  {result.identifiability['summary']}")
    print(f"  wrote {out}" + (f" and {doc['plot']}" if "plot" in doc else ""))
    return 0
