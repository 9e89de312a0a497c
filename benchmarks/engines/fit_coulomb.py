"""Issue 5, item 5: fitting (r_t^m, mu) with the ``coulomb`` closure (``roughgas.fit``).

Questions: (a) are r_t^m and mu separately identifiable from ONE run with the coulomb closure
(with the paper closure they are not: its rates depend on them only through <r_t>)? (b) what
do fits of soft-sphere data with the coulomb and the paper closures give?

Data (the paper's protocol, t = 0 at switch-on from T_tr = 1, T_rot = 0):
  * synthetic: the coulomb MF curves of paper-fig2-rtm0.4 (r_n = 0.95, r_t^m = 0.4, mu = 0.5)
    with 1% multiplicative noise per sample (the closure's own model: pure identifiability);
  * DSMC: paper-fig2-rtm0.4 and paper-fig3-mu0.1, N = 11025, 20 time units;
  * soft sphere: paper-fig2-rtm0.4, N = 256, 20 time units (``roughgas.simulate``).
Each run is fitted alone with free = (rtm, mu), closure paper and closure coulomb.

    python benchmarks/engines/fit_coulomb.py              # writes fit.md and results/fit.json
    python benchmarks/engines/fit_coulomb.py --soft-only  # rerun only the soft-sphere run and its
                                                          # two fits; other rows kept from fit.json
    python benchmarks/engines/fit_coulomb.py --table      # fit.md from results/fit.json only
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from _machine import machine  # noqa: E402

SOFT_LABEL = "soft sphere N=256 paper-fig2-rtm0.4"


def _rundata(name, result, scene):
    from roughgas.fit import RunData
    from roughgas.output import driven_meanfield_params

    return RunData(result.t, result.T_tr, result.T_rot, driven_meanfield_params(scene), name=name)


def main(soft_only: bool = False):
    """Run the fits; with ``soft_only`` keep the non-soft rows of results/fit.json (the soft
    contact law changed, the synthetic and DSMC data did not) and rerun only the soft run."""
    import roughgas  # noqa: F401
    from roughgas import dsmc, simulate
    from roughgas.fit import fit, synthetic_run
    from roughgas.io import write_json_atomic
    from roughgas.output import driven_meanfield_params
    from roughgas.scenes import load_scene

    runs = []
    old = json.loads((HERE / "results" / "fit.json").read_text()) if soft_only else None
    sc = load_scene("paper-fig2-rtm0.4").replace(**{"protocol.duration": 20.0})
    ts = np.arange(0, 20.0001, 0.1)
    if not soft_only:
        runs.append(("synthetic coulomb MF, 1% noise", synthetic_run(driven_meanfield_params(sc), ts, sigma=0.01, seed=3,
                                                                   closure="coulomb", name="synthetic"), sc))
        for name in ("paper-fig2-rtm0.4", "paper-fig3-mu0.1"):
            s = load_scene(name).replace(**{"protocol.duration": 20.0, "protocol.seed": 42})
            runs.append((f"DSMC N=11025 {name}", _rundata(name, dsmc.run(s), s), s))
    soft_machine = machine()
    s = load_scene("paper-fig2-rtm0.4").replace(**{"particles.N": 256, "protocol.duration": 20.0, "protocol.seed": 42})
    t0 = time.perf_counter()
    soft = simulate.run(s)
    soft_wall = time.perf_counter() - t0
    print(f"soft sphere run: {soft_wall:.0f} s")
    runs.append((SOFT_LABEL, _rundata("soft", soft, s), s))

    rows = [r for r in old["rows"] if r["data"] != SOFT_LABEL] if soft_only else []
    for label, data, scene in runs:
        truth = (scene.collision.max_tangential_restitution, scene.collision.friction)
        for closure in ("paper", "coulomb"):
            t0 = time.perf_counter()
            res = fit(data, free=("rtm", "mu"), closure=closure)
            est, err = res.estimates, res.standard_errors
            rows.append({
                "data": label, "closure": closure, "truth_rtm": truth[0], "truth_mu": truth[1],
                "rtm": est["rtm"], "rtm_err": err["rtm"], "mu": est["mu"], "mu_err": err["mu"],
                "chi2_per_dof": res.chi2_per_dof, "r_t_eff": res.r_t_eff[0], "r_t_eff_se": res.r_t_eff_se[0],
                "rms_log_residual": res.rms_log_residual[0],
                "identifiable": bool(res.identifiability["identifiable"]), "verdict": res.identifiability["summary"],
                "wall_s": time.perf_counter() - t0,
            })
            print(rows[-1])
    meta = {"soft_tangential_model": s.collision.tangential_model, "soft_run_wall_s": soft_wall,
            "soft_machine": soft_machine, "soft_machine_after": machine()}
    if soft_only:
        meta["non_soft_rows"] = "kept from the previous fit.json (not re-run)"
    write_json_atomic(HERE / "results" / "fit.json", {"rows": rows, **meta})
    write_table()


def write_table():
    """fit.md from results/fit.json (JSON stores inf as the string "inf": read back as float)."""
    from roughgas.io import write_text_atomic

    rows = [{k: float(v) if v in ("inf", "-inf", "nan") else v for k, v in r.items()}
            for r in json.loads((HERE / "results" / "fit.json").read_text())["rows"]]
    lines = ["| data | closure | r_t^m fit | mu fit | truth (r_t^m, mu) | r_t eff | chi2/dof | identifiable | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mu = "inf" if not math.isfinite(r["mu"]) else f"{r['mu']:.3f} ± {r['mu_err']:.2g}"
        lines.append(f"| {r['data']} | {r['closure']} | {r['rtm']:.3f} ± {r['rtm_err']:.2g} | {mu} | "
                     f"({r['truth_rtm']:g}, {r['truth_mu']:g}) | {r['r_t_eff']:.4f} ± {r['r_t_eff_se']:.2g} | {r['chi2_per_dof']:.3g} | {r['identifiable']} | {r['verdict']} |")
    write_text_atomic(HERE / "fit.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    if "--table" in sys.argv[1:]:  # fit.md from results/fit.json only
        write_table()
    else:
        main(soft_only="--soft-only" in sys.argv[1:])
