"""Shared fixtures. Every random draw takes an explicit seed."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARMS = ROOT / "models" / "arms"
GOLDEN = Path(__file__).resolve().parent / "golden"


@pytest.fixture(scope="session")
def ur5e_path() -> Path:
    return ARMS / "ur5e.toml"


@pytest.fixture(scope="session")
def ur5e_mdh_path() -> Path:
    return ARMS / "ur5e_mdh.toml"
