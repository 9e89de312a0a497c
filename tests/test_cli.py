"""The CLI dispatcher (roughgas.cli.main): failures a user causes are one stderr line."""

import pytest

from roughgas import cli
from roughgas.cli import theory


@pytest.mark.parametrize(
    "exc, code, words",
    [
        (MemoryError(), 1, "out of memory"),
        (RuntimeError("RESOURCE_EXHAUSTED: Out of memory allocating 99 bytes."), 1, "out of memory"),
        (KeyboardInterrupt(), 130, "--resume"),
    ],
)
def test_resource_failures_are_one_line(exc, code, words, monkeypatch, capsys):
    def boom(args):
        raise exc

    monkeypatch.setattr(theory, "run", boom)
    assert cli.main(["theory"]) == code
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err


def test_other_exceptions_are_not_hidden(monkeypatch):
    # A bug must keep its traceback: only user-caused failures are turned into one line.
    def boom(args):
        raise ZeroDivisionError("bug")

    monkeypatch.setattr(theory, "run", boom)
    with pytest.raises(ZeroDivisionError):
        cli.main(["theory"])
