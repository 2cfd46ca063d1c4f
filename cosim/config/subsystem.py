"""The ``Subsystem`` block type of diagram files: another diagram file used as a block.

::

    [blocks.axis]
    type = "Subsystem"
    diagram = "servo_axis.toml"             # relative to this file (.toml, .ssd or .ssp)
    inputs = { ref = "pid.ref" }            # exposed input -> inner input (or a list of them)
    outputs = { theta = "servo.theta", y01 = "mux.y[0:2]" }  # exposed output -> inner output
    set = { "pid.kp" = 80.0 }               # optional: overrides of inner parameters

The parent's connections use the exposed ports (``"ref.y -> axis.ref"``); the inner
blocks run as ``axis__pid``, ``axis__servo``, ... (their results, records and ``--set``
keys: ``--set axis.pid.kp=80`` overrides an inner parameter, the same as ``set``).
The inner file's ``[simulation]`` table is ignored: the parent's settings run. The
subsystem is flattened into the parent when it is built (:mod:`cosim.core.subsystem`),
so a run equals the same blocks written inline, bit for bit.
"""

from __future__ import annotations

import contextvars
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.errors import ConfigError, DiagramError

if TYPE_CHECKING:
    from cosim.core.diagram import Diagram

# the loader's BlockSpec and DiagramSpec (not imported: the loader imports this module)
BlockSpec = Any
DiagramSpec = Any

#: the ``type`` of a subsystem in a diagram file
SUBSYSTEM = "Subsystem"
_KEYS = ("diagram", "inputs", "outputs", "set")
_HELP = (
    'a Subsystem has keys diagram = "file.toml", inputs = {port = "block.port"}, '
    'outputs = {port = "block.port"} and optionally set = {"block.param" = value}'
)
#: the diagram files being loaded, outermost first (a file that contains itself is refused)
_loading: contextvars.ContextVar[tuple[str, ...]] = contextvars.ContextVar(
    "cosim_subsystem_files", default=()
)


def unknown_type(name: object, reason: str) -> str:
    """The loader's message for an unknown block type, which also names ``Subsystem``."""
    import difflib

    if isinstance(name, str) and difflib.get_close_matches(name.lower(), ["subsystem"], n=1):
        return f"unknown block type '{name}' (did you mean '{SUBSYSTEM}'?)"
    head, sep, tail = reason.partition("; valid types: ")
    if sep:  # no close match: the list names Subsystem too (the way to register stays last)
        types, semi, rest = tail.partition("; ")
        return f"{head}{sep}{types}, or {SUBSYSTEM} (another diagram file as a block){semi}{rest}"
    return reason


def check_spec(spec: BlockSpec, fname: str | None) -> None:
    """Check the keys of a ``type = "Subsystem"`` table (the inner file is read later)."""
    key = f"blocks.{spec.name}"
    from cosim.core.block import suggest

    for p in spec.params:
        if p not in _KEYS:
            raise ConfigError(
                f"unknown key{suggest(p, _KEYS)}; {_HELP}", file=fname, key=f"{key}.{p}"
            )
    path = spec.params.get("diagram")
    if _inline(path):  # a nested SSP system: its spec, read with the parent's
        pass
    elif not isinstance(path, str) or not path:
        raise ConfigError(f"missing or not a file name; {_HELP}", file=fname, key=f"{key}.diagram")
    for table in ("inputs", "outputs", "set"):
        value = spec.params.get(table, {})
        if not isinstance(value, dict):
            raise ConfigError(f"must be a table; {_HELP}", file=fname, key=f"{key}.{table}")
    for port, ref in spec.params.get("inputs", {}).items():
        refs = [ref] if isinstance(ref, str) else ref
        if not isinstance(refs, list) or not refs or not all(isinstance(r, str) for r in refs):
            raise ConfigError(
                "must be an inner input 'block.port' or a list of them",
                file=fname,
                key=f"{key}.inputs.{port}",
            )
    for port, ref in spec.params.get("outputs", {}).items():
        if not isinstance(ref, str):
            raise ConfigError(
                "must be an inner output 'block.port' (or 'block.port[i:j]')",
                file=fname,
                key=f"{key}.outputs.{port}",
            )
    for name in spec.params.get("set", {}):
        if "." not in name or name.startswith("simulation."):
            raise ConfigError(
                "must be an inner 'block.parameter' (the parent's settings run the subsystem)",
                file=fname,
                key=f"{key}.set.{name}",
            )


def override(spec: BlockSpec, param: str, value: Any, fname: str | None) -> BlockSpec:
    """``--set sub.inner.param=value`` (``param`` = ``"inner.param"``) into the subsystem's
    ``set`` table; ``--set sub.diagram=...`` (no dot) replaces that key."""
    if "." in param:
        params = {**spec.params, "set": {**spec.params.get("set", {}), param: value}}
    else:
        params = {**spec.params, param: value}
    out = replace(spec, params=params)
    check_spec(out, fname)
    return out


def _inline(value: Any) -> bool:
    """Whether ``diagram`` holds a spec (a nested SSP system) rather than a file name."""
    return not isinstance(value, str) and hasattr(value, "blocks")


def add_to(
    diagram: Diagram,
    spec: BlockSpec,
    parent: DiagramSpec,
    *,
    load_file: Callable[[Path, Mapping[str, Any]], Diagram],
    load_spec: Callable[[DiagramSpec, Mapping[str, Any]], Diagram],
) -> None:
    """Load the subsystem's diagram file (or build its inline spec: a nested SSP system)
    with the loader's ``load_file`` / ``load_spec`` and flatten it into ``diagram``."""
    key = f"blocks.{spec.name}"
    overrides = dict(spec.params.get("set", {}))
    if _inline(spec.params["diagram"]):
        _flatten(diagram, spec, parent, load_spec(spec.params["diagram"], overrides))
        return
    raw = Path(str(spec.params["diagram"])).expanduser()
    path = raw if raw.is_absolute() else parent.base_dir / raw
    resolved = str(path.resolve())
    chain = _loading.get()
    if resolved in chain or (parent.file and resolved == str(Path(parent.file).resolve())):
        raise ConfigError(
            f"subsystem '{spec.name}' contains itself (through {path.name})",
            file=parent.file,
            key=f"{key}.diagram",
        )
    if not path.exists():
        raise ConfigError(f"no such diagram file: {path}", file=parent.file, key=f"{key}.diagram")
    outer = (str(Path(parent.file).resolve()),) if parent.file else ()
    token = _loading.set(chain + outer + (resolved,))
    try:
        inner = load_file(path, overrides)
    finally:
        _loading.reset(token)
    _flatten(diagram, spec, parent, inner)


def _flatten(diagram: Diagram, spec: BlockSpec, parent: DiagramSpec, inner: Diagram) -> None:
    key = f"blocks.{spec.name}"
    inputs: Mapping[str, Any] = spec.params.get("inputs", {})
    outputs: Mapping[str, str] = spec.params.get("outputs", {})
    try:
        diagram.add_subsystem(spec.name, inner, inputs, outputs)
    except DiagramError as exc:
        message = str(exc)
        if diagram.file and message.startswith(f"{diagram.file}: "):
            message = message[len(diagram.file) + 2 :]
        raise ConfigError(message, file=parent.file, key=key) from None
