"""Argument packs: a kernel block's run arguments in one numba object, for the
interpreted engine.

Calling a numba function from Python unboxes every argument; an array costs a memory-info
allocation each time, and a kernel block's call carries six to a dozen of them (the
parameter tuple, the state, the port views). The interpreted engine instead packs a
block's ``(P, x, u, du, y, dy)`` once per run into a :class:`KernelArgs` (a numba
StructRef: unboxing it is reading one pointer) and calls a small compiled wrapper per
kernel, ``call(t, A)``, which calls the kernel with ``A.P, A.x, ...`` inside compiled
code: the same kernel, the same arguments, about half the cost of a call from Python.
:class:`MasterArgs` does the same for the master's per-tick record.
"""

from __future__ import annotations

from typing import Any

from numba import njit
from numba.core import types
from numba.experimental import structref


@structref.register
class KernelArgsType(types.StructRef):
    """numba's type of :class:`KernelArgs` (one per combination of field types)."""

    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class KernelArgs(structref.StructRefProxy):
    """A kernel block's ``(P, x, u, du, y, dy)`` for one run. (``KernelArgs(...)`` from
    Python compiles numba's constructor anew in every process for the field types; the
    interpreted engine makes its packs with :func:`cosim.core.compiled.kernel_pack`,
    whose constructor is cached beside each kernel's wrapper.)"""


structref.define_proxy(KernelArgs, KernelArgsType, ["P", "x", "u", "du", "y", "dy"])


@structref.register
class MasterArgsType(types.StructRef):
    """numba's type of :class:`MasterArgs`."""

    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class MasterArgs(structref.StructRefProxy):
    """The master's record arguments for one run: signals, records, columns, growth."""

    def __new__(cls, sig: Any, rec: Any, cols: Any, all_cols: Any, grow: Any) -> MasterArgs:
        return _new_master_args(sig, rec, cols, all_cols, grow)  # type: ignore[no-any-return]


structref.define_proxy(MasterArgs, MasterArgsType, ["sig", "rec", "cols", "all_cols", "grow"])


# Cached (its fields are arrays and a bool, whatever the diagram): StructRefProxy's own
# constructor would be compiled anew in every process (0.3-0.8 s here).
@njit(cache=True)
def _new_master_args(sig: Any, rec: Any, cols: Any, all_cols: Any, grow: Any) -> Any:
    return MasterArgs(sig, rec, cols, all_cols, grow)
