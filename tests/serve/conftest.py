"""Fixtures of the workbench tests: a private copy of the shipped diagrams (the tests
write gains into them) and the server's configuration."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytest.importorskip("starlette")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A root with ``diagrams/servo_step.toml``, ``diagrams/arm_quintic.toml`` and the arm
    files they name (``../arms``)."""
    root = tmp_path_factory.mktemp("served")
    shutil.copytree(ROOT / "models" / "arms", root / "arms")
    (root / "diagrams").mkdir()
    for name in ("servo_step.toml", "arm_quintic.toml"):
        shutil.copy(ROOT / "models" / "diagrams" / name, root / "diagrams" / name)
    return root / "diagrams"
