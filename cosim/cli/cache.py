"""``cosim cache info|clear``: the compile cache of generated loops and kernel wrappers."""

from __future__ import annotations

import argparse
import time

_EPILOG = """examples:
  cosim cache info
  cosim cache clear
  COSIM_CACHE_MAX_MB=200 cosim cache info

The cache lives in $COSIM_CACHE_DIR/loops (default ~/.cache/cosim/loops). When a new
entry is written and it exceeds COSIM_CACHE_MAX_MB megabytes (default 500), the least
recently used entries are removed.
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "cache",
        help="show or clear the cache of compiled loops",
        description="Show where the compiled engine's cache is, how many entries it holds "
        "and their size (info), or remove them all (clear); a removed loop is compiled "
        "again on its next run.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("action", choices=("info", "clear"), help="what to do")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from cosim.core import cache

    directory = cache.loops_dir()
    if args.action == "clear":
        removed = cache.clear(directory)
        size = sum(e.size for e in removed)
        print(f"removed {len(removed)} entries ({_mb(size)}) from {directory}")
        return 0
    limit = cache.max_bytes()
    found = cache.entries(directory)
    print(f"cache: {directory}")
    if not found:
        print(f"entries: none (cap {_mb(limit)}, COSIM_CACHE_MAX_MB)")
        return 0
    kinds: dict[str, int] = {}
    for entry in found:
        kinds[entry.kind] = kinds.get(entry.kind, 0) + 1
    detail = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items()))
    print(f"entries: {len(found)} ({detail})")
    print(f"size: {_mb(sum(e.size for e in found))} of a cap of {_mb(limit)} (COSIM_CACHE_MAX_MB)")
    print(f"least recently used: {_when(found[0].last_used)} ({found[0].stem})")
    print(f"most recently used: {_when(found[-1].last_used)} ({found[-1].stem})")
    return 0


def _mb(size: int) -> str:
    return f"{size / 1e6:.1f} MB"


def _when(stamp: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(stamp))
