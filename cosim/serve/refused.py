"""The workbench's refusal of a value from the page (its own module: the page session and
the tuning panel both raise it)."""

from __future__ import annotations

from cosim.errors import CosimError


class RefusedError(CosimError):
    """A value from the page the diagram cannot take; ``key`` names the field."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key
