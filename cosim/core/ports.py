"""Named tuples of port views: how a kernel reads its inputs and writes its outputs by name.

A kernel block's kernels receive its ports as named tuples of numpy views, one field per
port, so a kernel reads ``u.ref[i]`` and writes ``y.tau[i]`` instead of counting offsets::

    In = port_tuple(("ref", "meas"))     # the class for a block with inputs ref, meas
    u = In(ref=src[3:9], meas=src[12:18])

Each view is the port's slice of the master's signal buffer (a connection carries a
contiguous channel range, so every port is one contiguous slice; reading it is one load).
The classes are made on demand, one per tuple of names, and live in this module under a
name that encodes the fields (``P_3ref_4meas``), so that numba's on-disk cache can pickle a
kernel signature that mentions them and find the class again in another process
(``__getattr__`` below recreates it on lookup).
"""

from __future__ import annotations

import re
from collections import namedtuple
from typing import Any

_CLASSES: dict[str, type] = {}
_NAME = re.compile(r"^P(?:_\d+[A-Za-z_][A-Za-z0-9_]*)*$")


def _class_name(names: tuple[str, ...]) -> str:
    # length-prefixed fields: unambiguous whatever the port names contain ("a__b", "u1")
    return "P" + "".join(f"_{len(n)}{n}" for n in names)


def _fields(class_name: str) -> tuple[str, ...]:
    fields, i = [], 1
    while i < len(class_name):
        if class_name[i] != "_":
            raise AttributeError(class_name)
        j = i + 1
        while j < len(class_name) and class_name[j].isdigit():
            j += 1
        size = int(class_name[i + 1 : j])
        fields.append(class_name[j : j + size])
        i = j + size
    return tuple(fields)


def port_tuple(names: tuple[str, ...] | list[str]) -> type:
    """The named-tuple class with fields ``names`` (made once per process)."""
    names = tuple(names)
    key = _class_name(names)
    cls = _CLASSES.get(key)
    if cls is None:
        # a port called as a Python keyword ("lambda") or with a leading "_" is a field
        # _i, reached by position (u[i]); namedtuple would refuse it
        cls = namedtuple(key, names, rename=True)  # type: ignore[misc]
        cls.__module__ = __name__
        cls.__qualname__ = key
        _CLASSES[key] = cls
    return cls


def __getattr__(name: str) -> Any:
    """Recreate a port-tuple class by its name (numba's cache unpickles it so)."""
    if _NAME.match(name):
        return port_tuple(_fields(name))
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
