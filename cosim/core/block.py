"""Ports and the Block base class: a co-simulation unit with the FMI Co-Simulation lifecycle.

A block **declares** its ports and parameters in its constructor; the diagram allocates
the signal storage and binds every port to it once, at build time. The lifecycle, called
by the master (:func:`cosim.core.master.simulate`), is::

    setup()                 once per build, after port widths and units are resolved:
                            validate parameters against widths, allocate state
    initialize(t0)          before every run: set the state to its initial value
    outputs(k, t)           y_k = g(x_k, u_k)     (u_k read only by feedthrough outputs)
    advance(k, t, h)        x_{k+r} = F(x_k, u_k) over [t, t + h], inputs held (h = rate*dt)
    terminate()             after every run, also after a failure

Ports are numpy views: an output port's ``value`` is its slice of the diagram's signal
buffer, an input port's ``value`` is the slice of its source (zero copy). ``outputs`` writes
``port.value[...]`` in place and never rebinds it.

Feedthrough is declared per output but scheduled per block: ``outputs`` computes all of
a block's outputs in one call, so a block with any feedthrough output is placed after the
sources of all its inputs. A loop that passes through a block's state-only output while
another of its outputs has feedthrough is therefore reported as an algebraic loop; split
such a block in two.

Widths and units may be left open (``None``) at declaration and are then resolved from the
connections: ports declared with ``inherit_width=True`` (resp. ``inherit_unit=True``) form a
group that takes one common width (resp. unit) — the rule of element-wise blocks.

Blocks whose arithmetic is a numba kernel derive from :class:`KernelBlock`; diagrams made
only of them can run in a single compiled loop (see :mod:`cosim.core.compiled`).
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from cosim.errors import DiagramError, InputError, did_you_mean

Array = NDArray[np.float64]
Index = NDArray[np.intp]
#: the parameter tuple of a kernel: whatever arrays (and numbers) the block packs
Params = tuple[Any, ...]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def normalize_unit(unit: str | None) -> str | None:
    """Canonical spelling of a unit: ``"N·m"``, ``"N*m"`` and ``"N  m"`` all become ``"N m"``."""
    if unit is None:
        return None
    return " ".join(unit.replace("·", " ").replace("*", " ").split())


#: ``" (did you mean 'x'?)"`` for the closest valid name, or ``""``
suggest = did_you_mean


@dataclass(eq=False)
class Port:
    """A named, typed signal end of a block.

    ``width`` and ``unit`` are ``None`` until resolved at build time; ``value`` is bound
    then (a float64 view of length ``width``).
    """

    block: Block = field(repr=False)
    name: str
    direction: Literal["in", "out"]
    width: int | None = None
    unit: str | None = None
    feedthrough: bool = False  # outputs: depends on the block's inputs at the same tick
    inherit_width: bool = False
    inherit_unit: bool = False
    value: Array = field(default_factory=lambda: np.zeros(0), repr=False)
    declared: tuple[int | None, str | None] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.declared = (self.width, self.unit)

    @property
    def path(self) -> str:
        """``"block.port"``."""
        return f"{self.block.name}.{self.name}"

    def __str__(self) -> str:
        return self.path


class Block:
    """Base of every co-simulation unit. Subclasses declare ports in ``__init__``.

    Parameters
    ----------
    name
        Identifier of the block in its diagram (letters, digits, ``_``).
    rate
        The block runs every ``rate`` base ticks (an integer >= 1) and holds its outputs
        in between; its ``advance`` then covers ``h = rate * dt``.
    """

    #: parameter names whose values are file paths (resolved relative to the diagram file)
    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ()
    #: whether the master records this block's inputs by default (sinks such as Recorder)
    records_inputs: ClassVar[bool] = False

    def __init__(self, name: str, *, rate: int = 1):
        if not isinstance(name, str) or not _NAME.match(name):
            raise DiagramError(f"invalid block name {name!r}: use letters, digits and '_'")
        if isinstance(rate, bool) or not isinstance(rate, (int, np.integer)) or rate < 1:
            raise DiagramError(f"block '{name}': rate must be an integer >= 1, got {rate!r}")
        self.name = name
        self.rate = int(rate)
        self.in_ports: dict[str, Port] = {}
        self.out_ports: dict[str, Port] = {}
        self.parameters: dict[str, Any] = {}
        self._has_run = False  # set by the master: a block that ran is reset before rerunning

    # ------------------------------------------------------------------ declaration

    def declare_input(
        self,
        name: str,
        width: int | None = None,
        unit: str | None = None,
        *,
        inherit_width: bool | None = None,
        inherit_unit: bool | None = None,
    ) -> Port:
        """Declare an input port. An open width/unit (``None``) is inherited by default."""
        return self._declare(
            name,
            "in",
            width,
            unit,
            False,
            width is None if inherit_width is None else inherit_width,
            unit is None if inherit_unit is None else inherit_unit,
        )

    def declare_output(
        self,
        name: str,
        width: int | None = None,
        unit: str | None = None,
        *,
        feedthrough: bool = False,
        inherit_width: bool | None = None,
        inherit_unit: bool | None = None,
    ) -> Port:
        """Declare an output port; ``feedthrough`` if it depends on this tick's inputs."""
        return self._declare(
            name,
            "out",
            width,
            unit,
            feedthrough,
            width is None if inherit_width is None else inherit_width,
            unit is None if inherit_unit is None else inherit_unit,
        )

    def _declare(
        self,
        name: str,
        direction: Literal["in", "out"],
        width: int | None,
        unit: str | None,
        feedthrough: bool,
        inherit_width: bool,
        inherit_unit: bool,
    ) -> Port:
        if not _NAME.match(name):
            raise DiagramError(f"block '{self.name}': invalid port name {name!r}")
        if name in self.in_ports or name in self.out_ports:
            raise DiagramError(f"block '{self.name}': port '{name}' declared twice")
        if width is not None and (not isinstance(width, (int, np.integer)) or width < 1):
            raise DiagramError(f"block '{self.name}': port '{name}' width must be >= 1")
        port = Port(
            self,
            name,
            direction,
            None if width is None else int(width),
            normalize_unit(unit),
            feedthrough,
            inherit_width,
            inherit_unit,
        )
        (self.in_ports if direction == "in" else self.out_ports)[name] = port
        return port

    def declare_parameter(self, name: str, value: Any) -> Any:
        """Record a constructor parameter, for display and run metadata.

        Parameters are fixed once a block is built; overrides (``--set``) and sweeps
        build the block anew with the new value.
        """
        self.parameters[name] = value
        return value

    def port(self, name: str) -> Port:
        """The input or output port ``name``; DiagramError naming the block otherwise."""
        port = self.in_ports.get(name) or self.out_ports.get(name)
        if port is None:
            valid = [*self.in_ports, *self.out_ports]
            raise DiagramError(
                f"block '{self.name}' has no port '{name}'{suggest(name, valid)}; "
                f"ports: {', '.join(valid) or 'none'}"
            )
        return port

    @property
    def feedthrough(self) -> bool:
        """Whether any output depends on the inputs of the same tick."""
        return any(p.feedthrough for p in self.out_ports.values())

    # ------------------------------------------------------------------ build-time hooks

    def resolve_widths(self) -> bool:
        """Set open port widths from known ones; return whether anything changed.

        The default is the element-wise rule: all ports with ``inherit_width`` share one
        width. Blocks with other rules (Mux, Demux) override this.
        """
        return _share(self, "width")

    def resolve_units(self) -> bool:
        """Like :meth:`resolve_widths`, for units (ports with ``inherit_unit``)."""
        return _share(self, "unit")

    def default_widths(self) -> bool:
        """Give open ports a fallback width when nothing else determines it (hook).

        Called only when propagation is stuck; e.g. a source whose parameters are all
        scalars defaults to width 1. Return whether anything changed.
        """
        return False

    def setup(self) -> None:
        """Validate parameters against the resolved widths and allocate state (hook)."""

    # ------------------------------------------------------------------ lifecycle

    def initialize(self, t0: float) -> None:
        """Set the state to its initial value (hook); called before every run."""

    def outputs(self, k: int, t: float) -> None:
        """Write every output ``port.value`` for tick ``k`` at time ``t`` (hook)."""

    def advance(self, k: int, t: float, h: float) -> None:
        """Advance the state from ``t`` to ``t + h`` with the inputs held (hook)."""

    def terminate(self) -> None:
        """Release resources (hook); called after every run, also after a failure."""

    def reset(self) -> None:
        """Return to the state after ``setup`` so the block can run again (hook).

        The master calls it before ``initialize`` on every run after the first (an FMU
        block resets its instance instead of instantiating a new one).
        """

    @property
    def has_state(self) -> bool:
        """Whether ``advance`` does anything; the master skips it otherwise."""
        return type(self).advance is not Block.advance

    def tick_functions(
        self,
    ) -> tuple[Callable[[int, float], None], Callable[[int, float, float], None] | None]:
        """``(outputs, advance or None)``: what the interpreted master calls every tick.

        The default is the bound lifecycle methods; KernelBlock returns closures that call
        its compiled kernels directly.
        """
        return self.outputs, (self.advance if self.has_state else None)

    def get_state(self) -> Any:
        """A copy of the state (for checkpoints); blocks with state override this."""
        raise NotImplementedError(f"block '{self.name}' ({type(self).__name__}) has no get_state")

    def set_state(self, state: Any) -> None:
        """Restore a state returned by :meth:`get_state`."""
        raise NotImplementedError(f"block '{self.name}' ({type(self).__name__}) has no set_state")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def _share(block: Block, attr: Literal["width", "unit"]) -> bool:
    flag = "inherit_width" if attr == "width" else "inherit_unit"
    group = [p for p in (*block.in_ports.values(), *block.out_ports.values()) if getattr(p, flag)]
    known = {getattr(p, attr) for p in group} - {None}
    if len(known) > 1:
        first = next(p for p in group if getattr(p, attr) is not None)
        other = next(p for p in group if getattr(p, attr) not in (None, getattr(first, attr)))
        what = "width" if attr == "width" else "unit"
        raise DiagramError(
            f"{what} mismatch in block '{block.name}': {first.path} is "
            f"{getattr(first, attr)!r} but {other.path} is {getattr(other, attr)!r}"
        )
    if not known:
        return False
    value = known.pop()
    changed = False
    for p in group:
        if getattr(p, attr) is None:
            setattr(p, attr, value)
            changed = True
    return changed


KernelFn = Callable[..., None]


class KernelBlock(Block):
    """A block whose arithmetic is a pair of numba kernels with plain-array arguments::

        output_kernel(t, P, x, src, ui, y)      # writes y (this block's outputs, concatenated)
        advance_kernel(t, h, P, x, src, ui)     # updates the state x in place

    ``P`` is the tuple of parameter arrays returned by :meth:`kernel_params`, ``x`` the
    float64 state vector, ``src`` the signal buffer the inputs are read from and ``ui`` the
    intp indices of this block's inputs (concatenated in declaration order) into ``src``:
    input channel ``j`` is ``src[ui[j]]``. Both kernels are module-level ``@njit``
    functions, so the master can call them from Python or fuse every block of a diagram
    into one compiled loop. The Python lifecycle methods below call the same kernels.
    """

    output_kernel: ClassVar[KernelFn]
    advance_kernel: ClassVar[KernelFn | None] = None

    def __init__(self, name: str, *, rate: int = 1):
        super().__init__(name, rate=rate)
        self._P: tuple[Any, ...] = ()
        self._x: Array = np.zeros(0)
        self._x0: Array = np.zeros(0)
        self._src: Array = np.zeros(0)
        self._ui: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._y: Array = np.zeros(0)
        self._out: KernelFn | None = None
        self._adv: KernelFn | None = None

    @property
    def has_state(self) -> bool:
        return self.advance_kernel is not None

    def kernel_params(self, h: float) -> tuple[Any, ...]:
        """The parameter tuple ``P`` of the kernels for the block step ``h = rate*dt``.

        Called once per run, after :meth:`setup` (e.g. to discretise over ``h``).
        """
        return ()

    def initial_state(self) -> Array:
        """The initial state vector ``x0`` (called after :meth:`setup`)."""
        return np.zeros(0)

    def kernels(self) -> tuple[KernelFn, KernelFn | None]:
        """``(output_kernel, advance_kernel)`` as plain functions.

        numba dispatchers are descriptors, so a kernel stored on the class would be bound
        to the instance by normal attribute access; read it without binding.
        """
        out = inspect.getattr_static(self, "output_kernel")
        adv = inspect.getattr_static(self, "advance_kernel")
        return out, adv

    def bind_kernel(self, src: Array, ui: NDArray[np.intp], y: Array, h: float) -> None:
        """Called by the master once per run: where inputs are read and outputs written."""
        self._out, self._adv = self.kernels()
        self._P = self.kernel_params(h)
        self._x0 = np.ascontiguousarray(self.initial_state(), dtype=np.float64)
        self._x = self._x0.copy()
        self._src, self._ui, self._y = src, ui, y

    def tick_functions(
        self,
    ) -> tuple[Callable[[int, float], None], Callable[[int, float, float], None] | None]:
        P, x, src, ui, y = self._P, self._x, self._src, self._ui, self._y
        out = entry_point(self._out, (0.0, P, x, src, ui, y))
        adv = None if self._adv is None else entry_point(self._adv, (0.0, 0.0, P, x, src, ui))

        def outputs(k: int, t: float) -> None:
            out(t, P, x, src, ui, y)

        def advance(k: int, t: float, h: float) -> None:
            adv(t, h, P, x, src, ui)

        return outputs, (None if adv is None else advance)

    def initialize(self, t0: float) -> None:
        self._x[:] = self._x0

    def outputs(self, k: int, t: float) -> None:
        self._out(t, self._P, self._x, self._src, self._ui, self._y)

    def advance(self, k: int, t: float, h: float) -> None:
        if self._adv is not None:
            self._adv(t, h, self._P, self._x, self._src, self._ui)

    def get_state(self) -> Array:
        return self._x.copy()

    def set_state(self, state: Any) -> None:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != self._x.shape:
            raise InputError(
                f"block '{self.name}': state has shape {self._x.shape}, got {state.shape}"
            )
        self._x[:] = state


def entry_point(kernel: Any, args: tuple[Any, ...]) -> Any:
    """The compiled entry point of ``kernel`` for the types of ``args``.

    Calling it skips numba's per-call type dispatch (about half the cost of a call from
    Python). The types are those of the very arrays bound for the run, so the entry point
    is the one dispatch would pick; anything unexpected falls back to the dispatcher.
    """
    try:
        import numba

        return kernel.compile(tuple(numba.typeof(a) for a in args))
    except Exception:
        return kernel
