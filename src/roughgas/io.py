"""Output files: checked before any work, written atomically, self-describing.

* ``check_output_path`` tells, before a command computes anything, whether a file (or a
  directory) can be written where the user asked, naming the flag that gave the path.
* Every file is written to a temporary name beside it, flushed, fsynced and renamed over the
  target, so a crash never leaves a half-written result.
* CSV files (``write_csv_atomic``) have one header line of column names, then ``#`` lines that
  say what the file holds (``# key: value``, values in JSON: units, parameters, ...), then the
  rows. Numbers are the shortest decimal that reads back to the same float64 (``repr``).
  ``numpy.loadtxt(f, delimiter=",", comments="#", skiprows=1)``,
  ``numpy.genfromtxt(f, delimiter=",", names=True, comments="#")`` and
  ``pandas.read_csv(f, comment="#")`` read them; ``read_csv`` / ``read_csv_header`` here
  return the columns and the ``#`` metadata.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np


def check_output_path(path, flag: str, *, directory: bool = False) -> Path:
    """Raise ParameterError (naming ``flag``) unless ``path`` can be written; create nothing.

    A file path must not be an existing directory; a directory path (``directory=True``) must
    not be an existing file. The nearest existing ancestor must be a directory that this
    process may write into (every missing level is created later, when the output is
    written); an existing target must itself be writable. Returns the path.
    """
    from ._validate import ParameterError

    path = Path(path)
    where = f"{flag} {str(path)!r}"
    if str(path) == "":
        raise ParameterError(f"{flag}: empty path")
    if path.exists():
        if directory and not path.is_dir():
            raise ParameterError(f"{where} is an existing file; a directory is needed here")
        if not directory and path.is_dir():
            raise ParameterError(f"{where} is an existing directory; a file name is needed here")
        if not os.access(path, os.W_OK | (os.X_OK if directory else 0)):
            raise ParameterError(f"{where} is not writable")
        if directory:
            return path
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ParameterError(f"{where} cannot be created: {str(ancestor)!r} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ParameterError(f"{where} cannot be written: directory {str(ancestor)!r} is not writable")
    return path


def distinct_paths(**paths) -> None:
    """Raise ParameterError if two flags name the same file (one output would overwrite another)."""
    from ._validate import ParameterError

    seen = {}
    for flag, p in paths.items():
        if p is None:
            continue
        key = os.path.abspath(os.fspath(p))
        if key in seen:
            raise ParameterError(f"{seen[key]} and {flag} name the same file {str(p)!r}: one would overwrite the other")
        seen[key] = flag


def write_bytes_atomic(path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates 0600; give the result the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text_atomic(path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode())


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.ndarray, np.generic)) or hasattr(obj, "__jax_array__") or type(obj).__module__.startswith("jax"):
        arr = np.asarray(obj)
        return _jsonable(arr.tolist()) if arr.ndim else _jsonable(arr.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return "inf" if obj > 0 else ("-inf" if obj < 0 else "nan")
    return obj


def to_json(obj) -> str:
    """JSON text; numpy/JAX values become plain numbers, inf becomes the string "inf"."""
    return json.dumps(_jsonable(obj), indent=2, sort_keys=False) + "\n"


def write_json_atomic(path, obj) -> Path:
    return write_text_atomic(path, to_json(obj))


def _number(x: float) -> str:
    """Shortest decimal text that reads back to the same float64 (0.95, not 0.94999999999999996)."""
    return repr(x) if math.isfinite(x) else ("nan" if x != x else ("inf" if x > 0 else "-inf"))


def write_csv_atomic(path, columns: dict, header: dict | None = None) -> Path:
    """Write equal-length columns (name -> 1D array) as CSV: column names, ``#`` metadata, rows.

    ``header`` (optional) is written as ``# key: value`` lines after the column names, each
    value as JSON (strings stay readable, dicts keep their structure). Give every file at least
    ``units`` (column -> unit) so that it says what it holds.
    """
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    for key, value in (header or {}).items():
        text = value if isinstance(value, str) else json.dumps(_jsonable(value))
        lines.append(f"# {key}: {text}")
    lines += [",".join(map(_number, row)) for row in data.tolist()]
    return write_text_atomic(path, "\n".join(lines) + "\n")


def read_csv_header(path) -> tuple[dict, dict]:
    """(columns, metadata) of a CSV written by ``write_csv_atomic`` (or any CSV with a header line).

    columns: name -> float64 array; metadata: the ``# key: value`` lines (values parsed as JSON
    where they are JSON, else kept as text). Raises ParameterError naming the file if it is
    empty, has no data rows, or has a row that is not numbers of the header's width.
    """
    from ._validate import ParameterError

    path = Path(path)
    header, meta, rows = None, {}, []
    with open(path) as fh:
        for lineno, line in enumerate(fh, 1):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                key, sep, value = text[1:].partition(":")
                if sep:
                    value = value.strip()
                    try:
                        meta[key.strip()] = json.loads(value)
                    except ValueError:
                        meta[key.strip()] = value
                continue
            if header is None:
                header = [h.strip() for h in text.split(",")]
                continue
            fields = text.split(",")
            if len(fields) != len(header):
                raise ParameterError(f"{path}: line {lineno} has {len(fields)} values, the header {len(header)} columns")
            try:
                rows.append([float(x) for x in fields])
            except ValueError:
                raise ParameterError(f"{path}: line {lineno} is not numbers: {text[:60]!r}") from None
    if header is None:
        raise ParameterError(f"{path}: empty file (expected a header line of column names, then rows of numbers)")
    if not rows:
        raise ParameterError(f"{path}: no data rows after the header line {','.join(header)!r}")
    data = np.array(rows, dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}, meta


def read_csv(path) -> dict:
    """Read a CSV with a header line (``#`` lines skipped) into name -> float64 array."""
    return read_csv_header(path)[0]


def save_figure_atomic(fig, path, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the suffix)."""
    import io as _io

    buf = _io.BytesIO()
    fmt = Path(path).suffix.lstrip(".") or "png"
    fig.savefig(buf, format=fmt, **kwargs)
    return write_bytes_atomic(path, buf.getvalue())
