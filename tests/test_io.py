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


def test_csv_numbers_are_shortest_round_trip_and_header_lines_are_read_back(tmp_path):
    # 0.95 is written as 0.95 (not 0.94999999999999996) and still reads back bit for bit.
    cols = {"t": np.array([0.0, 0.1, 0.95]), "T": np.array([1e-300, np.inf, 2.5])}
    path = io.write_csv_atomic(tmp_path / "f.csv", cols, header={"units": {"t": "time"}, "closure": "paper"})
    lines = path.read_text().splitlines()
    assert lines[0] == "t,T" and lines[-1] == "0.95,2.5" and "inf" in lines[-2]
    back, meta = io.read_csv_header(path)
    for k, v in cols.items():
        np.testing.assert_array_equal(back[k], v)
    assert meta == {"units": {"t": "time"}, "closure": "paper"}
    # The '#' lines follow the column names, so numpy's own readers skip them.
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", comments="#", skiprows=1)[:, 0], cols["t"])
    assert np.genfromtxt(path, delimiter=",", names=True, comments="#")["t"][2] == 0.95


@pytest.mark.parametrize("text, words", [("", "empty file"), ("t,T_tr,T_rot\n", "no data rows"),
                                         ("t,T_tr\n1,2\n3\n", "line 3"), ("t,T\n1,x\n", "not numbers")])
def test_bad_csv_is_one_parameter_error_naming_the_file(tmp_path, text, words):
    import warnings

    from roughgas import ParameterError

    path = tmp_path / "bad.csv"
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "empty input file" UserWarning would fail here
        with pytest.raises(ParameterError, match=words) as info:
            io.read_csv(path)
    assert str(path) in str(info.value)


def test_check_output_path_names_the_flag_and_creates_nothing(tmp_path):
    from roughgas import ParameterError

    a_file = tmp_path / "plain"
    a_file.write_text("x")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        cases = [
            (dict(path=a_file, flag="--out", directory=True), "existing file"),
            (dict(path=tmp_path, flag="--plot"), "existing directory"),
            (dict(path=a_file / "sub" / "x.csv", flag="--out"), "is a file, not a directory"),
        ]
        if not os.access(locked, os.W_OK):  # root may write anywhere: then there is nothing to refuse
            cases.append((dict(path=locked / "new" / "x.csv", flag="--out"), "not writable"))
        for kwargs, words in cases:
            with pytest.raises(ParameterError, match=words) as info:
                io.check_output_path(**kwargs)
            assert str(info.value).startswith(kwargs["flag"])
        # Missing levels are fine (created when written), and nothing is created by the check.
        assert io.check_output_path(tmp_path / "a" / "b" / "c.csv", "--out") == tmp_path / "a" / "b" / "c.csv"
        assert not (tmp_path / "a").exists()
        with pytest.raises(ParameterError, match="--out and --plot"):
            io.distinct_paths(**{"--out": tmp_path / "f.png", "--plot": str(tmp_path / "f.png")})
    finally:
        locked.chmod(0o700)
