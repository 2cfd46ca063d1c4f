"""The FMUs of fmus/, built once per session (tests/conftest.py's ``shipped_fmus``)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmus(shipped_fmus: dict[str, Path]) -> dict[str, Path]:
    """name -> .fmu (FMI 2.0) for every FMU, plus "servo_fmi3" (FMI 3.0) and the other
    FMI 3.0 builds."""
    return shipped_fmus
