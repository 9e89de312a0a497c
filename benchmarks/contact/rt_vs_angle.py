"""r_t against impact angle: binary soft-sphere collisions in the real integrator vs the
hard-sphere rule r_t = min(r_t^C, r_t^m).

Run:  .venv/bin/python benchmarks/contact/rt_vs_angle.py   (about a minute; writes
rt_vs_angle.csv and rt_vs_angle.png next to this file).

Set-up: two discs (m = 1, d = 1, q = 2/5, no initial spin) meet with relative velocity g at
impact angle gamma (tan gamma = g_t / g_n, |g_n| = 1); contact time t_n = 1e-3 (stiff: the
normal turns by g_t t_n / d during a contact) and 20 or 64 steps per contact. r_t and the
impulses are measured in the apse frame (normal halfway between first touch and separation).
Each angle is run at 4 collision phases (offset of the first touch between two steps): the
table gives the phase mean and the spread (max - min).
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import roughgas  # noqa: F401
from roughgas import collision, integrator as ig, neighbors as nb
from roughgas.contact import ContactLaw
from roughgas.io import save_figure_atomic, write_csv_atomic

HERE = Path(__file__).parent
R_N, RTM, MU, Q = 0.9, 0.4, 0.5, 0.4
T_N = 1e-3
BOX = 10.0
PHASES = (0.0, 0.25, 0.5, 0.75)


def make_collider(steps, t_n=T_N, mu=MU):
    dt = t_n / steps
    spec, _ = nb.allocate(jnp.asarray([[4.0, 5.0], [5.0, 5.0]]), BOX, 1.0, 0.2, pair_capacity=4)
    cfg = ig.Config(spec, 0.5, 1.0, Q, 0.2)
    init, step = ig.make_stepper(cfg)

    @jax.jit
    def run(pos, vel, params, n_steps):
        s = init(pos, vel, jnp.zeros(2), params)

        def body(k, c):
            s, n_end = c
            s = step(s, params)
            d = nb.minimum_image(s.position[1] - s.position[0], BOX)
            return s, jnp.where(jnp.sum(d * d) < 1.0, d / jnp.linalg.norm(d), n_end)

        return jax.lax.fori_loop(0, n_steps, body, (s, jnp.asarray([1.0, 0.0])))

    law = ContactLaw.from_restitution(R_N, RTM, mu, t_n, 1.0, Q, tangential_model="cundall_strack")

    def collide(g_t, phase):
        g = np.array([1.0, g_t])
        tau = (2.0 + phase) * dt
        x1 = np.array([4.0, 5.0])
        x2 = x1 + np.array([1.0, 0.0]) + g * tau
        vel = np.array([0.5 * g, -0.5 * g])
        s, n_end = run(jnp.asarray([x1, x2]), jnp.asarray(vel), ig.Params(law, 0.0, dt, dt), 3 + int(1.6 * steps))
        na = np.array([1.0, 0.0]) + np.asarray(n_end)
        na /= np.linalg.norm(na)
        ta = np.array([-na[1], na[0]])
        v, w = np.asarray(s.velocity), np.asarray(s.spin)
        g2 = v[0] - v[1]
        j = v[0] - vel[0]
        return -(g2 @ ta + 0.5 * (w[0] + w[1])) / (g @ ta), abs(j @ ta) / abs(j @ na)

    return collide


def main():
    angles = np.linspace(1.0, 88.0, 30)
    rule = collision.CollisionRule(R_N, RTM, MU, Q)
    cols = {"gamma_deg": angles}
    hs = []
    for gam in angles:
        g_t = math.tan(math.radians(gam))
        hs.append(float(collision.tangential_restitution(rule, 1.0, g_t)))
    cols["rt_hard_sphere"] = np.array(hs)
    summary = {}
    for steps in (20, 64):
        collide = make_collider(steps)
        mean, spread, jr = [], [], []
        for gam in angles:
            g_t = math.tan(math.radians(gam))
            vals = [collide(g_t, p) for p in PHASES]
            rts = np.array([v[0] for v in vals])
            mean.append(rts.mean())
            spread.append(rts.max() - rts.min())
            jr.append(np.mean([v[1] for v in vals]))
        cols[f"rt_soft_{steps}"] = np.array(mean)
        cols[f"rt_soft_{steps}_phase_spread"] = np.array(spread)
        cols[f"Jt_over_Jn_{steps}"] = np.array(jr)
        dev = np.abs(np.array(mean) - cols["rt_hard_sphere"])
        k = int(np.argmax(dev))
        summary[steps] = (dev[k], angles[k])
        print(f"steps/contact {steps}: largest |r_t - min(r_t^C, r_t^m)| = {dev[k]:.3f} at gamma = {angles[k]:.1f} deg")
    # mu = inf (every contact sticks): the deficit of near-grazing contacts, set by g t_n / d
    for t_n in (1e-3, 1e-2):
        collide = make_collider(20, t_n=t_n, mu=math.inf)
        cols[f"rt_soft_muinf_tn{t_n:g}"] = np.array(
            [np.mean([collide(math.tan(math.radians(gam)), p)[0] for p in PHASES]) for gam in angles]
        )
    write_csv_atomic(HERE / "rt_vs_angle.csv", cols)
    g = np.radians(angles)
    w = np.cos(g)  # impact parameter s = sin(gamma) uniform
    for name in ("rt_hard_sphere", "rt_soft_20", "rt_soft_64"):
        print(f"<r_t> over impact parameter, {name}: {np.trapezoid(cols[name] * w, g) / np.trapezoid(w, g):.4f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    fine = np.linspace(0.5, 89.5, 400)
    ax.plot(fine, [float(collision.tangential_restitution(rule, 1.0, math.tan(math.radians(a)))) for a in fine],
            "k-", label="hard sphere min(r_t^C, r_t^m)")
    for steps, mk in ((20, "o"), (64, "x")):
        ax.errorbar(angles, cols[f"rt_soft_{steps}"], yerr=0.5 * cols[f"rt_soft_{steps}_phase_spread"], fmt=mk,
                    ms=4, capsize=2, label=f"soft sphere, {steps} steps/contact (max dev {summary[steps][0]:.3f})")
    ax.set_xlabel("impact angle gamma [deg]  (tan gamma = g_t / g_n)")
    ax.set_ylabel("r_t = -g_ct' / g_ct")
    ax.set_title(f"r_n = {R_N}, r_t^m = {RTM}, mu = {MU}, q = {Q}")
    ax.legend(fontsize=7)
    ax2.axhline(RTM, color="k", label="hard sphere (mu = inf): r_t^m")
    for t_n, mk in ((1e-3, "x"), (1e-2, "o")):
        ax2.plot(angles, cols[f"rt_soft_muinf_tn{t_n:g}"], mk, ms=4, label=f"soft sphere, g t_n / d = {t_n:g}")
    ax2.set_xlabel("impact angle gamma [deg]")
    ax2.set_ylabel("r_t")
    ax2.set_title(f"mu = inf, r_n = {R_N}, r_t^m = {RTM}: grazing contacts end early")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, HERE / "rt_vs_angle.png", dpi=120)


if __name__ == "__main__":
    main()
