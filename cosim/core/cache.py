"""The compile cache on disk: where it is, what it holds, and eviction of the least
recently used entries.

An **entry** is one generated module of :mod:`cosim.core.compiled` — a loop
(``loop_*``), a kernel wrapper (``wrap_*``), a batch loop (``batch_*``) or a subsystem's
segment (``seg_*``) — with the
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

**Repairs.** An entry that fails to load (a truncated or corrupt numba cache file: a
process killed while writing it, a full disk) is discarded and compiled again, once, with
a :class:`CacheWarning` (:func:`repairing`); a cache folder that cannot be written (a
read-only home, a shared folder) gives way to a temporary one for the process, with a
warning that names ``COSIM_CACHE_DIR`` (:func:`writable_loops_dir`).

Only the standard library is imported here: ``cosim cache info`` answers at once.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from cosim.errors import ConfigError

DEFAULT_MAX_MB = 500.0
#: entries used this recently are never evicted (a concurrent process may be loading one)
GRACE_S = 60.0
_KINDS = {
    "loop": "loops",
    "wrap": "kernel wrappers",
    "batch": "batch loops",
    "seg": "subsystem segments",  # a subsystem's own function, called by loops
}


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


class CacheWarning(UserWarning):
    """The compile cache was repaired or replaced: the run goes on, slower this once."""


#: the loops folder each configured one resolved to in this process (itself, or a
#: temporary folder when it cannot be written): decided once, so every loop agrees
_RESOLVED: dict[str, Path] = {}


def writable_loops_dir() -> Path:
    """:func:`loops_dir` if this process can write there, else a temporary folder (removed
    at exit), with a :class:`CacheWarning` naming ``COSIM_CACHE_DIR``."""
    wanted = loops_dir()
    key = str(wanted)
    if key in _RESOLVED:
        return _RESOLVED[key]
    try:
        wanted.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=wanted, prefix=".probe-"):
            pass
        _RESOLVED[key] = wanted
        return wanted
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
    tmp = Path(tempfile.mkdtemp(prefix="cosim-cache-")) / "loops"
    tmp.mkdir()
    owner = os.getpid()
    atexit.register(lambda: os.getpid() == owner and shutil.rmtree(tmp.parent, True))
    warnings.warn(
        f"the compile cache {wanted.parent} cannot be written ({reason}): this run compiles "
        f"into a temporary folder, which is removed at exit; set COSIM_CACHE_DIR to a "
        "writable folder to keep compiled loops between runs",
        CacheWarning,
        stacklevel=2,
    )
    _RESOLVED[key] = tmp
    return tmp


T = TypeVar("T")


def _failed_cache(exc: BaseException) -> Any:
    """The numba cache (``Cache`` or its index file) whose loading raised ``exc``, if it
    was loading that raised it, else None."""
    tb = exc.__traceback__
    found = None
    while tb is not None:
        frame = tb.tb_frame
        filename = frame.f_code.co_filename.replace("\\", "/")
        if filename.endswith("numba/core/caching.py") and frame.f_code.co_name in (
            "load_overload",
            "_load_overload",
            "load",
            "_load_index",
            "_load_data",
        ):
            this = frame.f_locals.get("self")
            if this is not None and callable(getattr(this, "flush", None)):
                found = this  # the innermost: the very file that failed
        tb = tb.tb_next
    return found


def repairing(call: Callable[[], T], what: str) -> T:
    """``call()``; when numba fails to load one of its cache entries on the way (the
    exception comes from its cache loading), that entry is discarded, a
    :class:`CacheWarning` says so, and ``call()`` runs again, compiling afresh: once per
    broken entry (an entry that fails again after its repair is not a cache problem, and
    its error propagates)."""
    repaired: set[int] = set()
    while True:
        try:
            return call()
        except Exception as exc:
            broken = _failed_cache(exc)
            if broken is None or id(broken) in repaired:
                raise
            repaired.add(id(broken))
            where = getattr(broken, "_index_path", None) or getattr(
                getattr(broken, "_cache_file", None), "_index_path", "its cache"
            )
            warnings.warn(
                f"{what}: a compile cache entry could not be loaded ({type(exc).__name__}: "
                f"{' '.join(str(exc).split())}; {where}): it is discarded and compiled again",
                CacheWarning,
                stacklevel=2,
            )
            broken.flush()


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
