"""Peer benchmark: the roughgas soft-sphere engine against LAMMPS on the same scene.

Same N = 11025, area fraction 0.34, contact law (k_n, gamma_n, k_t, mu), time step, driving
amplitude and protocol (lattice start, elastic smooth equilibration, then driving at t = 0);
LAMMPS runs serially on one thread (``lammps_gas.py``, mapping documented there). Measured:
particle-steps per second of each in the same invocation, and the steady T_tr, T_rot, R over
the second half of the run with blocking errors. The like-for-like rows run roughgas with
``collision.tangential_model = "cundall_strack"`` (the spring LAMMPS's ``tangential linear_history``
also integrates); a second row per scene times the engine's default law (``impulse_ratio``, windowed)
against the same LAMMPS run, in the same invocation. Both start at the MF steady temperatures
(T_tr^eq, and spins at T_rot^eq kept through the smooth equilibration) so that a run of
DURATION = 4 (about 4 relaxation times t_c) is steady over its second half. Also one binary collision in LAMMPS with the
engine's parameters (r_n, sticking r_t against their targets).

    .venv/bin/python benchmarks/simulator/peer.py          # ~7 min on 2 shared cores

LAMMPS's Python: $LAMMPS_PYTHON (default ~/lammps-venv/bin/python), a venv with
``pip install "lammps[mpi]"`` (brings the mpich wheel whose libmpi.so.12 lammps_gas.py preloads).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from _common import HERE, machine, markdown_table, save

from roughgas import meanfield as mf
from roughgas import simulate
from roughgas.contact import ContactLaw
from roughgas.output import RunResult, driven_meanfield_params, measured_steady_state
from roughgas.scenes import load_scene

LAMMPS_PYTHON = os.environ.get("LAMMPS_PYTHON", os.path.expanduser("~/lammps-venv/bin/python"))
DURATION = float(os.environ.get("PEER_DURATION", 4.0))
EQUILIBRATION = 1.0
#: finite mu: LAMMPS's cap xmu F_n and roughgas's mu F_n agree everywhere (mu = inf cannot be
#: mapped exactly: LAMMPS caps at xmu <= 1e4, which is 0 while the clipped F_n is 0); smooth
#: (k_t = 0) checks the normal law and the driving alone.
SCENES = os.environ.get("PEER_SCENES", "paper-fig3-mu0.5,paper-fig1-rtm-1").split(",")
#: timing rounds per scene: round 1 is the runs whose steady states are reported; each further
#: round re-times windowed spring, LAMMPS and impulse_ratio back to back (compiled once), so that
#: a shared host's changing load shows up as a spread of the per-round ratios, not as one number
ROUNDS = int(os.environ.get("PEER_ROUNDS", 2))


def lammps(cfg: dict) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cin, cout = os.path.join(tmp, "in.json"), os.path.join(tmp, "out.json")
        json.dump(cfg, open(cin, "w"))
        env = dict(os.environ, OMP_NUM_THREADS="1")
        subprocess.run([LAMMPS_PYTHON, str(HERE / "lammps_gas.py"), cin, cout], check=True, env=env)
        return json.load(open(cout))


def lammps_config(scene, info: dict, mode: str) -> dict:
    t_n = info["t_n"]
    el = ContactLaw.from_restitution(1.0, -1.0, 0.0, t_n).describe()
    return dict(
        mode=mode, N=scene.particles.N, L=scene.particles.box_length, dt=info["dt"], t_n=t_n,
        k_n=info["k_n"], gamma_n=info["gamma_n"], k_t=info["k_t"], mu=scene.collision.friction,
        elastic=dict(k_n=el["k_n"], gamma_n=el["gamma_n"], k_t=el["k_t"]),
        equilibration_time=scene.protocol.equilibration_time, duration=scene.protocol.duration,
        sample_interval=scene.protocol.sample_interval, xi0=scene.driving.xi0,
        kick_interval=int(info.get("kick_interval_steps", 1)),
        T0=scene.protocol.initial_temperature, T_rot0=scene.protocol.initial_spin_temperature,
        seed=scene.protocol.seed + 17,
    )


def engine_binary(law: ContactLaw, dt: float) -> dict:
    """The same two binary collisions as lammps_gas.binary, in roughgas's integrator."""
    import jax
    import jax.numpy as jnp

    from roughgas import integrator as ig
    from roughgas import neighbors as nb

    out = {}
    t_n = float(law.contact_time())
    for case, b in (("head_on", 0.0), ("oblique", 0.1)):
        pos = np.array([[8.0, 10.0 - 2 * b], [11.0, 10.0 + 2 * b]])
        vel = np.array([[0.5, b], [-0.5, -b]])
        spec, _ = nb.allocate(pos, 20.0, 1.0, 0.3)
        cfg = ig.Config(spec=spec, radius=0.5, mass=1.0, inertia_factor=0.4, skin=0.3)
        init, step = ig.make_stepper(cfg)
        params = ig.Params(law=law, xi0=0.0, dt=dt, kick_dt=dt)
        s = init(jnp.asarray(pos), jnp.asarray(vel), jnp.zeros(2), params)
        advance = jax.jit(lambda z, n: jax.lax.fori_loop(0, n, lambda i, y: step(y, params), z), static_argnums=1)

        def frame(z):
            d = np.asarray(z.position[1] - z.position[0])
            n = d / np.linalg.norm(d)
            g = np.asarray(z.velocity[0] - z.velocity[1])
            w = np.asarray(z.spin)
            return float(g @ n), float(g @ np.array([-n[1], n[0]]) + 0.5 * (w[0] + w[1]))

        s = advance(s, int(2.0 / dt) - 5)
        gn0, gct0 = frame(s)
        s = advance(s, int(3 * t_n / dt) + 20)
        gn1, gct1 = frame(s)
        out[case] = {"r_n": -gn1 / gn0}
        if b > 0:
            out[case]["r_t"] = -gct1 / gct0
    return out


def main() -> None:
    facts = machine()
    rows, imp_rows, runs = [], [], {}
    for name in SCENES:
        scene = load_scene(name)
        ss = mf.steady_state(driven_meanfield_params(scene), "paper")
        # start both engines at the MF steady temperatures so a short run reaches its steady state
        scene = scene.replace(**{"protocol.duration": DURATION, "protocol.equilibration_time": EQUILIBRATION,
                                 "protocol.initial_temperature": float(ss.T_tr_eq),
                                 "protocol.initial_spin_temperature": float(ss.T_rot_eq)})
        runs_ours, walls = {}, {}
        for label, stepping, model in (("uniform", "uniform", "cundall_strack"), ("windowed", "windowed", "cundall_strack"),
                                       ("impulse_ratio", "windowed", "impulse_ratio")):
            t0 = time.perf_counter()
            runs_ours[label] = simulate.run(scene.replace(**{"numerics.stepping": stepping,
                                                             "collision.tangential_model": model}))
            walls[label] = time.perf_counter() - t0
        ours, uni, imp = runs_ours["windowed"], runs_ours["uniform"], runs_ours["impulse_ratio"]
        info = ours.info
        cfg = lammps_config(scene, info, "gas")
        lam = lammps(cfg)
        lam_res = RunResult(np.array(lam["t"]), np.array(lam["T_tr"]), np.array(lam["T_rot"]),
                            np.zeros(len(lam["t"])), {"N": scene.particles.N})
        s_ours = measured_steady_state(ours)
        s_uni = measured_steady_state(uni)
        s_lam = measured_steady_state(lam_res)
        s_imp = measured_steady_state(imp)
        diff = s_ours["T_tr"] - s_lam["T_tr"]
        diff_err = float(np.hypot(s_ours["T_tr_err"], s_lam["T_tr_err"]))
        n, dt = scene.particles.N, info["dt"]
        # wall seconds per unit of simulated time: N particle-steps per step, 1/dt steps per time unit
        per_time = {k: n / (psps * dt) for k, psps in (("uniform", uni.info["particle_steps_per_s"]),
                                                        ("windowed", info["particle_steps_per_s"]),
                                                        ("impulse_ratio", imp.info["particle_steps_per_s"]),
                                                        ("lammps", lam["particle_steps_per_s"]))}
        assert imp.info["dt"] == dt, "both laws must run at the same dt for the per-time ratio"
        rounds = [dict(per_time, load1=os.getloadavg()[0])]
        simulated = scene.protocol.equilibration_time + scene.protocol.duration
        for _ in range(ROUNDS - 1):
            # CPU seconds too (compiled already: these runs do not compile): under a shared host's
            # load they move less than wall seconds; ours may use both cores, LAMMPS one
            c0 = time.process_time()
            t_w = simulate.run(scene.replace(**{"collision.tangential_model": "cundall_strack"})).info
            c1 = time.process_time()
            u0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t_l = lammps(cfg)
            u1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            c2 = time.process_time()
            t_i = simulate.run(scene.replace(**{"collision.tangential_model": "impulse_ratio"})).info
            c3 = time.process_time()
            lam_cpu = (u1.ru_utime + u1.ru_stime) - (u0.ru_utime + u0.ru_stime)
            rounds.append(dict(windowed=n / (t_w["particle_steps_per_s"] * dt), lammps=n / (t_l["particle_steps_per_s"] * dt),
                               impulse_ratio=n / (t_i["particle_steps_per_s"] * dt), load1=os.getloadavg()[0],
                               cpu_s_per_time=dict(windowed=(c1 - c0) / simulated, lammps=lam_cpu / simulated,
                                                   impulse_ratio=(c3 - c2) / simulated)))
            print("round", json.dumps(rounds[-1]), flush=True)
        ratio_w = [r["lammps"] / r["windowed"] for r in rounds]
        ratio_i = [r["lammps"] / r["impulse_ratio"] for r in rounds]
        per_time = {k: float(np.median([r[k] for r in rounds])) if k != "uniform" else v for k, v in per_time.items()}
        row = dict(
            scene=name, N=n, dt=dt, t_n=info["t_n"], kick_interval=cfg["kick_interval"],
            uniform_psps=uni.info["particle_steps_per_s"], ours_psps=info["particle_steps_per_s"],
            lammps_psps=lam["particle_steps_per_s"],
            ratio_per_step=uni.info["particle_steps_per_s"] / lam["particle_steps_per_s"],
            ratio=float(np.median(ratio_w)), ratio_rounds=ratio_w, timing_rounds=rounds,
            cpu_ratio=float(np.median([r["cpu_s_per_time"]["lammps"] / r["cpu_s_per_time"]["windowed"] for r in rounds[1:]]))
            if len(rounds) > 1 else None,
            s_per_time_uniform=per_time["uniform"], s_per_time_windowed=per_time["windowed"],
            s_per_time_lammps=per_time["lammps"],
            window_fallbacks=info["window_fallbacks"],
            T_uniform=s_uni["T_tr"], T_uniform_err=s_uni["T_tr_err"],
            T_ours=s_ours["T_tr"], T_ours_err=s_ours["T_tr_err"], T_lammps=s_lam["T_tr"], T_lammps_err=s_lam["T_tr_err"],
            rel_diff=diff / s_lam["T_tr"], diff_sigma=diff / diff_err if diff_err > 0 else float("nan"),
            R_ours=s_ours["R"], R_ours_err=s_ours["R_err"], R_uniform=s_uni["R"], R_lammps=s_lam["R"], R_lammps_err=s_lam["R_err"],
            ours_wall_s=walls["windowed"], uniform_wall_s=walls["uniform"], ours_compile_s=info.get("compile_s"),
            lammps_run_s=lam["run_s"], load1=os.getloadavg()[0],
        )
        rows.append(row)
        # the default law (impulse_ratio, windowed) against the same LAMMPS run (spring)
        imp_rows.append(dict(
            scene=name, N=n, dt=dt, law="impulse_ratio (windowed) vs LAMMPS spring",
            ours_psps=imp.info["particle_steps_per_s"], lammps_psps=lam["particle_steps_per_s"],
            s_per_time_lammps=per_time["lammps"], s_per_time_impulse_ratio=per_time["impulse_ratio"],
            s_per_time_windowed_spring=per_time["windowed"],
            ratio=float(np.median(ratio_i)), ratio_rounds=ratio_i,
            cpu_ratio=float(np.median([r["cpu_s_per_time"]["lammps"] / r["cpu_s_per_time"]["impulse_ratio"] for r in rounds[1:]]))
            if len(rounds) > 1 else None,
            impulse_over_spring=per_time["impulse_ratio"] / per_time["windowed"],
            window_fallbacks=imp.info["window_fallbacks"], T_ours=s_imp["T_tr"], T_ours_err=s_imp["T_tr_err"],
            R_ours=s_imp["R"], R_ours_err=s_imp["R_err"], ours_wall_s=walls["impulse_ratio"],
            ours_compile_s=imp.info.get("compile_s"), load1=os.getloadavg()[0]))
        print(json.dumps(imp_rows[-1]), flush=True)
        runs[name] = dict(ours=dict(t=ours.t.tolist(), T_tr=np.asarray(ours.T_tr).tolist(), T_rot=np.asarray(ours.T_rot).tolist()),
                          uniform=dict(t=uni.t.tolist(), T_tr=np.asarray(uni.T_tr).tolist(), T_rot=np.asarray(uni.T_rot).tolist()),
                          impulse_ratio=dict(t=imp.t.tolist(), T_tr=np.asarray(imp.T_tr).tolist(),
                                             T_rot=np.asarray(imp.T_rot).tolist()), steady_impulse_ratio=s_imp,
                          lammps=dict(t=lam["t"], T_tr=lam["T_tr"], T_rot=lam["T_rot"]), steady_ours=s_ours,
                          steady_uniform=s_uni, steady_lammps=s_lam, lammps_version=lam["lammps_version"])
        print(json.dumps(row), flush=True)
        if name == SCENES[0]:
            binary = lammps(lammps_config(scene, info, "binary"))
            law = ContactLaw(info["k_n"], info["gamma_n"], info["k_t"], scene.collision.friction)
            binary["target_r_n"] = float(law.normal_restitution())
            binary["target_r_t_sticking"] = float(law.max_tangential_restitution())
            binary["roughgas"] = engine_binary(law, info["dt"])
            print("binary", json.dumps(binary), flush=True)

    speed = [("scene", "scene"), ("N", "N"), ("dt", "dt"), ("uniform_psps", "roughgas uniform p-steps/s"),
             ("lammps_psps", "LAMMPS p-steps/s (1 thread)"), ("ratio_per_step", "per step: uniform / LAMMPS"),
             ("s_per_time_lammps", "LAMMPS wall s / time unit"), ("s_per_time_uniform", "uniform wall s / time unit"),
             ("s_per_time_windowed", "windowed wall s / time unit"), ("ratio", "per time unit: LAMMPS / windowed"),
             ("cpu_ratio", "CPU s per time unit: LAMMPS / windowed"),
             ("window_fallbacks", "window redos")]
    agree = [("scene", "scene"), ("T_ours", "T_tr windowed"), ("T_ours_err", "+-"), ("T_uniform", "T_tr uniform"),
             ("T_uniform_err", "+-"), ("T_lammps", "T_tr LAMMPS"), ("T_lammps_err", "+-"), ("rel_diff", "windowed - LAMMPS (rel.)"),
             ("diff_sigma", "diff / sigma"), ("R_ours", "R windowed"), ("R_uniform", "R uniform"), ("R_lammps", "R LAMMPS")]
    imp_cols = [("scene", "scene"), ("N", "N"), ("dt", "dt"), ("ours_psps", "roughgas impulse_ratio p-steps/s"),
                ("lammps_psps", "LAMMPS p-steps/s (spring, 1 thread)"), ("s_per_time_lammps", "LAMMPS wall s / time unit"),
                ("s_per_time_impulse_ratio", "impulse_ratio wall s / time unit"),
                ("ratio", "per time unit: LAMMPS / impulse_ratio"), ("cpu_ratio", "CPU s: LAMMPS / impulse_ratio"),
                ("impulse_over_spring", "impulse_ratio / spring (ours)"), ("window_fallbacks", "window redos"),
                ("T_ours", "T_tr"), ("T_ours_err", "+-"), ("R_ours", "R"), ("R_ours_err", "+-"), ("load1", "load")]
    loads = [r["load1"] for r in rows + imp_rows] + [t["load1"] for r in rows for t in r["timing_rounds"]]
    table = (f"Load average (1 min) during the runs: {min(loads):.2f}-{max(loads):.2f} (2 cores). Wall s per time unit "
             f"and ratios: medians over {ROUNDS} timing rounds (per-round ratios in peer.json); the uniform "
             "stepper and the particle-steps/s columns: round 1; CPU-second ratios (process CPU time, ours on up to "
             "2 cores, LAMMPS on 1, set-up and equilibration included on both sides): rounds 2 and later.\n\n"
             "Speed, like for like (same invocation, same dt, Cundall-Strack spring on both sides, same driving):\n\n"
             + markdown_table(rows, speed))
    table += ("\nThe engine's default law (impulse_ratio, windowed) against the same LAMMPS run (spring), same "
              "invocation and dt:\n\n" + markdown_table(imp_rows, imp_cols))
    table += "\nSteady state over the second half (blocking errors):\n\n" + markdown_table(rows, agree)
    table += (f"\nBinary collision in LAMMPS with the engine's k_n, gamma_n, k_t, dt: head-on r_n = "
              f"{binary['head_on']['r_n']:.5f} (target {binary['target_r_n']:.5f}); oblique sticking "
              f"(g_ct/g_n = 0.2) r_t = {binary['oblique']['r_t']:.4f} (target r_t^m {binary['target_r_t_sticking']:.4f}); "
              f"the same collisions in roughgas: r_n = {binary['roughgas']['head_on']['r_n']:.5f}, "
              f"r_t = {binary['roughgas']['oblique']['r_t']:.4f}.\n")
    save("peer", dict(machine=facts, rows=rows, impulse_ratio_rows=imp_rows, binary=binary, runs=runs, duration=DURATION,
                      equilibration=EQUILIBRATION), table)
    plot(runs)
    print(table)


def plot(runs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.plotting import save_and_close

    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 3.8), constrained_layout=True, squeeze=False)
    for ax, (name, r) in zip(axes[0], runs.items()):
        ax.plot(r["ours"]["t"], r["ours"]["T_tr"], "-", label="roughgas T_tr (windowed, spring)")
        ax.plot(r["uniform"]["t"], r["uniform"]["T_tr"], ":", label="roughgas T_tr (uniform)")
        ax.plot(r["lammps"]["t"], r["lammps"]["T_tr"], "--", label="LAMMPS T_tr")
        if "impulse_ratio" in r:
            ax.plot(r["impulse_ratio"]["t"], r["impulse_ratio"]["T_tr"], "-.", label="roughgas T_tr (impulse_ratio)")
            ax.plot(r["impulse_ratio"]["t"], r["impulse_ratio"]["T_rot"], "-.", label="roughgas T_rot (impulse_ratio)")
        ax.plot(r["ours"]["t"], r["ours"]["T_rot"], "-", label="roughgas T_rot (spring)")
        ax.plot(r["lammps"]["t"], r["lammps"]["T_rot"], "--", label="LAMMPS T_rot")
        ax.set_title(name)
        ax.set_xlabel("t")
        ax.set_ylabel("T")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_and_close(fig, HERE / "peer.png", dpi=110)


if __name__ == "__main__":
    sys.exit(main())
