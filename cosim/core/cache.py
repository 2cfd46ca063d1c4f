"""The compile cache on disk: where it is, what it holds, and eviction of the least
recently used entries.

An **entry** is one generated module of :mod:`cosim.core.compiled` — a loop
(``loop_*``), a kernel wrapper (``wrap_*``) or a batch loop (``batch_*``) — with the
files kept for it: its source ``<stem>.py``, the marker of its first compilation
``<stem>.compiled``, its use stamp ``<stem>.used`` (touched whenever a process loads it:
its modification time is the entry's last use) and, in ``__pycache__``, Python's byte
code and numba's cache of it (``<stem>.run-14.py311.nbi``, ``.nbc``; kept elsewhere, and
then not counted, when ``NUMBA_CACHE_DIR`` is set). A generated module's name hashes its
source, which names the sources of the code it calls, so an entry is never stale: it is
only unused. When a new entry is written and the cache exceeds its size cap
(``COSIM_CACHE_MAX_MB``, default 500 MB), the least recently used entries are removed,
never one this process loaded nor one used within the last minute (another process may
be about to import it).

Only the standard library is imported here: ``cosim cache info`` answers at once.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

from cosim.errors import ConfigError

DEFAULT_MAX_MB = 500.0
#: entries used this recently are never evicted (a concurrent process may be loading one)
GRACE_S = 60.0
_KINDS = {"loop": "loops", "wrap": "kernel wrappers", "batch": "batch loops"}


class Entry(NamedTuple):
    """One cached generated module and the files kept for it."""

    stem: str  #: ``loop_<digest>``, ``wrap_<digest>`` or ``batch_<digest>``
    files: tuple[Path, ...]
    size: int  #: bytes, all its files together
    last_used: float  #: POSIX time of its last use

    @property
    def kind(self) -> str:
        """``loops``, ``kernel wrappers`` or ``batch loops``."""
        return _KINDS[self.stem.partition("_")[0]]


def cache_root() -> Path:
    """``$COSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/cosim``, else ``~/.cache/cosim``."""
    root = os.environ.get("COSIM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "cosim"
    )
    return Path(root)


def loops_dir() -> Path:
    """Where generated loops and wrappers (and numba's cache of them) are kept."""
    return cache_root() / "loops"


def max_bytes() -> int:
    """The cache's size cap: ``COSIM_CACHE_MAX_MB`` megabytes (default 500)."""
    text = os.environ.get("COSIM_CACHE_MAX_MB", "").strip()
    if not text:
        return int(DEFAULT_MAX_MB * 1e6)
    try:
        mb = float(text)
    except ValueError:
        mb = -1.0
    if not mb >= 0 or mb == float("inf"):
        raise ConfigError(f"COSIM_CACHE_MAX_MB: must be a number of megabytes >= 0, got {text!r}")
    return int(mb * 1e6)


def entries(directory: Path | None = None) -> list[Entry]:
    """The entries in ``directory`` (default :func:`loops_dir`), least recently used
    first."""
    directory = loops_dir() if directory is None else directory
    files: dict[str, list[Path]] = {}
    for folder in (directory, directory / "__pycache__"):
        try:
            names = os.listdir(folder)
        except FileNotFoundError:
            continue
        for name in names:
            stem = name.partition(".")[0]
            if stem.partition("_")[0] in _KINDS:
                files.setdefault(stem, []).append(folder / name)
    found = []
    for stem, paths in files.items():
        size, newest, used = 0, 0.0, None
        for path in paths:
            try:
                st = path.stat()
            except FileNotFoundError:  # removed meanwhile (another process evicting)
                continue
            size += st.st_size
            newest = max(newest, st.st_mtime)
            if path.name == f"{stem}.used":
                used = st.st_mtime
        found.append(Entry(stem, tuple(sorted(paths)), size, newest if used is None else used))
    return sorted(found, key=lambda e: (e.last_used, e.stem))


def mark_used(path: Path) -> None:
    """Stamp the entry of the generated module ``path`` as used now."""
    path.with_suffix(".used").touch()


def evict(
    directory: Path | None = None,
    limit: int | None = None,
    keep: Iterable[str] = (),
    now: float | None = None,
) -> list[Entry]:
    """Remove least recently used entries of ``directory`` until it holds at most
    ``limit`` bytes (default :func:`max_bytes`); never those named in ``keep`` nor those
    used within :data:`GRACE_S` of ``now``. Returns the removed entries."""
    limit = max_bytes() if limit is None else limit
    now = time.time() if now is None else now
    kept = set(keep)
    found = entries(directory)
    total = sum(e.size for e in found)
    removed = []
    for entry in found:  # oldest first
        if total <= limit:
            break
        if entry.stem in kept or entry.last_used > now - GRACE_S:
            continue
        _remove(entry.files)
        total -= entry.size
        removed.append(entry)
    return removed


def clear(directory: Path | None = None) -> list[Entry]:
    """Remove every entry of ``directory`` (default :func:`loops_dir`; a file left
    half-written by a process that died belongs to its entry). Returns the removed
    entries."""
    found = entries(directory)
    for entry in found:
        _remove(entry.files)
    return found


def _remove(paths: Iterable[Path]) -> None:
    for path in paths:
        path.unlink(missing_ok=True)  # another process may have removed it first
