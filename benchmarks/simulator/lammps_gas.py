"""The driven rough-sphere gas (and a binary collision) in LAMMPS, for the peer benchmark.

Runs in a Python that has the ``lammps`` wheel (PyPI ``lammps[mpi]``); needs only numpy and
lammps, not roughgas. Reads a JSON config (argv[1]) with the contact parameters in roughgas's
conventions and writes a JSON result (argv[2]). Serial, one thread (OMP_NUM_THREADS=1).

Mapping roughgas -> LAMMPS ``pair_style gran/hooke/history Kn Kt gamma_n gamma_t xmu dampflag
limit_damping`` (units lj, atom_style sphere, dimension 2, fix nve/sphere, fix enforce2d):
    Kn      = k_n                    [force/distance]: F_n = Kn delta - m_eff gamma_n v_n
    gamma_n = gamma_n(roughgas) / m_eff   (LAMMPS's damping is per reduced mass, 1/time)
    Kt      = k_t                    Cundall-Strack spring on the integrated slip, capped at xmu F_n
    gamma_t = 0, dampflag = 0        (roughgas has no tangential dashpot)
    xmu     = mu                     (1e4, its largest, for mu = inf: the cap never binds in these collisions)
    limit_damping                    F_n clipped at 0 (roughgas clips too: no attraction)
Moment of inertia: fix nve/sphere uses I = 0.4 m a^2 (solid sphere, q = 2/5 only).

White-noise driving (the roughgas kicks dv = xi0 sqrt(dt_dr) N(0,1) per component every
K = dt_dr / dt steps, mean removed): ``fix addforce ... every K`` with atom-style variables
normal(0, m xi0 sqrt(K dt) / dt, seed), redrawn at each application. Under velocity Verlet the force f_k computed at the end of step k enters the second
half-kick of step k and the first half-kick of step k+1 at the same instant, so each step
delivers one kick f_k dt / m = xi0 sqrt(K dt) N(0,1) per component (plus a position change
dt^2 f_k / (2m) of higher order). ``fix momentum 1 linear 1 1 0`` removes the centre-of-mass
velocity every step, which equals removing the mean kick (pair forces conserve momentum).
The energy input rate m xi0^2 (1 - 1/N) is checked by a driven elastic run (mode "drive_check").
"""

from __future__ import annotations

import ctypes
import glob
import json
import math
import os
import sys
import time

import numpy as np


def _load_mpi():
    """Make MPICH's libmpi (from the ``mpich`` wheel, in sys.prefix/lib) visible to liblammps."""
    for lib in glob.glob(os.path.join(sys.prefix, "lib", "libmpi.so.12")):
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)


def new_lammps():
    _load_mpi()
    import lammps

    return lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])


def pair_style(k_n, gamma_n, k_t, mu, mass=1.0):
    m_eff = 0.5 * mass
    xmu = 1e4 if not math.isfinite(mu) else mu  # LAMMPS accepts xmu <= 1e4
    return f"pair_style gran/hooke/history {k_n:.17g} {k_t:.17g} {gamma_n / m_eff:.17g} 0.0 {xmu:.17g} 0 limit_damping"


def setup(lmp, L, positions, dt, diameter=1.0, mass=1.0, skin=0.2):
    lmp.commands_list([
        "units lj", "dimension 2", "atom_style sphere", "atom_modify map array", "boundary p p p",
        "comm_modify vel yes", f"region box block 0 {L:.17g} 0 {L:.17g} -0.5 0.5", "create_box 1 box",
    ])
    n = len(positions)
    x = np.zeros((n, 3))
    x[:, :2] = positions
    lmp.create_atoms(n, list(range(1, n + 1)), [1] * n, x.ravel().tolist())
    lmp.commands_list([
        f"set type 1 diameter {diameter:.17g}", f"set type 1 mass {mass:.17g}",
        f"neighbor {skin * diameter:.17g} bin", "neigh_modify delay 0 every 1 check yes",
        f"timestep {dt:.17g}", "fix nve all nve/sphere", "fix twod all enforce2d",
    ])


def arrays(lmp):
    v = lmp.numpy.extract_atom("v")
    w = lmp.numpy.extract_atom("omega")
    return v, w


def temperatures(lmp, mass=1.0, radius=0.5):
    v, w = arrays(lmp)
    vv = v[:, :2] - v[:, :2].mean(axis=0)
    T_tr = 0.5 * mass * float(np.mean(np.sum(vv**2, axis=1)))
    T_rot = 0.4 * mass * radius**2 * float(np.mean(w[:, 2] ** 2))
    return T_tr, T_rot


def binary(cfg):
    """Head-on and oblique (sticking) binary collisions: r_n and r_t measured in LAMMPS."""
    out = {}
    for case, b in (("head_on", 0.0), ("oblique", 0.1)):
        # oblique: slip g_ct = 2 b against g_n = 1 (tan gamma = 0.2: sticks unless mu < 0.1)
        lmp = new_lammps()
        setup(lmp, 20.0, np.array([[8.0, 10.0 - 2 * b], [11.0, 10.0 + 2 * b]]), cfg["dt"])  # aligned at contact (t = 2)
        lmp.command(pair_style(cfg["k_n"], cfg["gamma_n"], cfg["k_t"], cfg["mu"]))
        lmp.command("pair_coeff * *")
        v, w = arrays(lmp)
        v[0, :2] = [0.5, b]
        v[1, :2] = [-0.5, -b]
        x = lmp.numpy.extract_atom("x")
        n = lambda: (x[1, :2] - x[0, :2]) / np.linalg.norm(x[1, :2] - x[0, :2])  # noqa: E731
        lmp.command("run 0")
        # stop just before contact; the normal turns slightly during a contact with slip, so
        # g_n and g_ct are taken with the normal at each end
        steps_to_contact = int((3.0 - 1.0) / 1.0 / cfg["dt"]) - 5
        lmp.command(f"run {steps_to_contact}")
        n0 = n()
        g = v[0, :2] - v[1, :2]
        gn0 = float(g @ n0)
        t0 = np.array([-n0[1], n0[0]])
        gct0 = float(g @ t0 + 0.5 * (w[0, 2] + w[1, 2]))
        lmp.command(f"run {int(3 * cfg['t_n'] / cfg['dt']) + 20}")
        n1 = n()
        g = v[0, :2] - v[1, :2]
        t1 = np.array([-n1[1], n1[0]])
        out[case] = {"r_n": -float(g @ n1) / gn0}
        if b > 0:
            # the pair turns a little during the contact; r_t uses the normal at each end
            out[case]["r_t"] = -float(g @ t1 + 0.5 * (w[0, 2] + w[1, 2])) / gct0
        lmp.close()
    return out


def lattice(N, L):
    side = math.isqrt(N)
    if side * side != N:
        side = math.ceil(math.sqrt(N))
    s = L / side
    ij = np.array([(i, j) for j in range(side) for i in range(side)][:N], dtype=float)
    return (ij + 0.5) * s


def gas(cfg):
    """Lattice start, elastic smooth equilibration, then inelastic, rough and driven (t = 0)."""
    N, L, dt, m = cfg["N"], cfg["L"], cfg["dt"], 1.0
    rng = np.random.default_rng(cfg["seed"])
    lmp = new_lammps()
    setup(lmp, L, lattice(N, L), dt, skin=cfg.get("skin", 0.2))
    v, w = arrays(lmp)
    v0 = rng.standard_normal((N, 2)) * math.sqrt(cfg["T0"] / m)
    v0 -= v0.mean(axis=0)
    v0 *= math.sqrt(cfg["T0"] / (0.5 * m * np.mean(np.sum(v0**2, axis=1))))
    v[:, :2] = v0
    w[:, :] = 0.0
    T_rot0 = cfg.get("T_rot0", 0.0)
    if T_rot0 > 0:  # spins with I <w^2> = T_rot0 (kept through the smooth equilibration)
        w0 = rng.standard_normal(N)
        w[:, 2] = w0 * math.sqrt(T_rot0 / (0.4 * m * 0.25 * np.mean(w0**2)))
    el = cfg["elastic"]
    lmp.command(pair_style(el["k_n"], el["gamma_n"], el["k_t"], 0.0))
    lmp.command("pair_coeff * *")
    n_eq = int(round(cfg["equilibration_time"] / dt))
    if n_eq:
        lmp.command(f"run {n_eq}")
    lmp.command(pair_style(cfg["k_n"], cfg["gamma_n"], cfg["k_t"], cfg["mu"]))
    lmp.command("pair_coeff * *")
    kick = int(cfg.get("kick_interval", 1))
    sig = m * cfg["xi0"] * math.sqrt(kick * dt) / dt  # one force step gives dv = xi0 sqrt(kick dt) N(0,1)
    lmp.commands_list([
        f"variable fx atom normal(0.0,{sig:.17g},{cfg['seed'] + 1})",
        f"variable fy atom normal(0.0,{sig:.17g},{cfg['seed'] + 2})",
        f"fix kick all addforce v_fx v_fy 0.0 every {kick}", "fix mom all momentum 1 linear 1 1 0",
        "unfix twod", "fix twod all enforce2d",  # last, so it zeroes z after the kicks
    ])
    lmp.command("run 0")
    every = int(round(cfg["sample_interval"] / dt))
    samples = int(round(cfg["duration"] / cfg["sample_interval"]))
    t, T_tr, T_rot = [0.0], [], []
    a, b = temperatures(lmp)
    T_tr.append(a)
    T_rot.append(b)
    run_s = 0.0
    for k in range(samples):
        t0 = time.perf_counter()
        lmp.command(f"run {every} pre no post no")
        run_s += time.perf_counter() - t0
        a, b = temperatures(lmp)
        t.append((k + 1) * every * dt)
        T_tr.append(a)
        T_rot.append(b)
    steps = samples * every
    lmp.close()
    return {"t": t, "T_tr": T_tr, "T_rot": T_rot, "run_s": run_s, "steps": steps,
            "particle_steps_per_s": N * steps / run_s}


def main():
    cfg = json.load(open(sys.argv[1]))
    mode = cfg.get("mode", "gas")
    result = {"binary": binary, "gas": gas, "drive_check": gas}[mode](cfg)
    import lammps as _l

    result["lammps_version"] = new_lammps().version()
    result["lammps_package"] = _l.__version__ if hasattr(_l, "__version__") else None
    with open(sys.argv[2] + ".tmp", "w") as fh:
        json.dump(result, fh)
    os.replace(sys.argv[2] + ".tmp", sys.argv[2])


if __name__ == "__main__":
    main()
