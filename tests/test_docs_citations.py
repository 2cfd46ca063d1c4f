"""Docstrings cite documents the repository holds (issue 19: they cited SERVO_SPEC.md and
DESIGN.md, which are not in it)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(
    p for d in ("cosim", "tests", "benchmarks", "scripts") for p in (ROOT / d).rglob("*.py")
)


def test_no_source_cites_a_document_outside_the_repository() -> None:
    outside = re.compile(r"\b(SERVO_SPEC|DESIGN)\.md")
    found = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in SOURCES
        if p != Path(__file__)
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if outside.search(line)
    ]
    assert found == []


def test_every_cited_docs_page_exists() -> None:
    cited = {
        m for p in SOURCES for m in re.findall(r"docs/[\w-]+\.md", p.read_text(encoding="utf-8"))
    }
    assert "docs/servo.md" in cited
    assert [c for c in sorted(cited) if not (ROOT / c).is_file()] == []
