"""The event-driven hard-disc engine (``"ed"``, ``roughgas.ed.EventDriven``) registered under the contract.

``roughgas.ed`` implements the contract's methods; this module makes it an ``Engine`` (so the
registry, the CLI's ``--engine ed`` and ``sweep.simulate_batch`` run it under the protocol driver).
"""

from __future__ import annotations

from .. import ed as _ed
from ._base import Engine
from ._registry import register_engine

__all__ = ["EventDriven"]


@register_engine
class EventDriven(_ed.EventDriven, Engine):
    """Event-driven hard discs (``roughgas.ed``); knobs come from the scenes' [numerics]."""

    name = "ed"
