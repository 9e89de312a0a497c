"""Speed against error of the soft-sphere engine, the error taken against the truth.

The soft-sphere engine stands in for hard discs colliding by the three-parameter rule
(r_n = 0.95, r_t^m = 0.4, mu = 0.5 here, the paper's Fig. 2 gas). Its numerics are the contact
duration t_n and the steps per contact t_n / dt (defaults: t_n = min(0.02 / nu, 0.01 d sqrt(m/T))
with nu the Enskog collision frequency at T_ref, 20 steps; ``roughgas.simulate``). This script
sweeps both, as multiples of the default t_n, against two references of the same rule:

* ``dilute``: phi = 0.05, against the project's DSMC (``roughgas.dsmc``, molecular chaos
  holds there, so DSMC is the hard-sphere gas). N = 1000. Here the overlap bound 0.01 d sqrt(m/T) sets the
  default t_n (~0.0024 mean free times), not the 0.02 mean free times. Each point is one vmapped
  batch of SEEDS seeds; DSMC runs DSMC_SEEDS seeds of the same N, protocol and window. Errors:
  the seed scatter of the window means (sd / sqrt(seeds)), combined with the reference's.
* ``dense``: phi = 0.34, N = 11025 (paper-fig2-rtm0.4), against the event-driven engine
  (``roughgas.ed``): the ED run of ``benchmarks/ed/collective_long.json`` (300 time units, last half;
  a current ED run of collective.json's 100-unit protocol checks it and times ED). One soft run per point, window the
  last 80% of DURATION (+1 time unit of smooth elastic equilibration from the lattice), blocking
  errors (``roughgas.output.measured_steady_state``). These runs are also the soft rows of
  ``benchmarks/ed/vs_engines.py`` (it reads them from error_cost.json).

Both start at the MF (coulomb closure) steady state (T_tr^eq, spins at T_rot^eq kept through the
smooth equilibration). Cost: wall seconds after compilation per unit of simulated time (of one
system) and per collision, with the load average recorded at every point; the map is only as
good as this shared 2-core host (load varies while it runs; the ratios within one stage are the
meaningful part). Each point is cached in error_cost.json with the hashes of the files that
define the soft numerics (contact.py, integrator.py, multistep.py, simulate.py); a point whose
hashes differ from the checkout is re-run, so the study re-runs only what a code change touches
(a change shown to keep the results is recorded in equivalent_code.json: ``benchmarks/_numerics.py``).

    .venv/bin/python benchmarks/simulator/error_cost.py [dilute] [dense] [--table-only] [--force] [--reference]

(--reference re-runs the references only; --force every point; EC_POINTS="1x10,2x20" visits only
those grid points, in that order, keeping the other cached rows.) ~25 min at load 7.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

from _common import HERE, machine, markdown_table, save
from _numerics import numerics_hashes, same_numerics

from roughgas import dsmc, ed
from roughgas import meanfield as mf
from roughgas import simulate
from roughgas.output import driven_meanfield_params, measured_steady_state
from roughgas.scenes import load_scene

REPO = HERE.parent.parent
SEEDS = int(os.environ.get("EC_SEEDS", 4))
DSMC_SEEDS = 16
#: DSMC's kick saw-tooth fine enough not to move R (0.1 moved R by ~1.3% at mu = 0.5: tests)
KICK_SAWTOOTH = 0.02
#: N = 1000: the overlap-limited default t_n makes the dilute gas ~0.9 wall s per time unit of one
#: system on this host (load 7), so 4 seeds x 40 time units (~7 t_c) is ~2.5 min a point
DILUTE_N, DILUTE_DURATION = 1000, float(os.environ.get("EC_DILUTE_DURATION", 40.0))
DENSE_DURATION = float(os.environ.get("EC_DENSE_DURATION", 25.0))
DENSE_WINDOW = 0.8
#: (multiple of the default t_n, steps per contact); (1, 20) is the default.
GRIDS = {
    "dilute": [(1.0, 20.0), (1.0, 10.0), (2.0, 20.0), (2.0, 10.0), (1.0, 40.0)],
    "dense": [(1.0, 20.0), (1.0, 10.0), (2.0, 20.0), (2.0, 10.0), (0.5, 20.0)],
}
#: result name (error_cost.json/.md/.png); another name lets a second process add points without
#: racing the first for the file (merge its rows afterwards)
NAME = os.environ.get("EC_NAME", "error_cost")


def code_hashes() -> dict:
    """Hashes of the soft numerics files, a proven-equivalent change mapped to the hash it reproduces."""
    return numerics_hashes()


def mf_start(scene):
    ss = mf.steady_state(driven_meanfield_params(scene), "coulomb")
    return scene.replace(**{"protocol.initial_temperature": float(ss.T_tr_eq),
                            "protocol.initial_spin_temperature": float(ss.T_rot_eq)}), ss


def dilute_scene():
    base = load_scene("paper-fig2-rtm0.4").replace(**{"particles.N": DILUTE_N, "particles.area_fraction": 0.05})
    s, ss = mf_start(base)
    t_skip = 1.2 * float(ss.t_c)  # the MF relaxation time; spins start at T_rot^eq already
    return s.replace(**{"protocol.equilibration_time": 0.5, "protocol.duration": DILUTE_DURATION,
                        "protocol.sample_interval": 0.25}), ss, t_skip


def dense_scene():
    s, ss = mf_start(load_scene("paper-fig2-rtm0.4"))
    return s.replace(**{"protocol.equilibration_time": 1.0, "protocol.duration": DENSE_DURATION,
                        "protocol.sample_interval": 0.1}), ss


def window_means(r, t_skip):
    keep = np.asarray(r.t) >= t_skip
    t_tr, t_rot = np.asarray(r.T_tr)[keep], np.asarray(r.T_rot)[keep]
    return float(t_tr.mean()), float(t_rot.mean()), float(t_rot.mean() / t_tr.mean())


def seed_stats(runs, t_skip) -> dict:
    m = np.array([window_means(r, t_skip) for r in runs])
    mean, err = m.mean(axis=0), m.std(axis=0, ddof=1) / np.sqrt(len(runs))
    return {k: float(v) for k, v in zip(("T_tr", "T_rot", "R"), mean)} | {
        f"{k}_err": float(v) for k, v in zip(("T_tr", "T_rot", "R"), err)}


def cost(runs, scene, wall, compile_s) -> dict:
    run_s = max(wall - compile_s, 1e-9)
    p = scene.protocol
    simulated = p.equilibration_time + p.duration
    coll = sum(float(np.asarray(r.collisions)[-1]) for r in runs)  # since t = 0, all seeds
    return dict(wall_s=wall, compile_s=compile_s, s_per_time=run_s / (len(runs) * simulated),
                s_per_collision=run_s * p.duration / simulated / max(coll, 1.0), collisions=coll,
                load1=os.getloadavg()[0])


def reference_dilute(scene, t_skip) -> dict:
    reps = [scene.replace(**{"protocol.seed": 1000 + j}) for j in range(DSMC_SEEDS)]
    t0 = time.perf_counter()
    runs = dsmc.run_batch(reps, kick_sawtooth=KICK_SAWTOOTH)
    wall = time.perf_counter() - t0
    out = dict(engine="dsmc (sequential)", seeds=DSMC_SEEDS, kick_sawtooth=KICK_SAWTOOTH, **seed_stats(runs, t_skip))
    out.update(cost(runs, scene, wall, sum(r.info.get("compile_s", 0.0) for r in runs) / len(runs)))
    out["s_per_time"] = (wall - out["compile_s"]) / (DSMC_SEEDS * (scene.protocol.equilibration_time + scene.protocol.duration))
    return out


def reference_dense() -> dict:
    """ED at N = 11025: the 300-unit run of collective_long.json (reused), and a current run of the
    100-unit protocol of collective.json (wall time, and a check against that run's trajectory)."""
    coll = json.loads((REPO / "benchmarks" / "ed" / "collective.json").read_text())
    long = json.loads((REPO / "benchmarks" / "ed" / "collective_long.json").read_text())
    ref = next(r for r in long["ed"] if r["N"] == 11025)
    short = next(r for r in coll["ed"] if r["N"] == 11025)
    scene = load_scene(coll["scene"]).replace(**{"protocol.duration": coll["duration"]})
    t0 = time.perf_counter()
    r = ed.run(scene)
    wall = time.perf_counter() - t0
    s = measured_steady_state(r)
    simulated = scene.protocol.equilibration_time + scene.protocol.duration
    out = dict(engine="ed", source="benchmarks/ed/collective_long.json (N = 11025, last half of 300 time units)",
               source_commit=long["machine"].get("commit"), T_tr=ref["T_tr"], T_tr_err=ref["T_tr_err"],
               R=ref["R"], R_err=ref["R_err"], T_rot=ref["R"] * ref["T_tr"],
               # T_rot's error from those of T_tr and R as if independent (collective_long.json has no
               # T_rot_err; an upper bound: the two are correlated)
               T_rot_err=ref["R"] * ref["T_tr"] * float(np.hypot(ref["T_tr_err"] / ref["T_tr"], ref["R_err"] / ref["R"])),
               current=dict(T_tr=s["T_tr"], T_tr_err=s["T_tr_err"], T_rot=s["T_rot"], T_rot_err=s["T_rot_err"],
                            R=s["R"], R_err=s["R_err"], collision_frequency=s.get("collision_frequency"), wall_s=wall, compile_s=r.info.get("compile_s", 0.0),
                            collisions_per_s=r.info.get("collisions_per_s"), load1=os.getloadavg()[0],
                            s_per_time=(wall - r.info.get("compile_s", 0.0)) / simulated, simulated=simulated,
                            commit=machine().get("commit")))
    # the current code against the 100-unit run of the same scene and seed: the same trajectory or not
    out["current"]["same_trajectory_as_100_unit_run"] = bool(abs(s["T_tr"] - short["T_tr"]) < 1e-9 * short["T_tr"])
    out["s_per_time"] = out["current"]["s_per_time"]
    return out


def soft_point(stage, scene, mult, spc, t_skip) -> dict:
    t_n0 = simulate.default_contact_time(scene)
    over = {"numerics.contact_time": mult * t_n0, "numerics.steps_per_contact": spc}
    t0 = time.perf_counter()
    if stage == "dilute":
        runs = simulate.run_batch([scene.replace(**over, **{"protocol.seed": 100 + k}) for k in range(SEEDS)])
        wall = time.perf_counter() - t0
        stats = seed_stats(runs, t_skip)
    else:
        runs = [simulate.run(scene.replace(**over))]
        wall = time.perf_counter() - t0
        s = measured_steady_state(runs[0], DENSE_WINDOW)
        stats = {k: s[k] for k in ("T_tr", "T_tr_err", "T_rot", "T_rot_err", "R", "R_err")}
        stats.update(T_tr_local=s.get("T_tr_local"), T_tr_local_err=s.get("T_tr_local_err"),
                     reliable=s["reliable"], collision_frequency=s.get("collision_frequency"))
    info = runs[0].info
    row = dict(t_n_multiple=mult, steps_per_contact=spc, t_n=info["t_n"], dt=info["dt"], seeds=len(runs),
               window_fallbacks=info.get("window_fallbacks"), tangential_model=info.get("tangential_model"),
               hashes=code_hashes(), **stats)
    row.update(cost(runs, scene, wall, info.get("compile_s", 0.0)))
    return row


def derived(rows, ref, tau) -> None:
    for r in rows:
        if "failed" in r:
            continue
        r["t_n_over_tau"] = r["t_n"] / tau
        nu_ref = ref.get("current", {}).get("collision_frequency")
        if nu_ref and r.get("collision_frequency"):  # dense: soft against ED, both measured over their windows
            r["nu_over_ed"] = r["collision_frequency"] / nu_ref
        for k in ("T_tr", "T_rot", "R"):
            r[f"err_{k}"] = r[k] / ref[k] - 1.0
            r[f"err_{k}_sigma"] = float(np.hypot(r[f"{k}_err"] / ref[k], ref[f"{k}_err"] * r[k] / ref[k] ** 2))


def run_stage(stage, data, force) -> None:
    st = data.setdefault(stage, {})
    if stage == "dilute":
        scene, ss, t_skip = dilute_scene()
    else:
        (scene, ss), t_skip = dense_scene(), None
    st.update(theory=ss.as_dict(), tau=1.0 / float(ss.omega), t_skip=t_skip, default_t_n=simulate.default_contact_time(scene),
              N=scene.particles.N, area_fraction=scene.particles.area_fraction, duration=scene.protocol.duration,
              equilibration=scene.protocol.equilibration_time)
    if force or "--reference" in sys.argv or "reference" not in st:
        st["reference"] = reference_dilute(scene, t_skip) if stage == "dilute" else reference_dense()
        print(stage, "reference", json.dumps(st["reference"]), flush=True)
        save_all(data)
    old = {(r["t_n_multiple"], r["steps_per_contact"]): r for r in st.get("rows", [])}
    rows, now = [], code_hashes()
    for mult, spc in points(stage):
        r = old.get((mult, spc))
        if force or r is None or not same_numerics(r.get("hashes"), now):
            try:
                r = soft_point(stage, scene, mult, spc, t_skip)
            except simulate.SimulationError as e:  # e.g. the overlap guard: part of the map
                r = dict(t_n_multiple=mult, steps_per_contact=spc, failed=str(e), hashes=now)
            print(stage, json.dumps(r), flush=True)
        rows.append(r)
        done = {(q["t_n_multiple"], q["steps_per_contact"]) for q in rows}
        st["rows"] = rows + [x for k, x in old.items() if k not in done]  # keep cached points not yet revisited
        save_all(data)
    st["rows"] = rows + [x for k, x in old.items() if k not in {(q["t_n_multiple"], q["steps_per_contact"]) for q in rows}]


def points(stage):
    """The grid points to (re)visit, in order: EC_POINTS="MULTxSTEPS,..." (e.g. "1x10,2x20") picks some
    and their order (the others keep their cached rows, whatever their hashes), default all of GRIDS."""
    sel = os.environ.get("EC_POINTS")
    if not sel:
        return GRIDS[stage]
    want = [tuple(float(v) for v in p.split("x")) for p in sel.split(",")]
    return [p for p in want if p in GRIDS[stage]]


def save_all(data) -> None:
    from roughgas.io import write_json_atomic

    write_json_atomic(HERE / f"{NAME}.json", data)


COLUMNS = [("t_n_multiple", "t_n / default"), ("t_n_over_tau", "t_n/tau"), ("steps_per_contact", "t_n/dt"),
           ("window_fallbacks", "window redos"),
           ("s_per_time", "wall s / time unit"), ("s_per_collision", "wall s / collision"), ("load1", "load"),
           ("T_tr", "T_tr"), ("err_T_tr", "T_tr err"), ("err_T_tr_sigma", "+-"), ("err_T_rot", "T_rot err"),
           ("err_T_rot_sigma", "+-"), ("R", "R"), ("err_R", "R err"), ("err_R_sigma", "+-")]


def tabulate(data) -> str:
    out = []
    for stage, title in (("dilute", "phi = 0.05 against DSMC"), ("dense", "phi = 0.34 against ED")):
        st = data.get(stage)
        if not st or not st.get("rows"):
            continue
        ref = st["reference"]
        now = code_hashes()
        stale = [r for r in st["rows"] if not same_numerics(r.get("hashes"), now)]  # made with other numerics code: listed apart
        fresh = [r for r in st["rows"] if same_numerics(r.get("hashes"), now)]
        derived(st["rows"], ref, st["tau"])
        if stage == "dilute":
            how = (f"N = {st['N']}, {st['rows'][0]['seeds']} seeds x {st['duration']:g} time units per point "
                   f"(+{st['equilibration']:g} smooth equilibration), window t > {st['t_skip']:.3g}; reference DSMC "
                   f"(sequential, kick saw-tooth {ref['kick_sawtooth']}), {ref['seeds']} seeds of the same N and window: "
                   f"T_tr = {ref['T_tr']:.4f} +- {ref['T_tr_err']:.4f}, T_rot = {ref['T_rot']:.4f} +- {ref['T_rot_err']:.4f}, "
                   f"R = {ref['R']:.4f} +- {ref['R_err']:.4f} (DSMC {ref['s_per_time']:.3g} wall s per time unit of one system). "
                   f"Errors: seed scatter of both.")
        else:
            cur = ref["current"]
            how = (f"N = {st['N']}, one run of {st['duration']:g} time units per point (+{st['equilibration']:g} smooth "
                   f"equilibration from the lattice), window the last {DENSE_WINDOW:.0%}, blocking errors; reference ED "
                   f"({ref['source']}): T_tr = {ref['T_tr']:.4f} +- {ref['T_tr_err']:.4f}, R = {ref['R']:.4f} +- "
                   f"{ref['R_err']:.4f}; the current ED run of that scene gives T_tr = {cur['T_tr']:.4f} +- "
                   f"{cur['T_tr_err']:.4f}, R = {cur['R']:.4f} +- {cur['R_err']:.4f} over 100 time units "
                   f"at {cur['s_per_time']:.3g} wall s per time unit (load {cur['load1']:.1f}).")
        out.append(f"### {title}\n\n{how} tau = 1/nu_Enskog at the MF T_tr^eq = {st['tau']:.4g}; default t_n = "
                   f"{st['default_t_n']:.4g} = {st['default_t_n'] / st['tau']:.3g} tau.\n\n"
                   + markdown_table([r for r in fresh if "failed" not in r], COLUMNS)
                   + "".join(f"\nt_n x {r['t_n_multiple']:g}, {r['steps_per_contact']:g} steps per contact: stopped ({r['failed']})\n"
                             for r in fresh if "failed" in r)
                   + ("\nNot re-run with this code (numerics files of another commit; in error_cost.json): "
                      + "; ".join(f"t_n x {r['t_n_multiple']:g}, {r['steps_per_contact']:g} steps (contact.py "
                                  f"{r.get('hashes', {}).get('contact.py')}): T_tr {100 * r['err_T_tr']:+.1f}%, "
                                  f"R {100 * r['err_R']:+.1f}%" for r in stale if "failed" not in r) + ".\n" if stale else ""))
    return "\n".join(out)


def main() -> None:
    path = HERE / f"{NAME}.json"
    data = json.loads(path.read_text()) if path.exists() else {}
    if data.get("format") != 2:  # the previous study (error against the stiffest soft run) is replaced
        data = {"format": 2}
    stages = [a for a in sys.argv[1:] if a in GRIDS] or ([] if "--table-only" in sys.argv else list(GRIDS))
    if stages:  # --table-only keeps the machine facts of the runs
        data["machine"] = machine()
    for stage in stages:
        run_stage(stage, data, "--force" in sys.argv)
    table = tabulate(data)
    save(NAME, data, table)
    plot(data)
    print(table)


def plot(data) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.plotting import save_and_close

    stages = [s for s in ("dilute", "dense") if data.get(s, {}).get("rows")]
    if not stages:
        return
    fig, axes = plt.subplots(len(stages), 3, figsize=(15, 4 * len(stages)), constrained_layout=True, squeeze=False)
    for row_axes, stage in zip(axes, stages):
        st = dict(data[stage], rows=[r for r in data[stage]["rows"] if same_numerics(r.get("hashes"))])
        ref = "DSMC, phi = 0.05" if stage == "dilute" else "ED, phi = 0.34"
        for ax, key in zip(row_axes, ("T_tr", "T_rot", "R")):
            for spc in sorted({r["steps_per_contact"] for r in st["rows"]}):
                sel = sorted((r for r in st["rows"] if r["steps_per_contact"] == spc and "failed" not in r),
                             key=lambda r: r["s_per_time"])
                ax.errorbar([r["s_per_time"] for r in sel], [100 * r[f"err_{key}"] for r in sel],
                            yerr=[100 * r[f"err_{key}_sigma"] for r in sel], marker="o", capsize=3,
                            label=f"{spc:g} steps per contact")
                for r in sel:
                    ax.annotate(f"t_n x{r['t_n_multiple']:g}", (r["s_per_time"], 100 * r[f"err_{key}"]), fontsize=7,
                                xytext=(3, 3), textcoords="offset points")
            ax.axhline(0, color="0.5", lw=0.8)
            ax.set_xscale("log")
            ax.set_xlabel("wall s per unit of simulated time (one system, after compile)")
            ax.set_ylabel(f"{key} error against {ref} [%]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    save_and_close(fig, HERE / f"{NAME}.png", dpi=100)


if __name__ == "__main__":
    sys.exit(main())
