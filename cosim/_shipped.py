"""Where the data files that ship beside the package live (the arm files, the FMU
sources): like :mod:`cosim.errors`, imports nothing of cosim, so every layer may use it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any


def shipped_dir(
    root: Path, subdir: str, marker: str | None = None, files: Callable[[str], Any] | None = None
) -> Path:
    """``root / subdir`` of the source tree (a clone, an editable install; ``root`` is the
    directory holding the cosim package), else the ``share/cosim/<subdir>`` that
    pyproject's data-files installed: where the distribution's own file list says (venv,
    ``--user``, ``--prefix``, a system prefix), or beside the installed package (``pip
    --target`` moves the files and leaves its file list pointing elsewhere).

    A directory counts when it holds ``marker`` (a relative file path), or, without a
    marker, when it exists. ``files`` stands in for :func:`importlib.metadata.files`.
    Nothing found: the source-tree path (whose lookups then report what is missing)."""
    tree = root / subdir

    def has(c: Path) -> bool:
        return (c / marker).is_file() if marker is not None else c.is_dir()

    if has(tree):
        return tree
    from importlib import metadata

    try:
        listed = (files or metadata.files)("armcosim") or []
    except metadata.PackageNotFoundError:
        listed = []
    share = f"share/cosim/{subdir}/"
    candidates = []
    for f in listed:
        text = str(f).replace("\\", "/")
        at = text.find(share)
        if at < 0:
            continue
        rel = text[at + len(share) :]
        if marker is None or rel == marker:
            candidates.append(Path(f.locate()).resolve().parents[rel.count("/")])
    for base in (root, *root.parents[:3]):
        candidates.append(base / "share" / "cosim" / subdir)
    for c in candidates:
        if has(c):
            return c
    return tree
