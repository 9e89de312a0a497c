r"""Soft-sphere simulation of a scene: the paper's protocol, run in compiled chunks.

``run(scene)`` and ``run_batch(scenes)`` return ``roughgas.output.RunResult`` (t = 0 when
inelasticity, friction and driving start). The physics is in ``roughgas.contact`` (contact
law) and ``roughgas.integrator`` (velocity Verlet, kicks); this module chooses the numerics
(``prepare``), the initial state and the compiled chunk functions. The host side of a batch
(capacities, re-allocation, checks) is the engine ``roughgas.engines.SoftSphere``, and the
loop (equilibration, switch-on, chunks, checkpoints) the protocol driver ``roughgas.engines.run``;
``run`` and ``run_batch`` here are thin wrappers over the two.

Protocol (Cafiero & Luding): N discs on a lattice in the periodic box, Gaussian velocities
from the seed rescaled to exactly ``initial_temperature`` (zero total momentum), spins from
``initial_spin_temperature``; run for ``equilibration_time`` as an elastic smooth gas (r_n = 1,
r_t^m = -1, no driving, same stiffness); at t = 0 switch to (r_n, r_t^m, mu), turn on the kicks
and start counting collisions (new contacts) and sampling every ``sample_interval``.

Numerics ([numerics] in the scene; None = the default below; the benchmark in
benchmarks/simulator/ measures error against cost and is what justifies these choices):

- contact_time t_n = min(0.02 / nu(T_ref), 0.01 d sqrt(m / T_ref)) with nu the Enskog
  collision frequency (docs/physics.md#collision-rates) and T_ref the larger of initial_temperature and the MF
  steady T_tr^eq: a contact lasts 2% of a mean free time, and a pair approaching at the
  7-sigma relative speed of a run's fastest collisions (7.4 sqrt(T/m)) overlaps by at most
  ~2.4% of d (the run stops at 5%).
- steps_per_contact 20 (dt = t_n / 20): restitution errors of binary collisions 1e-3 (r_n = 0.9)
  averaged over collision phase (``roughgas.integrator``). Fewer than 5 is refused: velocity
  Verlet needs w0 dt < 2 to be stable, and at 10 steps r_n is already off by ~2%.
  The dashpot must also satisfy beta dt <= 0.5 (refused otherwise; matters for r_n < 0.2).
  dt is then lowered so that sample_interval is a whole number of kick intervals.
- kick interval: the largest number of steps with k dt <= 0.02 / nu(T_ref) (kicks 50 times
  per mean free time; the saw-tooth of T_tr is 2 gamma nu dt_dr ~ 0.3% high at phi = 0.34).
- stepping "windowed" (``roughgas.multistep``): each kick interval is one window in which only
  the discs that may touch take the fine steps (~4% of them at phi = 0.34) and the rest fly
  straight; a window equals kick_interval uniform steps up to round-off (its bounds are
  checked after it, a failed check redoes it uniformly, counted in info["window_fallbacks"]).
  At N = 11025, phi = 0.34 it costs ~1/3 of uniform stepping per unit of simulated time
  (benchmarks/simulator). The subsystem holds 0.06 N + 64 discs and as many pairs, grown
  after a chunk whose windows overflowed; if more than half the discs need fine steps the run
  continues uniformly (info["stepping"] says so). "uniform": every disc every step.
- skin 0.45 d with windowed stepping (N = 11025: 76 instead of 119 rebuilds per 11400 steps,
  +10% speed; 0.6 d is slower again), 0.3 d with uniform stepping; neighbour capacity 1.5 x the pairs found (at least an estimate from the
  density), grown by 1.5 on overflow (the chunk is then repeated); the buffer of active
  (touching) pairs that get the full contact law each step holds 0.04 N + 64 pairs (about
  4x the contacts at the default t_n), doubled on overflow; chunk_time duration / 20 (at
  least one sample); checkpoint_interval: every chunk when a checkpoint_dir is given (in both
  phases: a run interrupted in its equilibration resumes there).
- dtype float64 (float32 is refused, not measured: it resolves positions to 6e-8 L, which in
  a paper-size box (L = 180 d) is 2.5% of one step's displacement v dt and 0.3% of a typical
  overlap, so energy would drift step by step).

Failures stop the run with ``SimulationError`` (a ParameterError: the fix is a parameter):
an overlap beyond 5% of the diameter, a non-finite value, or capacity that cannot be found.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from . import integrator as ig
from ._pytree import stack  # noqa: F401  (public here too: batches of states)
from ._validate import ParameterError
from .contact import ContactLaw, contact_duration_factor, damping_ratio_from_restitution
from .initial import lattice, mean_free_time, reference_temperature  # noqa: F401  (lattice: public here too)
from .output import RunResult

__all__ = ["run", "run_batch", "SimulationError", "prepare", "lattice", "contact_laws", "batch_params", "MAX_OVERLAP",
           "MIN_STEPS_PER_CONTACT"]

#: Overlap / diameter at which a run stops.
MAX_OVERLAP = 0.05
#: Fewest time steps per contact accepted.
MIN_STEPS_PER_CONTACT = 5.0
#: Largest beta dt (dashpot rate times step) accepted.
MAX_DAMPING_STEP = 0.5
DEFAULT_STEPS_PER_CONTACT = 20.0
DEFAULT_CONTACT_FRACTION = 0.02  # t_n in mean free times
DEFAULT_OVERLAP_SCALE = 0.01  # t_n sqrt(T/m) / d
DEFAULT_KICK_FRACTION = 0.02  # kick interval in mean free times
DEFAULT_SKIN = 0.3  # diameters (uniform stepping)
DEFAULT_SKIN_WINDOWED = 0.45  # diameters: rebuilds cost more than a window's O(P) pass there
DEFAULT_CHUNKS = 20
DEFAULT_ACTIVE_FRACTION = 0.04  # active-pair buffer per particle
DEFAULT_WINDOW_FRACTION = 0.06  # fine-step subsystem of a window, discs (and pairs) per particle
MAX_WINDOW_FRACTION = 0.5  # beyond this share of discs in fine steps a run steps uniformly

#: Incremented each time a chunk function is traced (tests check that runs do not recompile).
TRACE_COUNT = {"advance": 0}


class SimulationError(ParameterError):
    """A run stopped because its numerics failed (overlap too large, NaN); names the cause."""


# ----------------------------------------------------------------------------- numerics


def default_contact_time(scene) -> float:
    """t_n = min(0.02 t_mf(T_ref), 0.01 d sqrt(m / T_ref)) [time] (module docstring)."""
    p = scene.particles
    t_ref = reference_temperature(scene)
    return min(DEFAULT_CONTACT_FRACTION * mean_free_time(scene, t_ref), DEFAULT_OVERLAP_SCALE * p.diameter * math.sqrt(p.mass / t_ref))


@dataclass(frozen=True)
class Plan:
    """Host-side numerics of a run (shared by every scene of a batch)."""

    cfg_partial: dict
    contact_time: float
    steps_per_contact: float
    dt: float
    kick_interval: int
    steps_per_sample: int
    n_samples: int
    equilibration_steps: int
    samples_per_chunk: int
    checkpoint_every: int
    skin: float
    neighbor_capacity: float | None
    local_cells: int
    mean_free_time: float
    stepping: str = "windowed"


def prepare(scenes) -> Plan:
    """Choose the numerics for a list of scenes that share N and numerics (host-side).

    Raises ParameterError for a time step too large for the contact (naming steps_per_contact
    and contact_time) or scenes that cannot be batched.
    """
    s0 = scenes[0]
    p, num, pr = s0.particles, s0.numerics, s0.protocol
    for s in scenes[1:]:
        if s.particles != p or s.numerics != num:
            raise ParameterError("run_batch: every scene needs the same [particles] and [numerics]")
        a, b = s.protocol, pr
        if (a.duration, a.sample_interval, a.equilibration_time, a.initial_temperature, a.initial_spin_temperature) != (
            b.duration, b.sample_interval, b.equilibration_time, b.initial_temperature, b.initial_spin_temperature
        ):
            raise ParameterError("run_batch: scenes may differ only in [collision], [driving] xi0 and [protocol] seed")
    if num.dtype != "float64":
        raise ParameterError(
            f"[numerics] dtype = {num.dtype!r}: the soft-sphere engine runs in float64 only "
            "(float32 resolves positions to 6e-8 L: in a paper-size box, L = 180 d, that is 2.5% of one "
            "step's displacement and 0.3% of a typical overlap)"
        )
    t_n = num.contact_time if num.contact_time is not None else min(default_contact_time(s) for s in scenes)
    spc = num.steps_per_contact if num.steps_per_contact is not None else DEFAULT_STEPS_PER_CONTACT
    if spc < MIN_STEPS_PER_CONTACT:
        raise ParameterError(
            f"[numerics] steps_per_contact = {spc:g} is below {MIN_STEPS_PER_CONTACT:g}: the time step "
            f"dt = contact_time / steps_per_contact = {t_n / spc:.3g} is too large for the contact "
            f"(contact_time = {t_n:.3g}); raise steps_per_contact"
        )
    for s in scenes:
        r_n = s.collision.normal_restitution
        zeta = float(damping_ratio_from_restitution(max(r_n, 1e-3)))
        beta_dt = zeta * float(contact_duration_factor(zeta)) / spc
        if beta_dt > MAX_DAMPING_STEP:
            need = zeta * float(contact_duration_factor(zeta)) / MAX_DAMPING_STEP
            raise ParameterError(
                f"[numerics] steps_per_contact = {spc:g} is too few for normal_restitution = {r_n:g}: "
                f"the dashpot needs beta dt <= {MAX_DAMPING_STEP}, i.e. steps_per_contact >= {need:.3g}"
            )
    dt0 = t_n / spc
    t_ref = max(reference_temperature(s) for s in scenes)
    t_mf = mean_free_time(s0, t_ref)
    k = max(1, int(math.floor(DEFAULT_KICK_FRACTION * t_mf / dt0)))
    k = min(k, max(1, int(math.floor(pr.sample_interval / dt0))))
    sps = k * max(1, int(math.ceil(pr.sample_interval / (k * dt0) - 1e-9)))
    dt = pr.sample_interval / sps
    n_samples = int(round(pr.duration / pr.sample_interval))
    chunk_time = num.chunk_time if num.chunk_time is not None else pr.duration / DEFAULT_CHUNKS
    spch = max(1, int(round(chunk_time / pr.sample_interval)))
    ck = num.checkpoint_interval
    ck_every = max(1, int(round(ck / (spch * pr.sample_interval)))) if ck is not None else 1
    default_skin = DEFAULT_SKIN_WINDOWED if num.stepping == "windowed" else DEFAULT_SKIN
    skin = (num.skin if num.skin is not None else default_skin) * p.diameter
    box = p.box_length
    n_density = p.N / box**2
    side = math.sqrt(16.0 / n_density)  # ~16 particles per coarse-graining cell
    local = max(1, int(box // side))
    return Plan(
        cfg_partial=dict(radius=0.5 * p.diameter, mass=p.mass, inertia_factor=p.inertia_factor, skin=skin),
        contact_time=t_n,
        steps_per_contact=t_n / dt,
        dt=dt,
        kick_interval=k,
        steps_per_sample=sps,
        n_samples=n_samples,
        equilibration_steps=int(round(pr.equilibration_time / dt)),
        samples_per_chunk=spch,
        checkpoint_every=ck_every,
        skin=skin,
        neighbor_capacity=num.neighbor_capacity,
        local_cells=local,
        mean_free_time=t_mf,
        stepping=num.stepping,
    )


# ----------------------------------------------------------------------------- contact laws


def contact_laws(scenes, plan: Plan):
    """(one ContactLaw per scene, one equilibration law per scene): the soft contact mapped onto
    each scene's (r_n, r_t^m, mu) at the plan's contact time, and the elastic smooth law (r_n = 1,
    r_t^m = -1, mu = inf) of the equilibration, in the scene's tangential model: neither model
    exerts a tangential force there (k_t = 0; J_t* = 0 at r_t^m = -1), and sharing the run's
    static structure (``compiled_model``, ``no_tangential_force``: the equilibration law takes the
    run law's) lets the equilibration run through the run's compiled chunk
    (``roughgas.engines._soft``)."""
    p = scenes[0].particles

    def law(s, r_n, r_tm, mu):
        return ContactLaw.from_restitution(r_n, r_tm, mu, plan.contact_time, p.mass, p.inertia_factor,
                                           s.collision.tangential_model)

    laws = [law(s, s.collision.normal_restitution, s.collision.max_tangential_restitution, s.collision.friction)
            for s in scenes]
    eq = [dataclasses.replace(law(s, 1.0, -1.0, math.inf), no_tangential_force=run.no_tangential_force)
          for s, run in zip(scenes, laws)]
    return laws, eq


def batch_params(scenes, plan: Plan):
    """(params of the equilibration, params of the driven run, the scenes' contact laws): the
    traced ``integrator.Params`` of a batch (leading axis), from ``contact_laws``."""
    laws, eq_laws = contact_laws(scenes, plan)
    kdt = plan.kick_interval * plan.dt
    params_eq = stack([ig.Params(law, 0.0, plan.dt, kdt) for law in eq_laws])
    params_run = stack([ig.Params(law, s.driving.xi0, plan.dt, kdt) for law, s in zip(laws, scenes)])
    return params_eq, params_run, laws


# ----------------------------------------------------------------------------- public API


def run(scene, *, progress: bool = False, checkpoint_dir=None, resume: bool = False, **kwargs) -> RunResult:
    """Simulate one scene with the paper's protocol; samples every ``sample_interval``.

    Args:
        scene: a ``roughgas.scenes.Scene``.
        progress: progress bars on stderr.
        checkpoint_dir: write ``checkpoint.npz`` there (atomically) every checkpoint_interval.
        resume: continue from the checkpoint in ``checkpoint_dir``; the trajectory is the one an
            uninterrupted run with the same seed produces. Refused (ParameterError) when there is
            none or it is another run's (``roughgas.engines.run``).
        kwargs: the driver's ``allow_large`` and ``on_checkpoint`` (``roughgas.engines.run``).

    Returns a RunResult: t [time] from 0 (switch-on) to duration, T_tr, T_rot [energy],
    collisions (cumulative new contacts since t = 0), info (module docstring keys).
    """
    return run_batch([scene], progress=progress, checkpoint_dir=checkpoint_dir, resume=resume, **kwargs)[0]


def run_batch(scenes, *, progress: bool = False, checkpoint_dir=None, resume: bool = False,
              **kwargs) -> list[RunResult]:
    """Simulate scenes that share N and numerics as one vmapped batch (one compilation).

    r_n, r_t^m, mu, xi0 and the seed may differ. With contact_time unset the batch uses the
    smallest default t_n of its scenes. ``particle_steps_per_s`` counts all scenes.
    """
    scenes = list(scenes)
    if not scenes:
        return []
    from .engines import SoftSphere, run as drive  # the engine lives above this module (roughgas.engines)

    return drive(SoftSphere(), scenes, progress=progress, checkpoint_dir=checkpoint_dir, resume=resume, **kwargs)
