"""roughgas.io: atomic writes leave either the old or the new file, never a partial one."""

import os
import stat

import numpy as np
import pytest

from roughgas import io


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out" / "a.txt"
    io.write_text_atomic(target, "first")
    io.write_text_atomic(target, "second")
    assert target.read_text() == "second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]


def test_atomic_write_respects_umask(tmp_path):
    # mkstemp creates files 0600; results must be readable like any file written with open().
    old = os.umask(0o022)
    try:
        path = io.write_text_atomic(tmp_path / "b.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o644


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "c.txt"
    io.write_text_atomic(target, "old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        io.write_text_atomic(target, "new")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.txt"]


def test_csv_round_trip_is_exact(tmp_path):
    # 17 significant digits round-trip every float64 exactly.
    rng = np.random.default_rng(0)
    cols = {"t": np.linspace(0, 1, 7), "T_tr": rng.random(7) * 1e-300, "T_rot": rng.random(7) * 1e300}
    back = io.read_csv(io.write_csv_atomic(tmp_path / "d.csv", cols))
    for k, v in cols.items():
        np.testing.assert_array_equal(back[k], v)


def test_json_writes_inf_as_string(tmp_path):
    import json

    path = io.write_json_atomic(tmp_path / "e.json", {"mu": float("inf"), "x": np.float64(2.5), "a": np.arange(3)})
    assert json.loads(path.read_text()) == {"mu": "inf", "x": 2.5, "a": [0, 1, 2]}
