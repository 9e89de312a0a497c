r"""The engine contract: what every simulation engine implements for the protocol driver.

An engine is one way of simulating a scene (soft spheres, DSMC, event-driven hard discs). It
holds only its knobs (the instance's fields: a method, a time-step factor); it never loops over
the run. The driver (``roughgas.engines.run``) owns the paper's protocol, the same for every
engine:

    prepare -> initial_state -> equilibrate (chunks of plan.equilibration_chunks [time], elastic
    smooth gas r_n = 1, r_t^m = -1, no driving) -> switch_on (t = 0: the scene's rule and
    driving on, counters reset) -> observe (the t = 0 sample) -> drive (chunks of
    plan.samples_per_chunk sample intervals) -> describe,

with checkpoints (``state_arrays`` / ``state_from_arrays`` after any chunk), timing and
progress. Resume gives the identical trajectory: an engine whose kernel keeps transient
structures (an event calendar, a neighbour list) rebuilds them deterministically at the start
of every ``equilibrate`` / ``drive`` call from what ``state_arrays`` stores, or stores them.

The state is the engine's own object (a pytree, a NumPy record, a host-side dataclass with
counters): the driver only passes it back. Samples are NumPy arrays with the batch (one entry
per scene) on axis 0.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np

__all__ = ["Engine", "Plan", "REQUIRED_SAMPLES"]

#: Sample keys every engine's ``observe`` / ``drive`` returns: temperatures [energy] and the
#: cumulative number of collisions since t = 0 (engines with positions add "T_tr_local").
REQUIRED_SAMPLES = ("T_tr", "T_rot", "collisions")


@dataclass
class Plan:
    """What the driver needs from an engine's numerics (engines subclass it to add their own).

    Attributes:
        sample_times: t_k [time] of the S + 1 samples, t_0 = 0 at switch-on, shape (S + 1,).
        samples_per_chunk: sample intervals per ``drive`` call (a checkpoint can follow each).
        equilibration_chunks: durations [time] of the ``equilibrate`` calls (sum: the scene's
            equilibration_time; empty for none).
        checkpoint_every: chunks between checkpoints (counted over both phases).
        memory_bytes: estimate of the memory the run allocates [bytes] (the size guard).
    """

    sample_times: np.ndarray
    samples_per_chunk: int
    equilibration_chunks: list
    checkpoint_every: int = 1
    memory_bytes: int = 0
    scenes: Sequence = field(default_factory=list)


class Engine(abc.ABC):
    """One way of simulating a batch of scenes; holds only its knobs. The driver owns the loop.

    Subclasses set ``name`` (the registry key) and are registered with
    ``roughgas.engines.register_engine``. Knobs are keyword arguments of the constructor,
    validated there (ParameterError naming the knob and its range).
    """

    name: ClassVar[str] = "abstract"

    @abc.abstractmethod
    def prepare(self, scenes: Sequence) -> Plan:
        """Validate the scenes for this engine (ParameterError naming the key and its range) and
        choose the numerics, host-side; returns a Plan (its ``scenes`` are the batch)."""

    @abc.abstractmethod
    def initial_state(self, plan: Plan) -> Any:
        """The protocol's start for every scene from its seed (lattice / Gaussian velocities at
        initial_temperature, spins at initial_spin_temperature)."""

    @abc.abstractmethod
    def equilibrate(self, plan: Plan, state, duration: float):
        """Advance the elastic smooth gas (r_n = 1, r_t^m = -1, no driving) by ``duration`` [time]."""

    @abc.abstractmethod
    def switch_on(self, plan: Plan, state):
        """t = 0: switch the scenes' collision rules and driving on, reset the collision counters."""

    @abc.abstractmethod
    def observe(self, plan: Plan, state) -> dict:
        """The t = 0 sample: name -> array with the batch on axis 0 (``REQUIRED_SAMPLES`` at least)."""

    @abc.abstractmethod
    def drive(self, plan: Plan, state, n_samples: int) -> tuple:
        """Advance ``n_samples`` sample intervals with the rules and driving on.

        Returns (state, samples): samples name -> array of shape (B, n_samples, ...), the same
        keys as ``observe``. Overflow of any capacity is handled here (grow, repeat the chunk,
        count it in the state): the driver never sees it.
        """

    @abc.abstractmethod
    def state_arrays(self, plan: Plan, state) -> tuple:
        """(arrays, meta): NumPy arrays and a JSON-able dict that ``state_from_arrays`` turns
        back into a state that continues on the identical trajectory."""

    @abc.abstractmethod
    def state_from_arrays(self, plan: Plan, arrays: dict, meta: dict):
        """The state ``state_arrays`` saved (the checkpoint's engine and scenes already match)."""

    @abc.abstractmethod
    def describe(self, plan: Plan, state) -> list:
        """Per-scene facts for RunResult.info / meta.json: engine, method, knobs, derived
        numerics, counters, throughput (``particle_steps_per_s`` or ``collisions_per_s``),
        ``compile_s`` [s]."""

    def fingerprint(self) -> dict:
        """What a checkpoint records about the engine: its name and knobs (JSON-able).

        A checkpoint resumes only under an equal fingerprint. The default reads the instance's
        public attributes; override when a knob is not one.
        """
        knobs = {k: v for k, v in sorted(vars(self).items()) if not k.startswith("_")}
        return {"engine": self.name, **knobs}
