"""Benchmark: batched mean-field solves (jit + vmap, diffrax) against a scipy solve_ivp loop.

For N random parameter sets (paper closure, T_tr(0) = 1, T_rot(0) = 0, sample times
t_k = k/30 * 30/slow_rate, k = 0..30, i.e. 30 slow relaxation times) it times

* roughgas.meanfield.solve under jax.jit(jax.vmap(...)), Tsit5, all N at once, and
  roughgas.meanfield.solve_batch (the same vmapped solve over chunks of sets sorted by
  predicted stiffness), compile time measured separately, best of 3 runs after compilation;
* scipy.integrate.solve_ivp (RK45 and DOP853) in a Python loop over a random subset of the
  sets (--subset), timing scaled to N;

for rtol in 1e-3 ... 1e-10 (atol = rtol / 100), with the same variables (log T_tr,
T_rot/T_tr) and the same tolerances in both. Errors, per set, relative to T_tr^eq:

* curve error: max over the sample times and both temperatures of |T - T_ref|, against a
  tight float64 reference (diffrax Dopri8 at rtol 1e-13, itself checked against scipy
  DOP853 at rtol 1e-13 on a subset);
* steady-state error: |T_tr(t_end) / T_tr^eq - 1| (and the same for T_rot), against the
  closed form (after 30 slow times the transient is e^-30 ~ 1e-13).

Writes results.json, results.md (table) and error_vs_time.png into --out.
Run:  .venv/bin/python benchmarks/meanfield/bench.py        (about 5 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import roughgas
from roughgas import meanfield as mf
from roughgas.collision import impact_averaged_tangential_restitution

RTOLS = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
N_T = 31
SLOW_TIMES = 30.0


def sample_params(n, seed):
    rng = np.random.default_rng(seed)
    return dict(
        r_n=rng.uniform(0.5, 0.99, n),
        rtm=rng.uniform(-0.9, 1.0, n),
        mu=np.exp(rng.uniform(np.log(0.05), np.log(5.0), n)),
        phi=rng.uniform(0.05, 0.6, n),
        xi0=rng.uniform(0.3, 3.0, n),
    )


def make_batch(p):
    return mf.MeanFieldParams(p["r_n"], p["rtm"], p["mu"], p["phi"], p["xi0"]).broadcast()


def jax_solver(rtol, atol, solver=None):
    @jax.jit
    @jax.vmap
    def run(params, ts):
        c = mf.solve(params, ts, T_tr0=1.0, T_rot0=0.0, closure="paper", rtol=rtol, atol=atol,
                     solver=solver, max_steps=2**16)
        return c.T_tr, c.T_rot, c.num_steps

    return run


def jax_batch_solver(rtol, atol, chunk):
    """roughgas.meanfield.solve_batch: the same vmapped solve over chunks of ``chunk`` sets
    sorted by predicted stiffness (a vmapped adaptive solve runs until its slowest member
    is done, so one vmap over all N sets costs max(steps) x N)."""

    @jax.jit
    def run(params, ts):
        c = mf.solve_batch(params, ts, T_tr0=1.0, T_rot0=0.0, closure="paper", rtol=rtol, atol=atol,
                           max_steps=2**16, chunk_size=chunk)
        return c.T_tr, c.T_rot, c.num_steps

    return run


def scipy_coefficients(p):
    """A, B, C, G and the drive of the rate equations, from the closed forms (numpy)."""
    q = 0.4
    k = p["mu"] * (1 + p["r_n"]) * (1 + 1 / q)
    r_t = -1 + k * np.arcsinh((1 + p["rtm"]) / k)
    eta = q * (1 + r_t) / (2 * (1 + q))
    A = (1 - p["r_n"] ** 2) / 4 + eta * (1 - eta) / 2
    B = eta**2 / (2 * q)
    C = eta / (2 * q) * (1 - eta / q)
    chi = (1 - 7 * p["phi"] / 16) / (1 - p["phi"]) ** 2
    G = 4 * (4 * p["phi"] / np.pi) * chi * np.sqrt(np.pi)
    return A, B, C, G, p["xi0"] ** 2


def scipy_solve(coef, ts, rtol, atol, method):
    A, B, C, G, drive = (float(x) for x in coef)

    def rhs(t, y):
        # the same variables as roughgas: y = (log T_tr, rho = T_rot / T_tr)
        T = math.exp(y[0])
        rho = y[1]
        s = math.sqrt(T)
        f_tr = G * s * T * (-A + B * rho) + drive
        f_rot = 2.0 * G * s * T * (B - C * rho)
        return [f_tr / T, (f_rot - rho * f_tr) / T]

    sol = solve_ivp(rhs, (0.0, float(ts[-1])), [0.0, 0.0], method=method, t_eval=ts, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(sol.message)
    T = np.exp(sol.y[0])
    return T, sol.y[1] * T, sol.nfev


def timed(f, *args, repeats=3):
    """Best wall time of ``repeats`` runs, the CPU time (all threads) of that run, and the output."""
    best, best_cpu = math.inf, math.inf
    out = None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(f(*args))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if wall < best:
            best, best_cpu = wall, cpu
    return best, best_cpu, out


def errors(T_tr, T_rot, ref_tr, ref_rot, T_eq, R):
    curve = np.maximum(np.max(np.abs(T_tr - ref_tr), -1), np.max(np.abs(T_rot - ref_rot), -1)) / T_eq
    steady = np.maximum(np.abs(T_tr[..., -1] / T_eq - 1), np.abs(T_rot[..., -1] / (R * T_eq) - 1))
    return curve, steady


def stats(x):
    return dict(median=float(np.median(x)), p95=float(np.percentile(x, 95)), max=float(np.max(x)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="parameter sets (default 10000)")
    ap.add_argument("--subset", type=int, default=500, help="sets solved by the scipy loop (default 500)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the parameter sample")
    ap.add_argument("--out", default=os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--methods", default="RK45,DOP853")
    ap.add_argument("--chunk", type=int, default=256, help="chunk_size of meanfield.solve_batch (default 256)")
    ap.add_argument("--replot", action="store_true", help="only redraw the table and plot from --out/results.json")
    args = ap.parse_args()
    if args.replot:
        with open(os.path.join(args.out, "results.json")) as fh:
            result = json.load(fh)
        methods = [m for m in args.methods.split(",") if m in result["rows"][0]]
        with open(os.path.join(args.out, "results.md"), "w") as fh:
            fh.write(markdown(result, methods))
        plot(result, methods, os.path.join(args.out, "error_vs_time.png"))
        return
    n, methods = args.n, args.methods.split(",")
    rng = np.random.default_rng(args.seed + 1)
    subset = np.sort(rng.choice(n, size=min(args.subset, n), replace=False))

    p = sample_params(n, args.seed)
    batch = make_batch(p)
    ss = jax.jit(jax.vmap(lambda q: mf.steady_state(q, "paper")))(batch)
    T_eq, R, slow = (np.asarray(x) for x in (ss.T_tr_eq, ss.R, ss.slow_rate))
    ts = (np.linspace(0.0, SLOW_TIMES, N_T)[None, :] / slow[:, None])
    ts_j = jnp.asarray(ts)
    print(f"{n} sets; slow rates {slow.min():.3g}..{slow.max():.3g}; T_eq {T_eq.min():.3g}..{T_eq.max():.3g}")

    # tight reference (Dopri8, rtol 1e-13), checked against scipy DOP853 on part of the subset
    ref_run = jax_solver(1e-13, 1e-15, diffrax.Dopri8())
    t0 = time.perf_counter()
    ref_tr, ref_rot, _ = (np.asarray(x) for x in jax.block_until_ready(ref_run(batch, ts_j)))
    t_ref = time.perf_counter() - t0
    coef = scipy_coefficients(p)
    check = subset[:100]
    dev = []
    for i in check:
        a, b, _ = scipy_solve([c[i] for c in coef], ts[i], 1e-13, 1e-15, "DOP853")
        dev.append(max(np.max(np.abs(a - ref_tr[i])), np.max(np.abs(b - ref_rot[i]))) / T_eq[i])
    ref_check = float(np.max(dev))
    ref_steady = errors(ref_tr, ref_rot, ref_tr, ref_rot, T_eq, R)[1]
    print(f"reference: {t_ref:.1f} s (with compile); vs scipy DOP853 1e-13 on {len(check)} sets: max {ref_check:.2e}; "
          f"its steady-state error max {ref_steady.max():.2e}")

    rows = []
    for rtol in RTOLS:
        atol = rtol / 100
        run = jax_solver(rtol, atol)
        t0 = time.perf_counter()
        compiled = run.lower(batch, ts_j).compile()
        t_compile = time.perf_counter() - t0
        t_run, c_run, out = timed(compiled, batch, ts_j, repeats=2)
        T_tr, T_rot, steps = (np.asarray(x) for x in out)
        curve, steady = errors(T_tr, T_rot, ref_tr, ref_rot, T_eq, R)
        row = dict(rtol=rtol, atol=atol, jax_plain=dict(
            compile_s=t_compile, run_s=t_run, cpu_s=c_run, per_solve_us=1e6 * t_run / n, mean_steps=float(steps.mean()),
            max_steps=int(steps.max()),
            curve_all=stats(curve), steady_all=stats(steady), curve=stats(curve[subset]), steady=stats(steady[subset])))
        print(f"rtol {rtol:.0e}: jax vmap compile {t_compile:.2f} s, run {t_run:.3f} s for {n} "
              f"({row['jax_plain']['per_solve_us']:.1f} us/solve, steps mean {steps.mean():.0f} max {steps.max()}), "
              f"curve err max {curve.max():.2e}, steady err max {steady.max():.2e}")
        run = jax_batch_solver(rtol, atol, args.chunk)
        t0 = time.perf_counter()
        compiled = run.lower(batch, ts_j).compile()
        t_compile = time.perf_counter() - t0
        t_run, c_run, out = timed(compiled, batch, ts_j)
        T_tr2, T_rot2, steps2 = (np.asarray(x) for x in out)
        # The same solves, reordered: equal up to round-off differences between batch shapes,
        # which a step-size decision can amplify to the order of the tolerance.
        diff = float(np.max(np.abs(T_tr2 - T_tr) / T_tr))
        if diff > 10 * rtol:
            raise AssertionError(f"chunked and plain vmap differ by {diff:.2e} at rtol {rtol:.0e}")
        curve2, steady2 = errors(T_tr2, T_rot2, ref_tr, ref_rot, T_eq, R)
        row["jax"] = dict(compile_s=t_compile, run_s=t_run, cpu_s=c_run, per_solve_us=1e6 * t_run / n, max_diff_vs_plain=diff,
                          mean_steps=float(steps2.mean()), max_steps=int(steps2.max()), curve_all=stats(curve2),
                          steady_all=stats(steady2), curve=stats(curve2[subset]), steady=stats(steady2[subset]))
        print(f"           jax sorted chunks of {args.chunk}: compile {t_compile:.2f} s, run {t_run:.3f} s "
              f"({row['jax']['per_solve_us']:.1f} us/solve, cpu {c_run:.3f} s)")
        for method in methods:
            c_err, s_err, nfev = [], [], []
            t0, c0 = time.perf_counter(), time.process_time()
            sols = [scipy_solve([c[i] for c in coef], ts[i], rtol, atol, method) for i in subset]
            t_loop, c_loop = time.perf_counter() - t0, time.process_time() - c0
            for i, (a, b, nf) in zip(subset, sols):
                ce, se = errors(a, b, ref_tr[i], ref_rot[i], T_eq[i], R[i])
                c_err.append(ce)
                s_err.append(se)
                nfev.append(nf)
            row[method] = dict(subset_s=t_loop, scaled_s=t_loop * n / len(subset), per_solve_us=1e6 * t_loop / len(subset),
                               scaled_cpu_s=c_loop * n / len(subset),
                               mean_nfev=float(np.mean(nfev)), curve=stats(np.array(c_err)), steady=stats(np.array(s_err)))
            print(f"           scipy {method}: {t_loop:.1f} s (cpu {c_loop:.1f} s) for {len(subset)} -> {row[method]['scaled_s']:.0f} s for {n}, "
                  f"curve err max {max(c_err):.2e}, steady err max {max(s_err):.2e}")
        rows.append(row)

    machine = dict(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                   cpu_count=os.cpu_count(), jax=jax.__version__, diffrax=diffrax.__version__,
                   roughgas=roughgas.__version__, devices=[str(d) for d in jax.devices()],
                   load_avg_at_end=os.getloadavg())
    result = dict(n=n, subset=len(subset), seed=args.seed, sample_times=N_T, slow_times=SLOW_TIMES, chunk=args.chunk,
                  reference=dict(solver="diffrax Dopri8", rtol=1e-13, atol=1e-15, vs_scipy_dop853_max=ref_check,
                                 steady_error_max=float(ref_steady.max())),
                  machine=machine, rows=rows, equal_error=equal_error_ratios(rows, methods))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.json"), "w") as fh:
        json.dump(result, fh, indent=2)
    with open(os.path.join(args.out, "results.md"), "w") as fh:
        fh.write(markdown(result, methods))
    plot(result, methods, os.path.join(args.out, "error_vs_time.png"))
    print(markdown(result, methods))


def equal_error_ratios(rows, methods, stat="max"):
    """For each JAX tolerance, scipy's (log-log interpolated) time for N solves at the same
    error on the common subset, divided by JAX's time: for both JAX variants, both error
    measures (curve, steady) and both clocks (wall, CPU)."""
    out = []
    for key in ("curve", "steady"):
        for variant in ("jax", "jax_plain"):
            jt = np.array([r[variant]["run_s"] for r in rows])
            jc = np.array([r[variant]["cpu_s"] for r in rows])
            je = np.array([r[variant][key][stat] for r in rows])
            for method in methods:
                se = np.array([r[method][key][stat] for r in rows])
                order = np.argsort(se)

                def at(e, col):
                    y = np.array([r[method][col] for r in rows])[order]
                    return float(np.exp(np.interp(np.log(e), np.log(se[order]), np.log(y))))

                for e, t, c in zip(je, jt, jc):
                    if se.min() <= e <= se.max():
                        t_s, c_s = at(e, "scaled_s"), at(e, "scaled_cpu_s")
                        out.append(dict(error_kind=key, variant=variant, method=method, error=float(e), jax_s=float(t),
                                        scipy_s=t_s, ratio=t_s / float(t), jax_cpu_s=float(c), scipy_cpu_s=c_s,
                                        cpu_ratio=c_s / float(c)))
    return out


VARIANT_NAMES = {"jax": "sorted chunks", "jax_plain": "one vmap"}


def markdown(res, methods):
    n, sub = res["n"], res["subset"]
    lines = [
        f"N = {n} parameter sets; the scipy loop runs on a random subset of {sub} and its times are scaled by "
        f"N/{sub}. Errors are the maximum over the same {sub} sets, relative to T_tr^eq (JAX's error over all "
        f"N sets is in results.json). JAX times are the best of 3 runs (2 for 'one vmap') after compilation, with that run's CPU time in brackets; 'one vmap' is "
        f"jit(vmap(solve)) over all N sets, 'sorted chunks' the same vmapped solve over chunks of {res['chunk']} "
        "sets sorted by predicted stiffness (meanfield.solve_batch; see README).",
        "",
        "| rtol | JAX compile [s] | JAX one vmap [s] | JAX sorted chunks [s] (cpu) | "
        + " | ".join(f"scipy {m} loop [s] (cpu)" for m in methods)
        + " | JAX curve err | " + " | ".join(f"{m} curve err" for m in methods)
        + " | JAX steady err | " + " | ".join(f"{m} steady err" for m in methods) + " | JAX steps mean / max |",
        "|" + "---|" * (4 + 3 * len(methods) + 3),
    ]
    for r in res["rows"]:
        j = r["jax"]
        lines.append(
            f"| {r['rtol']:.0e} | {r['jax_plain']['compile_s']:.1f} | {r['jax_plain']['run_s']:.2f} | "
            f"{j['run_s']:.3f} ({j['cpu_s']:.3f}) | "
            + " | ".join(f"{r[m]['scaled_s']:.1f} ({r[m]['scaled_cpu_s']:.1f})" for m in methods)
            + f" | {j['curve']['max']:.1e} | " + " | ".join(f"{r[m]['curve']['max']:.1e}" for m in methods)
            + f" | {j['steady']['max']:.1e} | " + " | ".join(f"{r[m]['steady']['max']:.1e}" for m in methods)
            + f" | {j['mean_steps']:.0f} / {j['max_steps']} |"
        )
    lines += ["", "Speed ratio at equal error (scipy's time for N solves interpolated log-log at JAX's error; "
              "wall = elapsed time, cpu = process CPU time of all threads):", "",
              "| error measure | JAX variant | scipy method | error | JAX wall [s] | scipy wall [s] | wall ratio "
              "| JAX cpu [s] | scipy cpu [s] | cpu ratio |", "|---|---|---|---|---|---|---|---|---|---|"]
    for e in res["equal_error"]:
        lines.append(f"| {e['error_kind']} | {VARIANT_NAMES[e['variant']]} | {e['method']} | {e['error']:.1e} | "
                     f"{e['jax_s']:.3f} | {e['scipy_s']:.1f} | {e['ratio']:.0f}x | {e['jax_cpu_s']:.3f} | "
                     f"{e['scipy_cpu_s']:.1f} | {e['cpu_ratio']:.0f}x |")
    lines += ["", f"Reference: {res['reference']['solver']} rtol {res['reference']['rtol']:g}; "
              f"max deviation from scipy DOP853 (rtol 1e-13) {res['reference']['vs_scipy_dop853_max']:.1e}; "
              f"its own steady-state error {res['reference']['steady_error_max']:.1e}. "
              f"Load average at the end: {', '.join(f'{x:.1f}' for x in res['machine']['load_avg_at_end'])}.", ""]
    return "\n".join(lines)


def plot(res, methods, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), layout="constrained")
    rows = res["rows"]
    for ax, key, title in zip(axes, ("curve", "steady"), ("curve error vs tight reference", "steady-state error vs closed form")):
        for variant, style, label in (("jax", "o-", f"roughgas solve_batch (vmap, sorted chunks of {res['chunk']})"),
                                      ("jax_plain", "o:", "roughgas jit+vmap, one batch")):
            ax.loglog([r[variant]["cpu_s"] for r in rows], [r[variant][key]["max"] for r in rows], style, label=label)
        for m, mk in zip(methods, "sd^v"):
            ax.loglog([r[m]["scaled_cpu_s"] for r in rows], [r[m][key]["max"] for r in rows], mk + "--",
                      label=f"scipy solve_ivp {m}, Python loop")
        for r in rows:
            ax.annotate(f"{r['rtol']:.0e}", (r["jax"]["cpu_s"], r["jax"][key]["max"]), fontsize=6,
                        textcoords="offset points", xytext=(3, 3))
        ax.set_xlabel(f"CPU time for {res['n']} solves [s] (process time, all threads)")
        ax.set_ylabel(f"max error / T_tr^eq over {res['subset']} sets")
        ax.set_title(title)
        ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=8)
    fig.suptitle("Mean-field solves: speed against error (labels: rtol; Tsit5 in roughgas)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
