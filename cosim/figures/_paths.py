"""Where the figures find the shipped diagrams (shared by the registry and the sweep
figures, below both)."""

from __future__ import annotations

from pathlib import Path


def shipped_diagram(name: str) -> Path:
    """A shipped diagram file (``models/diagrams`` beside the shipped arm files, in a
    source tree or where the wheel installed them)."""
    from cosim.robot.model import ARMS_DIR

    return ARMS_DIR.parent / "diagrams" / name
