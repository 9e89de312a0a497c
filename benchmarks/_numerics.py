"""Which soft-sphere numerics code made a cached benchmark point.

``simulator/error_cost.py`` and ``ed/vs_engines.py`` cache each soft-sphere point with the hashes of
the source files that define the soft numerics; a point whose hashes differ from the checkout's is
stale (re-run, or listed apart). A change that leaves the results unchanged (a refactor whose
demo output is byte-identical, a speed-up that reproduces a point to round-off) is recorded in
``simulator/equivalent_code.json``: each entry maps a file's new hash to the hash whose results it
reproduces, with the commit and the check that showed it. Without it every such change would mark
hours of measured points stale; with it the claim "same results" is itself written down.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src" / "roughgas"
EQUIVALENT = HERE / "simulator" / "equivalent_code.json"
#: the files whose content defines the soft-sphere results of a benchmark point (the first four
#: since the cache began; the others since 98536a9: a point recorded without them was made by
#: code equal in results to the baseline hashes of equivalent_code.json)
NUMERICS_FILES = ("contact.py", "integrator.py", "multistep.py", "simulate.py",
                  "neighbors.py", "_rng.py", "initial.py", "engines/_soft.py")


def file_hash(name: str) -> str:
    """First 12 hex digits of the SHA-1 of ``src/roughgas/<name>``."""
    return hashlib.sha1((SRC / name).read_bytes()).hexdigest()[:12]


def _load() -> dict:
    return json.loads(EQUIVALENT.read_text()) if EQUIVALENT.exists() else {"entries": []}


def equivalences() -> dict[tuple[str, str], str]:
    """(file, hash) -> the hash whose results it reproduces, from equivalent_code.json."""
    return {(e["file"], e["hash"]): e["same_results_as"] for e in _load()["entries"]}


def canonical(name: str, digest: str, eq: dict | None = None) -> str:
    """The oldest hash of ``name`` with the same results as ``digest`` (following the chain)."""
    eq = equivalences() if eq is None else eq
    seen = {digest}
    while (name, digest) in eq:
        digest = eq[(name, digest)]
        if digest in seen:
            raise ValueError(f"{EQUIVALENT.name}: a cycle of equivalences for {name} at {digest}")
        seen.add(digest)
    return digest


def numerics_hashes() -> dict[str, str]:
    """The checkout's numerics files, each by the canonical hash of its results."""
    eq = equivalences()
    return {f: canonical(f, file_hash(f), eq) for f in NUMERICS_FILES}


def same_numerics(stored: dict | None, now: dict | None = None) -> bool:
    """Whether a point cached with hashes ``stored`` was made by code with the checkout's results.

    A file missing from ``stored`` (tracked only since the baseline) counts at its baseline hash."""
    if stored is None:
        return False
    now = numerics_hashes() if now is None else now
    full = {**_load().get("baseline", {}).get("hashes", {}), **stored}
    return all(full.get(f) == h for f, h in now.items())
