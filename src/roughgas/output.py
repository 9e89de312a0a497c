"""What a simulation engine returns, and how a run directory is written.

Every engine (soft-sphere ``simulate``, ``dsmc``) returns a RunResult; the CLI turns it into
DIR/temperatures.csv, DIR/meta.json and DIR/temperatures.png (see ``write_run``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunResult:
    """Samples of a run, t = 0 when inelasticity and driving start.

    Attributes:
        t: sample times [time], shape (S,).
        T_tr: global translational temperature m <|v - V_cm|^2> / 2 [energy], shape (S,).
        T_rot: rotational temperature I <w^2> [energy], shape (S,).
        collisions: cumulative number of collisions (new contacts) since t = 0, shape (S,).
        info: engine facts recorded in meta.json: ``engine``, ``seed``, ``wall_s``,
            ``compile_s``, throughput (``particle_steps_per_s`` or ``collisions_per_s``),
            derived numerics (time step, stiffness, ...), extra observables.
    """

    t: np.ndarray
    T_tr: np.ndarray
    T_rot: np.ndarray
    collisions: np.ndarray
    info: dict = field(default_factory=dict)
