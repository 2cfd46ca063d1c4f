"""The README's Python example runs as written (from the repository root's layout)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from cosim.core.results import Results

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_python_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1
    os.symlink(ROOT / "models", tmp_path / "models")  # its paths are relative to the root
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    assert namespace["res"].success  # type: ignore[attr-defined]
    saved = Results.load(tmp_path / "out" / "servo.npz")
    assert saved.complete
    assert saved.metadata["overrides"] == {"ctl.num": [40, 750]}
