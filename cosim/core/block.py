"""Ports, output groups and the Block base class: a co-simulation unit with the FMI
Co-Simulation lifecycle.

A block **declares** its ports and parameters in its constructor; the diagram allocates
the signal storage and binds every port to it once per run. The lifecycle, called by the
diagram and the master (:mod:`cosim.core.master`), is::

    setup()                 at every build, after port widths and units are resolved:
                            validate parameters against widths (idempotent)
    open()                  once per diagram build, before the first run: acquire external
                            resources (instantiate an FMU, load a library)
    reset()                 before every run after the first: back to the state after open
    initialize(t0)          before every run: set the state to its initial value
    state_outputs(k, t)     y_k of the outputs without feedthrough: from the state alone
    outputs(k, t)           y_k = g(x_k, u_k) of the other outputs (all of them when the
                            block does not split its outputs)
    advance(k, t, h)        x_{k+r} = F(x_k, u_k) over [t, t + h], inputs held or
                            extrapolated with their slopes (h = rate*dt)
    terminate()             after every run, also after a failure
    close()                 once, when the diagram is closed (context manager, or at exit)

Ports are numpy views: an output port's ``value`` is its slice of the diagram's signal
buffer, an input port's ``value`` the slice of its source (zero copy); ``outputs`` writes
``port.value[...]`` in place and never rebinds it. An input's ``slope`` is the master's
estimate of its time derivative over the coming step (zero unless the block extrapolates,
see :attr:`Block.uses_input_derivatives`); an output declared with ``derivative=True``
has a ``dvalue`` view where the block writes its exact time derivative.

**Feedthrough is scheduled per output group.** An output declares whether it depends on
the inputs of the same tick (``feedthrough``) and on which (``depends``, default all
inputs: FMI's ModelStructure ``Outputs/Unknown dependencies``). A block that overrides
:meth:`Block.state_outputs` (a kernel block: sets ``state_output_kernel``) has two output
groups — its state-only outputs, computed before any of its inputs are known, and its
feedthrough outputs, computed after the inputs they depend on — so a loop through an
arm's state output ``q`` is no algebraic loop even though its ``qdd`` has feedthrough.
A block that does not split has one group, scheduled after the inputs its outputs depend
on. Blocks with finer groups (an FMU with per-output dependencies) override
:meth:`Block.output_groups` and :meth:`Block.group_function`.

Widths and units may be left open (``None``) at declaration and are then resolved from the
connections: ports declared with ``inherit_width=True`` (resp. ``inherit_unit=True``) form a
group that takes one common width (resp. unit) — the rule of element-wise blocks.

Blocks whose arithmetic is numba kernels derive from :class:`KernelBlock`; the compiled
engine fuses their kernels into one loop and calls any other block from it.
"""

from __future__ import annotations

import functools
import inspect
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosim.core.ports import port_tuple
from cosim.errors import DiagramError, InputError, did_you_mean

Array = NDArray[np.float64]
Index = NDArray[np.intp]
#: the parameter tuple of a kernel: a NamedTuple of arrays and numbers (and its workspace)
Params = Any
#: a named tuple of port views (``u.ref``, ``y.tau``), see :mod:`cosim.core.ports`
Ports = Any

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
EXTRAPOLATIONS = ("hold", "linear")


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

    ``width`` and ``unit`` are ``None`` until resolved at build time; ``value`` (and
    ``slope`` for inputs, ``dvalue`` for outputs declared with ``derivative=True``) are
    bound for every run (float64 views of length ``width``).
    """

    block: Block = field(repr=False)
    name: str
    direction: Literal["in", "out"]
    width: int | None = None
    unit: str | None = None
    feedthrough: bool = False  # outputs: depends on the block's inputs at the same tick
    depends: tuple[str, ...] | None = None  # feedthrough outputs: those inputs (None: all)
    derivative: bool = False  # outputs: the block writes the exact time derivative
    inherit_width: bool = False
    inherit_unit: bool = False
    value: Array = field(default_factory=lambda: np.zeros(0), repr=False)
    slope: Array = field(default_factory=lambda: np.zeros(0), repr=False)  # inputs
    dvalue: Array = field(default_factory=lambda: np.zeros(0), repr=False)  # derivative outputs
    declared: tuple[int | None, str | None] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.declared = (self.width, self.unit)

    @property
    def path(self) -> str:
        """``"block.port"``."""
        return f"{self.block.name}.{self.name}"

    def __str__(self) -> str:
        return self.path


class OutputGroup(NamedTuple):
    """Outputs a block computes in one call, and the inputs they need first.

    ``kind`` is ``"state"`` (no input needed: computed from the state alone),
    ``"feedthrough"`` (the rest, when the block splits), or ``"all"`` (every output of a
    block that does not split, or whose outputs are all of one kind — a splitting block
    then gets both its calls, state outputs first; a block without outputs has one such
    group, which needs all its inputs — a sink sees them at the tick).
    """

    index: int
    kind: str
    ports: tuple[Port, ...]
    depends: tuple[Port, ...]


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
    #: whether ``advance`` reads the input slopes (``port.slope`` / the kernels' ``du``):
    #: the master then estimates them when the block's extrapolation is ``"linear"``
    uses_input_derivatives: ClassVar[bool] = False
    #: one output group per distinct set of dependencies (an FMU's ModelStructure), each
    #: computed by :meth:`group_outputs`, instead of at most two groups
    groups_by_dependency: ClassVar[bool] = False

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
        #: ``"hold"`` / ``"linear"`` overrides the run's ``extrapolation`` for this block
        self.extrapolation: str | None = None
        # the lifecycle's invariants, kept by the methods below (ensure_open, ensure_closed,
        # prepare_run, enter_context), never set from outside
        self._has_run = False  # a block that ran is reset before it runs again
        self._opened = False  # open() was called, close() is due
        self._context: Any = None  # weak reference to the run context it computes in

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
            inherit_width=width is None if inherit_width is None else inherit_width,
            inherit_unit=unit is None if inherit_unit is None else inherit_unit,
        )

    def declare_output(
        self,
        name: str,
        width: int | None = None,
        unit: str | None = None,
        *,
        feedthrough: bool = False,
        depends: Sequence[str] | None = None,
        derivative: bool = False,
        inherit_width: bool | None = None,
        inherit_unit: bool | None = None,
    ) -> Port:
        """Declare an output port.

        ``feedthrough``: it depends on inputs of the same tick — the inputs named in
        ``depends`` (default: all of the block's inputs). ``derivative``: the block writes
        its exact time derivative to ``port.dvalue`` (the kernels' ``dy``), which the
        master passes to consumers that extrapolate their inputs.
        """
        if depends is not None:
            if not feedthrough:
                raise DiagramError(
                    f"block '{self.name}': output '{name}' lists dependencies but has no "
                    "feedthrough"
                )
            depends = tuple(depends)
        return self._declare(
            name,
            "out",
            width,
            unit,
            feedthrough=feedthrough,
            depends=depends,
            derivative=derivative,
            inherit_width=width is None if inherit_width is None else inherit_width,
            inherit_unit=unit is None if inherit_unit is None else inherit_unit,
        )

    def _declare(
        self,
        name: str,
        direction: Literal["in", "out"],
        width: int | None,
        unit: str | None,
        **flags: Any,
    ) -> Port:
        if not _NAME.match(name):
            raise DiagramError(f"block '{self.name}': invalid port name {name!r}")
        if name in self.in_ports or name in self.out_ports:
            raise DiagramError(f"block '{self.name}': port '{name}' declared twice")
        if width is not None and (not isinstance(width, (int, np.integer)) or width < 1):
            raise DiagramError(f"block '{self.name}': port '{name}' width must be >= 1")
        port = Port(
            self, name, direction, None if width is None else int(width), normalize_unit(unit)
        )
        for key, value in flags.items():
            setattr(port, key, value)
        (self.in_ports if direction == "in" else self.out_ports)[name] = port
        return port

    def release_inputs(self, names: Sequence[str]) -> Sequence[str]:
        """Hook of the diagram's build for the inputs ``names`` that no connection feeds:
        the ones this block can run without (it removes those ports and keeps a value of
        its own for them, e.g. an FMU input's start value). The default: none, so an
        unconnected input is an error."""
        return ()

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

    # ------------------------------------------------------------------ output groups

    @property
    def splits_outputs(self) -> bool:
        """Whether the block computes its state-only outputs in a call of their own."""
        return type(self).state_outputs is not Block.state_outputs

    def dependencies(self, port: Port) -> tuple[Port, ...]:
        """The input ports output ``port`` depends on at the same tick (none without
        feedthrough); an unknown name in ``depends`` is a DiagramError."""
        if not port.feedthrough:
            return ()
        if port.depends is None:
            return tuple(self.in_ports.values())
        out = []
        for name in port.depends:
            p = self.in_ports.get(name)
            if p is None:
                raise DiagramError(
                    f"block '{self.name}': output '{port.name}' depends on '{name}', which is "
                    f"not an input{suggest(name, self.in_ports)}; inputs: "
                    f"{', '.join(self.in_ports) or 'none'}"
                )
            out.append(p)
        return tuple(out)

    def output_groups(self) -> list[OutputGroup]:
        """The output groups in the order the block computes them (see the module doc)."""
        outs = list(self.out_ports.values())
        if not outs:
            return [OutputGroup(0, "all", (), tuple(self.in_ports.values()))]
        state = [p for p in outs if not p.feedthrough]
        ft = [p for p in outs if p.feedthrough]

        def needs(ports: list[Port]) -> tuple[Port, ...]:
            wanted = {id(d) for p in ports for d in self.dependencies(p)}
            return tuple(p for p in self.in_ports.values() if id(p) in wanted)

        if self.groups_by_dependency:
            groups = [OutputGroup(0, "state", tuple(state), ())] if state else []
            by_deps: dict[tuple[int, ...], list[Port]] = {}
            for p in ft:
                by_deps.setdefault(tuple(id(d) for d in needs([p])), []).append(p)
            for ports in by_deps.values():
                groups.append(OutputGroup(len(groups), "dependency", tuple(ports), needs(ports)))
            return groups
        if self.splits_outputs and state and ft:
            return [
                OutputGroup(0, "state", tuple(state), ()),
                OutputGroup(1, "feedthrough", tuple(ft), needs(ft)),
            ]
        return [OutputGroup(0, "all", tuple(outs), needs(ft))]

    def group_function(self, group: OutputGroup) -> Callable[[int, float], None]:
        """What the master calls every tick to compute ``group``'s outputs."""
        if self.groups_by_dependency:
            return functools.partial(self.group_outputs, group)
        if group.kind == "all" and self.splits_outputs:  # one kind of outputs: both calls
            return self._state_outputs_then_outputs
        return self.state_outputs if group.kind == "state" else self.outputs

    def _state_outputs_then_outputs(self, k: int, t: float) -> None:
        self.state_outputs(k, t)
        self.outputs(k, t)

    def group_outputs(self, group: OutputGroup, k: int, t: float) -> None:
        """Write the outputs of ``group`` (hook of blocks with ``groups_by_dependency``;
        the default computes every output)."""
        self.outputs(k, t)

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
        """Validate parameters against the resolved widths (hook; idempotent: it runs at
        every build)."""

    def check_run(self, dt: float) -> list[str]:
        """Check the block against the run's base step ``dt`` (hook), before the run.

        Raise InputError for what cannot run (a table whose times are not on the grid);
        return warnings for what can but may not do what the user wants (a stiff mode
        that the step does not resolve). Names the block.
        """
        return []

    # ------------------------------------------------------------------ lifecycle invariants

    @property
    def is_open(self) -> bool:
        """Whether :meth:`open` ran and :meth:`close` is due."""
        return self._opened

    def ensure_open(self) -> bool:
        """Call :meth:`open` unless the block is open; returns whether it was called."""
        if self._opened:
            return False
        self.open()
        self._opened = True
        return True

    def ensure_closed(self) -> None:
        """Call :meth:`close` once if the block is open (it counts as closed even when
        ``close`` raises: it is not called twice)."""
        if self._opened:
            self._opened = False
            self.close()

    def prepare_run(self) -> None:
        """Before a run's :meth:`initialize`: :meth:`reset` when the block ran before."""
        if self._has_run:
            self.reset()
        self._has_run = True

    @property
    def state_outside_context(self) -> bool:
        """Whether the block keeps run state where a run's context cannot hold it (its
        own attributes: a Python block with ``advance``); such a block's state moves
        between the contexts of live runs through :meth:`get_state` / :meth:`set_state`
        (:mod:`cosim.core.context`)."""
        return self.has_state

    @property
    def bound_context(self) -> Any:
        """Weak reference to the run context the block computes in now (None: none)."""
        return self._context

    def enter_context(self, context: Any) -> None:
        """Compute in ``context`` from now on (called by the context's activation).

        A block that keeps its state outside the context leaves it with the context it
        computed in until now (if that run is alive), and takes ``context``'s back.
        """
        current = None if self._context is None else self._context()
        if current is context:
            return
        if self.state_outside_context and current is not None and current.holds(self):
            try:
                current.saved[self] = self.context_state()
            except NotImplementedError as exc:
                current.lost[self] = str(exc)
        self._context = context.ref
        if self in context.saved:
            self.set_context_state(context.saved.pop(self))

    def context_state(self) -> Any:
        """What a run's context keeps of the block while another run computes with it
        (:meth:`enter_context`): :meth:`get_state`, and whatever else of its lifecycle a
        block keeps in attributes (an FMU block: which instances are initialised)."""
        return self.get_state()

    def set_context_state(self, state: Any) -> None:
        """Take back what :meth:`context_state` returned."""
        self.set_state(state)

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        """Acquire external resources (hook): once per diagram build, before the first run."""

    def close(self) -> None:
        """Release what :meth:`open` acquired (hook): once, when the diagram is closed."""

    def initialize(self, t0: float) -> None:
        """Set the state to its initial value (hook); called before every run."""

    def state_outputs(self, k: int, t: float) -> None:
        """Write the outputs without feedthrough from the state alone (hook).

        Override it to split the outputs into two groups (see the module docstring);
        ``outputs`` then needs to write only the feedthrough outputs.
        """

    def outputs(self, k: int, t: float) -> None:
        """Write the outputs of tick ``k`` at time ``t`` (hook)."""

    def advance(self, k: int, t: float, h: float) -> None:
        """Advance the state from ``t`` to ``t + h`` with the inputs held (hook)."""

    def terminate(self) -> None:
        """End a run (hook); called after every run, also after a failure."""

    def reset(self) -> None:
        """Return to the state after ``open`` so the block can run again (hook).

        The master calls it before ``initialize`` on every run after the first (an FMU
        block resets its instance instead of instantiating a new one).
        """

    @property
    def has_state(self) -> bool:
        """Whether ``advance`` does anything; the master skips it otherwise."""
        return type(self).advance is not Block.advance

    def get_state(self) -> Any:
        """A copy of the state (for checkpoints); blocks with state override this."""
        raise NotImplementedError(
            f"block '{self.name}' ({type(self).__name__}) has no get_state: a run with it "
            "cannot be checkpointed"
        )

    def set_state(self, state: Any) -> None:
        """Restore a state returned by :meth:`get_state`."""
        raise NotImplementedError(
            f"block '{self.name}' ({type(self).__name__}) has no set_state: a run with it "
            "cannot be restored"
        )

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


class StopRequest(Exception):  # noqa: N818 - a request, not an error
    """Raised by a Python block's ``outputs`` / ``advance`` to end the run normally at this
    tick (the twin of a kernel's :meth:`KernelBlock.stop_request`: a unit that reached
    the end of its own simulation, an isolated FMU asking to terminate); the message is
    the reason the run's ``metadata["stopped"]`` records."""


class BlockFailure(RuntimeError):  # noqa: N818 - the block's account, read as words
    """A block's own complete account of how it failed, read after its name: the master
    reports ``block 'f' <message> at tick k (t = …)`` rather than ``block 'f' raised
    <type> in <phase>: <message>`` (an isolated FMU's process that crashed: ``(FMU,
    isolated) crashed with SIGSEGV in fmi2DoStep``, as a supervised run says of an FMU in
    process)."""


KernelFn = Callable[..., None]


class NoParams(NamedTuple):
    """The parameter tuple of a kernel block without parameters."""


class KernelArguments(NamedTuple):
    """A kernel block's run arguments in one run context (:mod:`cosim.core.context`), its
    ``x0`` kept for initialize."""

    P: Any
    x: Array
    x0: Array
    u: Any
    du: Any
    y: Any
    dy: Any


class KernelBlock(Block):
    """A block whose arithmetic is numba kernels with named arguments::

        output_kernel(t, P, x, u, y, dy)          # writes y (all outputs, or the feedthrough
                                                  # ones when state_output_kernel is set)
        state_output_kernel(t, P, x, u, y, dy)    # optional: the state-only outputs
        advance_kernel(t, h, P, x, u, du)         # updates the state x in place

    ``P`` is the NamedTuple returned by :meth:`kernel_params` (parameters by name, and
    any scratch arrays: it is built once per run, so a kernel never allocates), ``x`` the
    float64 state vector (all of the block's state: it is what checkpoints save), ``u``
    and ``y`` named tuples of the input and output views (``u.ref[i]``, ``y.tau[i]``;
    variadic ports such as ``u1..um`` can also be indexed, ``u[j][i]``), ``du`` the input
    slopes (zero unless the block extrapolates, see ``uses_input_derivatives``) and ``dy``
    the derivative views of the outputs declared with ``derivative=True`` (fields only
    for those). Kernels are module-level ``@njit(cache=True)`` functions, so the master can
    call them from Python or fuse every block of a diagram into one compiled loop; the
    Python lifecycle methods call the same kernels.
    """

    output_kernel: ClassVar[KernelFn]
    state_output_kernel: ClassVar[KernelFn | None] = None
    advance_kernel: ClassVar[KernelFn | None] = None
    #: with ``groups_by_dependency``: ``group_output_kernel(t, P, x, u, y, dy, g)`` writes
    #: the outputs of output group ``g`` (its index in :meth:`output_groups`)
    group_output_kernel: ClassVar[KernelFn | None] = None
    #: the kernels can fail: ``P.status`` is an int64 array whose element 0 a kernel sets
    #: non-zero when it fails; the engines check it after every call and stop the run with
    #: the message of :meth:`failure_message` (kernels cannot raise with details)
    reports_failures: ClassVar[bool] = False
    #: whether members of a batch (:mod:`cosim.core.batch`) may stack the block's ``P``
    #: and ``x``: not a block whose state lives outside them (an FMU instance)
    batchable: ClassVar[bool] = True
    #: whether the kernels read ``u``, ``du``, ``y`` and ``dy``. A block whose kernels
    #: reach its ports otherwise (an FMU: the views' addresses are in its ``P``) sets it
    #: False and gets the empty port tuple for all four: the types of its arguments, and
    #: so the compiled versions of its kernels, their wrappers and the loops' calls of
    #: them, no longer change with the names of its ports
    reads_ports: ClassVar[bool] = True

    def __init__(self, name: str, *, rate: int = 1):
        super().__init__(name, rate=rate)
        self._P: Any = NoParams()
        self._x: Array = np.zeros(0)
        self._x0: Array = np.zeros(0)
        self._u: Ports = ()
        self._du: Ports = ()
        self._y: Ports = ()
        self._dy: Ports = ()
        #: set by the master for the run: whether the block's inputs carry slopes
        self.extrapolating = False

    @property
    def has_state(self) -> bool:
        return self.kernels()[2] is not None

    @property
    def splits_outputs(self) -> bool:
        return self.kernels()[1] is not None

    def kernel_params(self, h: float) -> Any:
        """The NamedTuple ``P`` of the kernels for the block step ``h = rate*dt``.

        Called once per run, after :meth:`setup` and after the master has set
        :attr:`extrapolating` (e.g. to discretise over ``h``, to allocate scratch).
        """
        return NoParams()

    def initial_state(self) -> Array:
        """The initial state vector ``x0`` (called after :meth:`setup`)."""
        return np.zeros(0)

    def kernels(self) -> tuple[KernelFn, KernelFn | None, KernelFn | None]:
        """``(output_kernel, state_output_kernel, advance_kernel)`` as plain functions.

        numba dispatchers are descriptors, so a kernel stored on the class would be bound
        to the instance by normal attribute access; read it without binding.
        """
        return (
            inspect.getattr_static(self, "output_kernel"),
            inspect.getattr_static(self, "state_output_kernel"),
            inspect.getattr_static(self, "advance_kernel"),
        )

    def group_kernel(self) -> KernelFn | None:
        """``group_output_kernel`` as a plain function (None when the block has none)."""
        return inspect.getattr_static(self, "group_output_kernel")  # type: ignore[no-any-return]

    def stop_request(self) -> str | None:
        """When a kernel set ``P.status[0]`` to ask that the run end normally there (a
        unit that reached the end of its own simulation): what to report; the master
        then ends the run at that tick and keeps its results complete. None (the
        default): the kernel failed."""
        return None

    def failure_message(self) -> str:
        """What failed, when a kernel set ``P.status[0]`` (hook of blocks that
        ``reports_failures``; the master prefixes the block, phase, tick and time)."""
        return f"its kernel reported failure {int(self._P.status[0])}"

    def _check_failure(self) -> None:
        if self.reports_failures and self._P.status[0] != 0:
            raise RuntimeError(self.failure_message())

    def port_tuples(self) -> tuple[type, type, type]:
        """The named-tuple classes of ``u`` (and ``du``), ``y`` and ``dy`` (all the empty
        one for a block that does not :attr:`reads_ports`)."""
        if not self.reads_ports:
            empty = port_tuple(())
            return empty, empty, empty
        derivs = tuple(n for n, p in self.out_ports.items() if p.derivative)
        return (
            port_tuple(tuple(self.in_ports)),
            port_tuple(tuple(self.out_ports)),
            port_tuple(derivs),
        )

    @property
    def state_outside_context(self) -> bool:
        # the state is x, held by the context; unless it lives in an external instance
        return self.has_state and not self.batchable

    def kernel_ports(self) -> tuple[tuple[Port, ...], tuple[Port, ...]]:
        """The input and output ports whose views the port tuples hold, in their order
        (none for a block that does not :attr:`reads_ports`)."""
        if not self.reads_ports:
            return (), ()
        return tuple(self.in_ports.values()), tuple(self.out_ports.values())

    def make_kernel_arguments(self, h: float) -> Any:
        """A run context's arguments, built once per run after the ports are bound to the
        context's views: ``P`` (:meth:`kernel_params`), ``x`` and ``x0``
        (:meth:`initial_state`) and the port tuples of the views
        (a :class:`KernelArguments`)."""
        In, Out, Der = self.port_tuples()
        ins, outs = self.kernel_ports()
        u = In(*(p.value for p in ins))
        du = In(*(p.slope for p in ins))
        y = Out(*(p.value for p in outs))
        dy = Der(*(p.dvalue for p in outs if p.derivative))
        # the Python lifecycle methods of kernel_params/initial_state read the tuples
        self._u, self._du, self._y, self._dy = u, du, y, dy
        P = self.kernel_params(h)
        x0 = np.ascontiguousarray(self.initial_state(), dtype=np.float64)
        return KernelArguments(P, x0.copy(), x0, u, du, y, dy)

    def current_kernel_arguments(self) -> Any:
        """The arguments the block computes with now (a ``KernelArguments``)."""
        return KernelArguments(self._P, self._x, self._x0, self._u, self._du, self._y, self._dy)

    def use_kernel_arguments(self, args: Any) -> None:
        """Compute with the arguments of a run context (its activation calls this)."""
        self._P, self._x, self._x0, self._u, self._du, self._y, self._dy = args

    def bind_kernel(self, h: float) -> None:
        """Build and use arguments from the ports' current views (a block on its own)."""
        self.use_kernel_arguments(self.make_kernel_arguments(h))

    def kernel_arguments(self) -> tuple[Any, Any, Any, Any, Any, Any]:
        """``(P, x, u, du, y, dy)`` of the context the block computes in."""
        return self._P, self._x, self._u, self._du, self._y, self._dy

    def initialize(self, t0: float) -> None:
        self._x[:] = self._x0

    # the Python lifecycle methods (for a block used on its own); the engines call the
    # kernels directly

    def state_outputs(self, k: int, t: float) -> None:
        kernel = self.kernels()[1]
        if kernel is not None:
            kernel(t, self._P, self._x, self._u, self._y, self._dy)
            self._check_failure()

    def outputs(self, k: int, t: float) -> None:
        self.kernels()[0](t, self._P, self._x, self._u, self._y, self._dy)
        self._check_failure()

    def group_outputs(self, group: OutputGroup, k: int, t: float) -> None:
        kernel = self.group_kernel()
        if kernel is None:
            self.outputs(k, t)
            return
        kernel(t, self._P, self._x, self._u, self._y, self._dy, np.int64(group.index))
        self._check_failure()

    def advance(self, k: int, t: float, h: float) -> None:
        kernel = self.kernels()[2]
        if kernel is not None:
            kernel(t, h, self._P, self._x, self._u, self._du)
            self._check_failure()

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
    from cosim.core.cache import repairing

    try:
        import numba

        signature = tuple(numba.typeof(a) for a in args)
        fn = getattr(kernel, "py_func", kernel)
        name = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', 'kernel')}"
        return repairing(lambda: kernel.compile(signature), f"the kernel {name}")
    except Exception:
        return kernel
