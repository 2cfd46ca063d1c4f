"""Typed errors of cosim.

This is a leaf module: it imports nothing from cosim, so every package (``core`` included)
may raise these. Every message is one line that names the file, block, port or key at
fault; the command line prints it and exits with code 2 (1 for a run that started and
failed, see :class:`SimulationError`).
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

_CONTROL = {c: f"\\x{c:02x}" for c in (*range(0x00, 0x20), 0x7F)}
_CONTROL.update({c: f"\\x{c:02x}" for c in range(0x80, 0xA0)})  # C1 controls (ESC's twins)
_CONTROL.update({0x09: "\\t", 0x0A: "\\n", 0x0D: "\\r"})
#: bidirectional overrides and isolates: they reorder what a terminal shows
_CONTROL.update({c: f"\\u{c:04x}" for c in (*range(0x202A, 0x202F), *range(0x2066, 0x206A))})


def printable(text: object) -> str:
    """``text`` with every control character escaped (``\\x1b``, ``\\n``, ...), so a
    message quoting a file's key or an FMU's text is one line that cannot move the cursor,
    change colours or rewrite the terminal's title."""
    return str(text).translate(_CONTROL)


def did_you_mean(name: str, valid: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``valid`` to ``name``, or ``""``."""
    close = difflib.get_close_matches(str(name), sorted(valid), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


class CosimError(Exception):
    """Base class of every error cosim raises on purpose."""


class ConfigError(CosimError, ValueError):
    """A data file (arm model, diagram) or one of its keys is malformed or invalid.

    Parameters
    ----------
    message
        What is wrong, one line.
    file
        The file at fault, if any; prefixed to the message.
    key
        The dotted key at fault (``"links.mass"``), if any; prefixed to the message.
    """

    def __init__(self, message: str, *, file: object | None = None, key: str | None = None):
        self.file = None if file is None else str(file)
        self.key = key
        self.reason = message
        where = ": ".join(x for x in (self.file, key) if x)
        super().__init__(f"{where}: {message}" if where else message)


class InputError(CosimError, ValueError):
    """An argument passed to the API has the wrong shape, type or value (NaN, inf, ...)."""


class DiagramError(CosimError):
    """The wiring of a diagram is invalid: unknown port, unconnected input, loops, ..."""


class SimulationError(CosimError):
    """A run started and stopped early: a block raised, produced NaN/inf, or was interrupted.

    ``result`` holds everything recorded up to the failing tick (marked incomplete).
    """

    def __init__(self, message: str, *, result: Any = None, interrupted: bool = False):
        self.result = result
        self.interrupted = interrupted  # stopped by Ctrl-C
        super().__init__(message)


class OutputError(CosimError, OSError):
    """A results or figure file could not be written (a full disk, no permission, ...).

    An :class:`OSError` too (``errno`` kept), so code that handles a failed write still
    does; the message names the file, which a failing ``write`` does not ("[Errno 28] No
    space left on device" alone).
    """

    def __init__(self, path: object, exc: OSError):
        reason = exc.strerror or str(exc)
        super().__init__(exc.errno, f"{path}: could not write: {reason}")
        self.path = str(path)
        self.reason = reason

    def __str__(self) -> str:
        return str(self.args[1])

    def __reduce__(self) -> tuple[Any, ...]:
        # pickled as it was made (a figure worker's error reaches the parent process)
        return (type(self), (self.path, OSError(self.errno, self.reason)))


@contextmanager
def writing(path: str | os.PathLike[str]) -> Iterator[None]:
    """Turn an :class:`OSError` raised while writing ``path`` into an :class:`OutputError`
    naming it (one that already names a file is passed on)."""
    try:
        yield
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(path, exc) from None
