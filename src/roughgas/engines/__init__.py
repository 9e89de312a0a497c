r"""Simulation engines under one contract and one protocol driver.

Layers (each imports only those below it)::

    cli, sweep            --engine NAME -> get_engine(NAME, **knobs) -> run(engine, scenes)
    engines.run           the protocol driver (_driver): equilibrate, switch on, chunks,
                          checkpoints (_checkpoint), timing, progress (roughgas._progress), size guard
    engines.Engine        the contract (_base): prepare, initial_state, equilibrate, switch_on,
                          observe, drive, state_arrays, state_from_arrays, describe, fingerprint
    engines.SoftSphere,   the engines (_soft, _dsmc, _ed): host side of each method, registered
    engines.DSMC, ...     by name ("soft", "dsmc", "ed")
    simulate, dsmc, ...   physics and compiled kernels (contact, integrator, collision, ...)

A new engine is a module ``engines/_NAME.py`` with an ``Engine`` subclass decorated with
``register_engine`` and one import line below; nothing else changes. ``roughgas.simulate.run``
and ``roughgas.dsmc.run`` are thin wrappers over ``run(SoftSphere(), ...)`` and
``run(DSMC(method=...), ...)``.
"""

from ._base import REQUIRED_SAMPLES, Engine, Plan
from ._checkpoint import CHECKPOINT_NAME
from ._driver import available_memory_bytes, check_memory, run
from ._registry import engine_names, get_engine, register_engine
from ._soft import SoftSphere
from ._dsmc import DSMC
from ._ed import EventDriven

__all__ = ["Engine", "Plan", "REQUIRED_SAMPLES", "run", "register_engine", "get_engine", "engine_names",
           "SoftSphere", "DSMC", "EventDriven", "CHECKPOINT_NAME", "available_memory_bytes", "check_memory"]
