"""The start of a run shared by the soft-sphere and event-driven engines.

Positions on a lattice (``lattice``), seeded velocities and spins (``initial_velocities``),
and the scales the engines size their numerics from: the reference temperature
(``reference_temperature``) and the Enskog mean free time at it (``mean_free_time``).
"""

from __future__ import annotations

import math

import jax
import numpy as np

from ._validate import ParameterError

__all__ = ["lattice", "initial_velocities", "mean_free_time", "reference_temperature"]


def lattice(n: int, box: float, diameter: float) -> np.ndarray:
    """n positions on a rectangular lattice with alternate rows shifted by half a spacing.

    Raises ParameterError if two centres would be closer than a diameter.
    """
    nx = int(math.ceil(math.sqrt(n)))
    ny = int(math.ceil(n / nx))
    dx, dy = box / nx, box / ny
    min_dist = min(dx, dy, math.hypot(0.5 * dx, dy)) if ny > 1 else dx
    if min_dist < diameter * 1.0001:
        raise ParameterError(
            f"[particles] area_fraction is too high for a lattice start with N = {n} "
            f"(nearest centres {min_dist:.4g} < diameter {diameter:g})"
        )
    k = np.arange(n)
    row, col = k // nx, k % nx
    x = (col + 0.5 + 0.5 * (row % 2)) * dx
    y = (row + 0.5) * dy
    return np.stack([x % box, y], axis=1)


def initial_velocities(scene, seed: int):
    """(v, w): velocities (N, 2) and spins (N,) of the start, drawn from ``seed``.

    Gaussian velocities from jax.random (key fold_in(PRNGKey(seed), 0), split for v and w),
    the mean removed and rescaled to exactly m <|v|^2> / 2 = ``initial_temperature``; spins
    zero, or Gaussian rescaled to I <w^2> = ``initial_spin_temperature`` (I = q m (d/2)^2).
    The soft-sphere and event-driven engines share this start, so one seed gives both the
    same initial state.
    """
    p, pr = scene.particles, scene.protocol
    key = jax.random.PRNGKey(seed)
    k_v, k_w = jax.random.split(jax.random.fold_in(key, 0))
    v = np.array(jax.random.normal(k_v, (p.N, 2)))
    v -= v.mean(axis=0)
    v *= math.sqrt(pr.initial_temperature / (0.5 * p.mass * np.sum(v * v) / p.N))
    inertia = p.inertia_factor * p.mass * (0.5 * p.diameter) ** 2
    w = np.zeros(p.N)
    if pr.initial_spin_temperature > 0:
        w = np.array(jax.random.normal(k_w, (p.N,)))
        w *= math.sqrt(pr.initial_spin_temperature / (inertia * np.mean(w * w)))
    return v, w


def mean_free_time(scene, temperature: float) -> float:
    """Enskog mean free time 1 / nu(T) [time] of the scene's gas at T_tr = ``temperature`` [energy]."""
    from .meanfield import MeanFieldParams, collision_frequency

    p = scene.particles
    mf = MeanFieldParams(0.9, 0.0, math.inf, p.area_fraction, 1.0, p.diameter, p.mass, p.inertia_factor)
    return 1.0 / float(collision_frequency(mf, temperature))


def reference_temperature(scene) -> float:
    """max(initial T_tr, MF "paper" T_tr^eq) [energy]: the hottest the run is expected to be,
    which sizes the time step and contact time (the initial T_tr where no steady state exists)."""
    from .meanfield import steady_state

    t_init = scene.protocol.initial_temperature
    t_eq = float(steady_state(scene.meanfield_params, "paper").T_tr_eq)  # inf/nan: no steady state
    return max(t_init, t_eq) if math.isfinite(t_eq) else t_init
