"""Shared pytest configuration.

Importing roughgas switches JAX to float64 once for the whole session. Fixtures that compile
(solvers, steppers) live at session or module scope so each compiles once.
"""

import os

import pytest

import roughgas  # noqa: F401  (x64 on before any test builds an array)

#: Full-size physics runs only with ROUGHGAS_FULL=1; CI runs the same tests at reduced size.
FULL = os.environ.get("ROUGHGAS_FULL") == "1"


@pytest.fixture(scope="session")
def full_size() -> bool:
    return FULL
