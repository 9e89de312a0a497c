"""The ``roughgas`` command line: one module per subcommand, each with ``register(subparsers)``.

Compiled programs are kept in JAX's persistent compilation cache (``roughgas._cache``:
~/.cache/roughgas/xla, or $ROUGHGAS_COMPILATION_CACHE; "off" disables it).

Errors in user input (ParameterError, a missing file) print one line on stderr and exit 2;
there is no traceback for a user's mistake.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .._validate import ParameterError

#: Subcommand modules, in the order ``roughgas --help`` lists them.
SUBCOMMANDS = ["theory", "simulate", "scenes", "fit", "sweep"]


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = _OneLineErrorParser(
        prog="roughgas",
        description="Driven granular gases of rough, inelastic, frictional spheres. "
        "Units: diameter, particle mass and k_B = 1 unless stated; temperatures are energies per degree of freedom.",
    )
    parser.add_argument("--version", action="version", version=f"roughgas {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f".{name}", __name__).register(sub)
    return parser


class _OneLineErrorParser(argparse.ArgumentParser):
    """argparse parser whose usage errors are one stderr line (exit 2), like ParameterError."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # compiled programs persist across runs (roughgas._cache: most of a short run is compilation);
    # ROUGHGAS_COMPILATION_CACHE=off disables it
    from .._cache import enable_compilation_cache

    enable_compilation_cache()
    try:
        return int(args.func(args) or 0)
    except (ParameterError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        print(f"roughgas {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"roughgas {args.command}: interrupted (a run with --out keeps its last checkpoint: "
              "repeat the command with --resume)", file=sys.stderr)
        return 130
    except Exception as exc:
        # Out of memory is a sizing problem of the user's scene, not a bug: say so in one line.
        if "RESOURCE_EXHAUSTED" in str(exc) or isinstance(exc, MemoryError):
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            print(f"roughgas {args.command}: error: out of memory ({first}); reduce N or the batch", file=sys.stderr)
            return 1
        raise


def float_or_inf(text: str) -> float:
    """argparse type accepting numbers and 'inf' (for friction)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
