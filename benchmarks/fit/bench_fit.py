"""Benchmark: roughgas.fit (optax L-BFGS in JAX) against scipy.optimize.least_squares.

Both minimise the same chi^2 = sum of squared weighted residuals of log T (roughgas.fit's
Problem.residuals, natural coordinates: r_t^m in [-1, 1], s = 1/(1+mu) in [0, 1]) from the same
starting point. scipy gets the exact Jacobian (jax.jacrev of the same residuals, jitted) and
the bounds (method "trf"). Times are wall-clock of a warm call (compilation excluded; the
compile times are listed separately), best of 3.

    python benchmarks/fit/bench_fit.py          # writes results.json and fit_benchmark.png here
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

import roughgas
from roughgas import fit as F
from roughgas.meanfield import MeanFieldParams

HERE = Path(__file__).resolve().parent
TS = np.linspace(0.0, 20.0, 201)


def problems():
    out = {}
    out["joint 3 r_n, free rtm,mu (synthetic, 1% noise)"] = (
        [F.synthetic_run(MeanFieldParams(rn, 0.4, 0.2), TS, sigma=0.01, seed=k) for k, rn in enumerate((0.3, 0.6, 0.95))],
        "rtm,mu")
    out["one run, free rtm (synthetic, mu = inf)"] = (
        [F.synthetic_run(MeanFieldParams(0.95, 0.7, np.inf), TS, sigma=0.01, seed=5)], "rtm")
    out["one run, free rtm,mu,xi0 (synthetic)"] = (
        [F.synthetic_run(MeanFieldParams(0.9, 0.4, 0.3, driving_amplitude=1.3), TS, sigma=0.01, seed=6)], "rtm,mu,xi0")
    sim = Path(__file__).resolve().parents[2] / "fits" / "runs" / "soft" / "paper-fig1-rtm0.4"
    if (sim / "temperatures.csv").is_file():
        run, scene = F.load_run(sim)
        out[f"soft-sphere run paper-fig1-rtm0.4 (N = {scene.particles.N}), free rtm"] = ([run], "rtm")
    return out


@eqx.filter_jit
def _jac(theta, data, layout, closure):
    return jax.jacrev(F._residuals)(theta, data, layout, closure)


def bounds_of(problem):
    lo, hi = [], []
    for name, _ in problem.layout.entries:
        b = {"rtm": (-1, 1), "mu": (0, 1), "rn": (0, 1)}.get(name, (-np.inf, np.inf))
        lo.append(b[0])
        hi.append(b[1])
    return np.array(lo, float), np.array(hi, float)


def best_of(fn, k=3):
    best, out = np.inf, None
    for _ in range(k):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    rows = []
    start = {"rtm": 0.0, "mu": 1.0, "xi0": 1.0}
    for label, (runs, free) in problems().items():
        t0 = time.perf_counter()
        F.fit(runs, free, start=start)
        compile_optax = time.perf_counter() - t0
        t_opt, res = best_of(lambda: F.fit(runs, free, start=start))

        prob = F.make_problem(runs, free, start=start)
        theta0 = prob.theta_of_u(prob.u0)
        lo, hi = bounds_of(prob)
        theta0 = np.clip(theta0, lo + 1e-9, hi - 1e-9)
        data, layout, closure = prob.data, prob.layout, prob.closure
        t0 = time.perf_counter()
        prob.residuals(theta0)
        np.asarray(_jac(jnp.asarray(theta0), data, layout, closure))
        compile_scipy = time.perf_counter() - t0

        def scipy_fit():
            return least_squares(prob.residuals, theta0, jac=lambda th: np.asarray(_jac(jnp.asarray(th), data, layout, closure)),
                                 bounds=(lo, hi), method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12)

        t_sp, sp = best_of(scipy_fit)
        chi2_sp = float(np.sum(sp.fun**2))
        rows.append(dict(problem=label, free=free, optax_s=t_opt, optax_compile_s=compile_optax, optax_loss=res.loss,
                         optax_iterations=res.iterations, optax_stop=res.stop_reason, optax_theta=list(res.theta),
                         scipy_s=t_sp, scipy_compile_s=compile_scipy, scipy_loss=chi2_sp, scipy_nfev=int(sp.nfev),
                         scipy_njev=int(sp.njev), scipy_theta=list(sp.x), scipy_status=sp.message))
        print(f"{label}: optax {t_opt:.3f} s, chi2 {res.loss:.6f} ({res.iterations} it, {res.stop_reason}); "
              f"scipy {t_sp:.3f} s, chi2 {chi2_sp:.6f} (nfev {sp.nfev})", flush=True)
    machine = dict(platform=platform.platform(), processor=platform.processor(), python=platform.python_version(),
                   jax=jax.__version__, devices=[str(d) for d in jax.devices()], cpu_count=__import__("os").cpu_count())
    (HERE / "results.json").write_text(json.dumps(dict(machine=machine, rows=rows), indent=2, default=str) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    y = np.arange(len(rows))
    axes[0].barh(y - 0.2, [r["optax_s"] for r in rows], 0.4, label="roughgas.fit (optax L-BFGS)")
    axes[0].barh(y + 0.2, [r["scipy_s"] for r in rows], 0.4, label="scipy least_squares (trf, exact J)")
    axes[0].set_yticks(y, [r["problem"] for r in rows], fontsize=7)
    axes[0].set_xscale("log")
    axes[0].set_xlabel("warm wall time [s]")
    axes[0].legend(fontsize=7)
    axes[1].barh(y, [r["optax_loss"] - r["scipy_loss"] for r in rows], 0.5)
    axes[1].set_yticks(y, [""] * len(rows))
    axes[1].set_xlabel("chi^2 (optax) - chi^2 (scipy)")
    axes[1].axvline(0, color="k", lw=0.8)
    fig.savefig(HERE / "fit_benchmark.png", dpi=110)
    write_readme(rows, machine)


def write_readme(rows, machine):
    lines = [
        "# Fit benchmark: roughgas.fit (optax L-BFGS) against scipy.optimize.least_squares",
        "",
        "Same problems, same residuals (roughgas.fit's weighted log-T residuals in natural",
        "coordinates), same starting point (r_t^m = 0, mu = 1, xi0 = 1). scipy: method trf with",
        "the bounds r_t^m in [-1, 1], 1/(1+mu) in [0, 1], the exact Jacobian (jax.jacrev, jitted),",
        "ftol = xtol = gtol = 1e-12. roughgas.fit: L-BFGS with zoom line search in one compiled",
        "while loop, stopping on max|grad| < 1e-9 or relative loss change < 1e-12, then the",
        "Gauss-Newton analysis (included in its time). Warm wall times, best of 3; compile times",
        "(first call) separately. 201 samples per run (t = 0 ... 20).",
        "",
        "Regenerate: `.venv/bin/python benchmarks/fit/bench_fit.py` (writes results.json,",
        "fit_benchmark.png and this README).",
        "",
        "| problem | optax time [s] | scipy time [s] | optax chi^2 | scipy chi^2 | optax iterations | scipy nfev/njev | optax compile [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['problem']} | {r['optax_s']:.3f} | {r['scipy_s']:.3f} | {r['optax_loss']:.6f} | "
                     f"{r['scipy_loss']:.6f} | {r['optax_iterations']} ({r['optax_stop']}) | {r['scipy_nfev']}/{r['scipy_njev']} | "
                     f"{r['optax_compile_s']:.1f} |")
    lines += ["", "![benchmark](fit_benchmark.png)", "", "Machine: " + ", ".join(f"{k} = {v}" for k, v in machine.items()),
              "(2 CPU cores shared with other jobs while measured: times are upper bounds.)", ""]
    (HERE / "README.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()
