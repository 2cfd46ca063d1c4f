"""The ``cosim`` command line: a thin layer over the library.

Every command lives in its own module of this package and registers itself through a
``register(subparsers)`` function. Errors the user can fix (a bad file, key or argument)
print one line and exit with code 2; a run that started and failed exits with code 1
after saving what it computed; Ctrl-C exits with 130 (a run that was interrupted saves
what it computed first). No traceback reaches the user.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from importlib import import_module
from typing import Any

from cosim import __version__
from cosim.errors import CosimError, SimulationError, printable

#: The command modules, in the order ``cosim --help`` lists them.
COMMANDS = (
    "run", "check", "tune", "sweep", "verify", "figures", "diagram", "animate", "fmu", "blocks",
    "cache", "serve",
)  # fmt: skip

EXIT_OK, EXIT_FAILED_RUN, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(CosimError):
    """A command-line argument is wrong."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage dump) and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    """The full parser, every command registered."""
    parser = _Parser(
        prog="cosim",
        description="Model and co-simulate a 6-DOF arm as a block diagram of co-simulation units.",
    )
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        import_module(f"cosim.cli.{name}").register(sub)
    return parser


def _show_warning(message: Any, category: Any, filename: str, lineno: int, *_: Any) -> None:
    """A warning as one line, ``cosim: warning: ...`` (no file and line of cosim's code)."""
    print(f"cosim: warning: {printable(message)}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        if getattr(args, "plugin", None):  # the user's block types, before any diagram
            from cosim.blocks.registry import load_plugin

            for module in args.plugin:
                load_plugin(module)
        return int(args.func(args) or EXIT_OK)
    except SimulationError as exc:
        print(f"cosim: error: {printable(exc)}", file=sys.stderr)
        return EXIT_INTERRUPTED if exc.interrupted else EXIT_FAILED_RUN
    except CosimError as exc:
        print(f"cosim: error: {printable(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:  # a file that could not be written after the checks (disk full, ...)
        print(f"cosim: error: {printable(exc)}", file=sys.stderr)
        return EXIT_FAILED_RUN
