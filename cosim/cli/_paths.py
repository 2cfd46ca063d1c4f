"""Output directories of the commands, checked before any work is done."""

from __future__ import annotations

import os
from pathlib import Path

from cosim.errors import CosimError


class OutputPathError(CosimError):
    """An output directory cannot be created or written."""


def output_dir(path: Path, option: str = "--out") -> Path:
    """Create ``path`` (and its parents) and check it is writable, before a run starts, so
    a bad ``--out`` costs one line, not a finished run.

    Raises
    ------
    OutputPathError
        ``<option> '<path>': cannot create the output directory (<reason>)``, or
        ``... is not writable``.
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputPathError(
            f"{option} '{path}': cannot create the output directory ({reason})"
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} '{path}': the output directory is not writable")
    return path
