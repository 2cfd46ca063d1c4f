"""Subsystems: a diagram used as a block of another diagram, flattened at build time.

``parent.add_subsystem("axis", inner, inputs={"ref": "err.u1"}, outputs={"y": "plant.y"})``
moves the blocks and connections of ``inner`` into ``parent``, each block renamed
``axis__<name>`` (a subsystem inside ``inner`` was already flattened there, so its blocks
become ``axis__sub__<name>``), and records the subsystem's exposed ports:

* an exposed **input** names one or more inner inputs (``"err.u1"`` or a list: one
  outside source feeds all of them); each must be unconnected inside;
* an exposed **output** names one inner output, or a channel range of it
  (``"plant.y[0:2]"``).

A connection of the parent that names a subsystem port (``"ref.y -> axis.ref"``,
``"axis.y[1] -> scope.u"``) is rewritten onto those inner ports as it is made (channel
ranges compose), so the parent's plan is one flat diagram: one global schedule, one
signal buffer, the same compiled loop as if the blocks had been written inline. A
subsystem therefore equals the same blocks inlined, in the same declaration order, bit
for bit in both engines. Each block remembers the subsystem it came from
(:func:`subsystem_of`): the compiled loop calls a subsystem's blocks through segments of
their own, cached by structure (:mod:`cosim.core.loopgen`). The inner diagram's run
settings are ignored (the parent's run them); the inner diagram is consumed (its blocks
now belong to the parent).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cosim.core.block import Port, suggest
from cosim.errors import DiagramError

#: a :class:`cosim.core.diagram.Diagram` (not imported: the diagram imports this module)
Diagram = Any
#: ``Endpoint.parse`` of cosim.core.diagram: ``"block.port[i:j]"`` -> its parts
Parse = Callable[[str], Any]

#: joins a subsystem's name and an inner block's name into the flat block name
SEPARATOR = "__"
#: the attribute naming, on a flattened block, the outermost subsystem it belongs to (the
#: compiled loop calls a subsystem's blocks through a segment of their own)
SUBSYSTEM = "_cosim_subsystem"


def subsystem_of(block: Any) -> str | None:
    """The name of the outermost subsystem ``block`` was flattened from (None: none)."""
    return getattr(block, SUBSYSTEM, None)


@dataclass(frozen=True)
class ExposedOutput:
    """An exposed output: inner output ``port``, channels ``[lo:hi)`` of it (None: all)."""

    port: Port
    lo: int | None = None
    hi: int | None = None


@dataclass(frozen=True)
class SubsystemPorts:
    """What a flattened subsystem left behind: its exposed ports, by name."""

    name: str
    inputs: Mapping[str, tuple[Port, ...]]
    outputs: Mapping[str, ExposedOutput]

    def port_names(self) -> list[str]:
        return [*self.inputs, *self.outputs]


def flat_name(subsystem: str, block: str) -> str:
    """The block name of inner block ``block`` of ``subsystem`` in the flat diagram."""
    return f"{subsystem}{SEPARATOR}{block}"


def flatten_into(
    parent: Diagram,
    name: str,
    inner: Diagram,
    inputs: Mapping[str, str | Sequence[str]],
    outputs: Mapping[str, str],
    parse: Parse,
) -> SubsystemPorts:
    """Move ``inner``'s blocks and connections into ``parent`` (see the module doc) and
    return the exposed ports; DiagramError naming the subsystem and the port otherwise."""
    where = f"subsystem '{name}'"
    if inner is parent:
        raise DiagramError(f"{where}: a diagram cannot contain itself")
    if not inner.blocks:
        raise DiagramError(f"{where}: its diagram has no blocks")
    connected = {id(c.dst) for c in inner.connections}
    exposed_in: dict[str, tuple[Port, ...]] = {}
    for port_name, targets in inputs.items():
        _check_port_name(where, port_name, exposed_in)
        refs = [targets] if isinstance(targets, str) else list(targets)
        if not refs or not all(isinstance(r, str) for r in refs):
            raise DiagramError(
                f"{where}: input '{port_name}' must name inner inputs ('block.port' or a list)"
            )
        ports: list[Port] = []
        for ref in refs:
            for port in _inner_inputs(
                inner, parse, f"{where}: input '{port_name}' -> '{ref}'", ref
            ):
                if id(port) in connected:
                    raise DiagramError(
                        f"{where}: input '{port_name}' -> '{ref}': that input is already "
                        "connected inside the subsystem"
                    )
                ports.append(port)
        exposed_in[port_name] = tuple(ports)
    exposed_out: dict[str, ExposedOutput] = {}
    for port_name, ref in outputs.items():
        _check_port_name(where, port_name, {**exposed_in, **exposed_out})
        what = f"{where}: output '{port_name}' -> '{ref}'"
        if not isinstance(ref, str):
            raise DiagramError(f"{where}: output '{port_name}' must name an inner output")
        exposed_out[port_name] = _inner_output(inner, parse, what, ref)
    for block in inner.blocks.values():
        new = flat_name(name, block.name)
        if new in parent.blocks or new in parent.subsystems:
            raise DiagramError(f"{where}: block '{new}' exists already")
    for block in list(inner.blocks.values()):
        block.name = flat_name(name, block.name)
        setattr(block, SUBSYSTEM, name)  # the outermost, once the parent is flattened too
        parent.blocks[block.name] = block
    parent.connections.extend(inner.connections)
    inner.blocks.clear()
    inner.connections.clear()
    inner.subsystems.clear()
    inner.invalidate()
    parent.invalidate()
    return SubsystemPorts(name, exposed_in, exposed_out)


def _inner_inputs(inner: Diagram, parse: Parse, what: str, ref: str) -> tuple[Port, ...]:
    """The inner input ports ``ref`` names (a subsystem's exposed input: all it feeds)."""
    end = _parse(parse, what, ref)
    if end.lo is not None:
        raise DiagramError(f"{what}: must name a whole inner input")
    sub = inner.subsystems.get(end.block)
    if sub is not None:
        if end.port not in sub.inputs:
            raise DiagramError(
                f"{what}: subsystem '{end.block}' has no input '{end.port}'"
                f"{suggest(end.port, sub.inputs)}; inputs: {', '.join(sub.inputs) or 'none'}"
            )
        return sub.inputs[end.port]
    port = _block_port(inner, what, end.block, end.port)
    if port.direction != "in":
        raise DiagramError(f"{what}: '{port.path}' is an output, not an input")
    return (port,)


def _inner_output(inner: Diagram, parse: Parse, what: str, ref: str) -> ExposedOutput:
    """The inner output (and channels) ``ref`` names."""
    end = _parse(parse, what, ref)
    if end.lo is not None and (end.hi is None or end.hi <= end.lo):
        raise DiagramError(f"{what}: empty channel range")
    sub = inner.subsystems.get(end.block)
    if sub is not None:
        if end.port not in sub.outputs:
            raise DiagramError(
                f"{what}: subsystem '{end.block}' has no output '{end.port}'"
                f"{suggest(end.port, sub.outputs)}; outputs: {', '.join(sub.outputs) or 'none'}"
            )
        port, lo, hi = compose(sub.outputs[end.port], end.lo, end.hi, what)
        return ExposedOutput(port, lo, hi)
    port = _block_port(inner, what, end.block, end.port)
    if port.direction != "out":
        raise DiagramError(f"{what}: '{port.path}' is an input, not an output")
    return ExposedOutput(port, end.lo, end.hi)


def _block_port(inner: Diagram, what: str, block: str, port: str) -> Port:
    b = inner.blocks.get(block)
    if b is None:
        known = [*inner.blocks, *inner.subsystems]
        raise DiagramError(f"{what}: unknown block '{block}'{suggest(block, known)}")
    try:
        return b.port(port)
    except DiagramError as exc:
        raise DiagramError(f"{what}: {exc}") from None


def _parse(parse: Parse, what: str, ref: str) -> Any:
    try:
        return parse(ref)
    except DiagramError as exc:
        raise DiagramError(f"{what}: {exc}") from None


def _check_port_name(where: str, name: str, taken: Mapping[str, object]) -> None:
    if not isinstance(name, str) or not name.isidentifier():
        raise DiagramError(f"{where}: invalid port name {name!r}: use letters, digits and '_'")
    if name in taken:
        raise DiagramError(f"{where}: port '{name}' exposed twice")


def compose(
    out: ExposedOutput, lo: int | None, hi: int | None, what: str
) -> tuple[Port, int | None, int | None]:
    """The inner port and channel range of ``subsystem.port[lo:hi]`` (``out`` exposed)."""
    if lo is None:
        return out.port, out.lo, out.hi
    if out.lo is None:
        return out.port, lo, hi
    assert hi is not None
    assert out.hi is not None
    if out.lo + hi > out.hi:
        raise DiagramError(
            f"{what}: channels [{lo}:{hi}] outside the exposed output ({out.hi - out.lo} channels)"
        )
    return out.port, out.lo + lo, out.lo + hi
