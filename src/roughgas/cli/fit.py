"""``roughgas fit``: fit mean-field parameters to measured temperature curves (see roughgas.fit)."""

from __future__ import annotations

import math
from pathlib import Path

HELP = """Fit mean-field (MF) parameters to temperature curves by gradient descent (optax L-BFGS) on
chi^2 of log T weighted by each sample's statistical error (estimated from the scatter of the
steady part). Each DATA is a run directory written by `roughgas simulate` (temperatures.csv +
meta.json) or a CSV with columns t,T_tr,T_rot and a scene file of the same name with suffix
.toml beside it; the scene gives the fixed parameters and the starting values. Several DATA are
fitted jointly: rtm and mu are shared by all runs, the other free parameters are per run.
Writes fit.json (estimates, standard_errors, loss; "optimizer": whether L-BFGS reached a minimum;
"identifiable": whether that minimum is a point, with the verdict; "coordinates": the fitted
coordinates such as 1/(1+mu) with their covariance; data files and scenes) and a plot of data
against the fitted theory (--plot, default --out with suffix .png; it may not be --out itself).
With the paper closure one run determines only <r_t>: fit runs at several r_n, or use
--closure coulomb, to identify both rtm and mu."""


def register(sub) -> None:
    from ..fit import PARAMETER_NAMES
    from ..meanfield import closure_names

    p = sub.add_parser("fit", help="fit MF parameters (rtm, mu, ...) to temperature curves", description=HELP)
    p.add_argument("data", nargs="+", metavar="DATA", help="run directory or CSV (t,T_tr,T_rot) with a same-named .toml")
    p.add_argument("--free", default="rtm,mu",
                   help=f"comma-separated free parameters from {','.join(PARAMETER_NAMES)} (default rtm,mu)")
    p.add_argument("--shared", help="comma-separated free parameters shared by all runs (default: rtm,mu if free)")
    p.add_argument("--closure", default="paper", choices=closure_names(), help="MF closure (default paper)")
    p.add_argument("--out", required=True, help="output JSON file (fit.json)")
    p.add_argument("--plot", help="plot of data against the fitted theory (default: --out with suffix .png)")
    p.add_argument("--steady-from", type=float, default=0.5,
                   help="fraction of each run after which it is steady, for the error estimate (default 0.5)")
    p.add_argument("--max-iter", type=int, default=500, help="L-BFGS iteration limit (default 500)")
    p.add_argument("--no-plot", action="store_true", help="do not write the plot")
    p.set_defaults(func=run)


def plot_path(args):
    """The plot file: --plot, else --out with suffix .png (None with --no-plot); refuses to
    let the plot and the JSON be one file (``--out f.png`` would overwrite the plot)."""
    from ..io import distinct_paths

    if args.no_plot:
        return None
    plot = Path(args.plot) if args.plot else Path(args.out).with_suffix(".png")
    distinct_paths(**{"--out": args.out, "--plot" if args.plot else "the plot (--out with suffix .png)": plot})
    return plot


def scene_record(data, scene) -> dict:
    """{"name", "file"} of the scene a DATA argument was fitted with (not the directory name)."""
    import json

    path = Path(data)
    if path.is_dir():
        meta = path / "meta.json"
        name = json.loads(meta.read_text()).get("name", scene.name)
        return {"name": name, "file": str(meta)}
    return {"name": scene.name, "file": str(path.with_suffix(".toml"))}


def hint(result) -> str | None:
    """Why standard errors are inf and what would identify the parameters (None if identified)."""
    verdict = result.identifiability
    if verdict["identifiable"]:
        return None
    lines = []
    if any("constant <r_t>" in u["description"] for u in verdict["unidentified"]):
        rt = ", ".join(f"{v:.4g} +- {e:.2g}" for v, e in zip(result.r_t_eff, result.r_t_eff_se))
        lines.append(f"why +- inf: with the {result.closure} closure a run at one r_n determines only the effective "
                     f"<r_t> (here {rt}): its rates depend on r_t^m and mu only through <r_t>")
        lines.append("to identify both: --closure coulomb (per-collision Coulomb r_t), or fit runs at several "
                     "r_n jointly (DATA... with different normal_restitution)")
    else:
        lines.append("why +- inf: the data do not constrain the direction(s) above; fix one of them (--free) "
                     "or add runs that vary it")
    return "\n".join("  " + ln for ln in lines)


def run(args) -> int:
    from .. import fit as F
    from ..io import check_output_path, write_json_atomic

    out = check_output_path(args.out, "--out")
    plot = plot_path(args)
    if plot is not None:
        check_output_path(plot, "--plot")
    loaded = [F.load_run(d) for d in args.data]
    runs = [r for r, _ in loaded]
    shared = None if args.shared is None else [s.strip() for s in args.shared.split(",") if s.strip()]
    result = F.fit(runs, args.free, args.closure, shared=shared, steady_from=args.steady_from, max_iter=args.max_iter)
    doc = result.as_dict()
    doc["data"] = [str(d) for d in args.data]
    doc["scenes"] = [scene_record(d, scene) for d, (_, scene) in zip(args.data, loaded)]
    doc["steady_states"] = F.steady_states(result)
    if plot is not None:
        F.save_fit_plot(result, plot)
        doc["plot"] = str(plot)
    write_json_atomic(out, doc)

    def show(name):
        v, e = result.estimates[name], result.standard_errors[name]
        if isinstance(v, list):
            return f"{name} = [" + ", ".join(f"{F._fmt(a)} +- {F._fmt(b)}" for a, b in zip(v, e)) + "]"
        return f"{name} = {F._fmt(v)} +- {F._fmt(e)}" + (" (unidentified)" if math.isinf(e) else "")

    print(f"fit ({result.closure}): " + ", ".join(show(k) for k in result.estimates))
    print(f"  chi^2 = {result.loss:.6g} (per dof {result.chi2_per_dof:.4g}); optimiser: {result.iterations} iterations, "
          f"{'converged' if result.converged else 'not converged'} ({result.stop_reason})")
    print(f"  {result.identifiability['summary']}")
    why = hint(result)
    if why:
        print(why)
    print(f"  wrote {out}" + (f" and {plot}" if plot is not None else ""))
    return 0
