"""The one checkpoint format of every engine: DIR/checkpoint.npz, written atomically.

Contents: ``meta`` (JSON text: format, package version, the engine's fingerprint - name,
method, knobs -, the scenes as dicts and their hash, the driver's progress, the wall time of
every leg so far, the engine's own JSON meta) and arrays ``state__NAME`` (the engine's
``state_arrays``) and ``samples__NAME`` (the samples from t = 0 so far, batch on axis 0).

A checkpoint resumes only the run that wrote it: same engine and knobs, same scenes, same
package version; anything else is refused with one line naming the directory and what differs.
"""

from __future__ import annotations

import hashlib
import io as _io
import json
from pathlib import Path

import numpy as np

from .._validate import ParameterError
from ..io import write_bytes_atomic

__all__ = ["CHECKPOINT_NAME", "FORMAT", "scene_hash", "save", "load"]

CHECKPOINT_NAME = "checkpoint.npz"
FORMAT = 2  # 1: the soft engine's leaf{i} checkpoint.npz before the engine contract
#: checkpoints of the DSMC engine before the engine contract (refused with a message, not read).
LEGACY_NAMES = ("dsmc_checkpoint.npz",)


def scene_hash(scenes) -> str:
    """SHA-256 of the scenes' TOML text (the name excluded: it does not change the physics)."""
    text = "\n".join(s.to_toml().split("\n", 1)[1] for s in scenes)
    return hashlib.sha256(text.encode()).hexdigest()


def save(directory, meta: dict, state_arrays: dict, samples: dict | None) -> Path:
    arrays = {f"state__{k}": np.asarray(v) for k, v in state_arrays.items()}
    for k, v in (samples or {}).items():
        arrays[f"samples__{k}"] = np.asarray(v)
    buf = _io.BytesIO()
    np.savez(buf, meta=np.asarray(json.dumps(meta)), **arrays)
    return write_bytes_atomic(Path(directory) / CHECKPOINT_NAME, buf.getvalue())


def _flat(d: dict, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _differences(saved: dict, now: dict, label: str) -> list:
    a, b = _flat(saved), _flat(now)
    out = []
    for k in sorted(set(a) | set(b)):
        if a.get(k, "(unset)") != b.get(k, "(unset)"):
            out.append(f"{label}{k} is {a.get(k, '(unset)')!r} there, {b.get(k, '(unset)')!r} now")
    return out


def load(directory, expect: dict):
    """(meta, state_arrays, samples or None) of DIR/checkpoint.npz, refused unless it matches.

    ``expect``: the meta of the run asking to resume (version, fingerprint, scenes). Raises
    ParameterError naming the directory: no checkpoint, an older format, or what differs.
    """
    directory = Path(directory)
    path = directory / CHECKPOINT_NAME
    where = f"--out / checkpoint_dir {str(directory)!r}"
    if not path.is_file():
        legacy = [n for n in LEGACY_NAMES if (directory / n).is_file()]
        if legacy:
            raise ParameterError(f"cannot resume from {where}: its {legacy[0]} was written by an older roughgas "
                                 "(before the engine contract); rerun without --resume or use another --out")
        raise ParameterError(f"cannot resume from {where}: there is no {CHECKPOINT_NAME} (runs with this --out "
                             "write one); run without --resume to start afresh")
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ParameterError(f"cannot resume from {where}: its {CHECKPOINT_NAME} has format "
                                 f"{meta.get('format', 1)}, this roughgas reads {FORMAT}; rerun without --resume "
                                 "or use another --out")
        diffs = []
        if meta["version"] != expect["version"]:
            diffs.append(f"roughgas version is {meta['version']} there, {expect['version']} now")
        diffs += _differences(meta["engine"], expect["engine"], "engine ")
        if len(meta["scenes"]) != len(expect["scenes"]):
            diffs.append(f"{len(meta['scenes'])} scene(s) there, {len(expect['scenes'])} now")
        else:
            for i, (a, b) in enumerate(zip(meta["scenes"], expect["scenes"])):
                label = "scene " if len(expect["scenes"]) == 1 else f"scene {i} "
                diffs += _differences(a, b, label)
        if not diffs and meta["scene_hash"] != expect["scene_hash"]:
            diffs.append("the scenes' hash differs")
        if diffs:
            more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
            raise ParameterError(f"cannot resume from {where}: its checkpoint belongs to another run: "
                                 f"{'; '.join(diffs[:3])}{more}; use another --out or rerun without --resume")
        state = {k[len("state__"):]: data[k] for k in data.files if k.startswith("state__")}
        samples = {k[len("samples__"):]: data[k] for k in data.files if k.startswith("samples__")} or None
    return meta, state, samples
