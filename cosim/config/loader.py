"""TOML diagram files -> a validated, pure-data :class:`DiagramSpec` -> a :class:`Diagram`.

File layout (docs/design.md, "Diagram files")::

    name = "servo"                     # optional; default: the file's stem
    description = "..."                # optional, free text
    connections = ["ref.y -> err.u1", "plant.y[0] -> err.u2", ...]

    [simulation]                       # every key optional here (simulate() arguments win)
    t_end = 4.0                        # s
    dt = 0.001                         # base step, s
    t0 = 0.0
    scheme = "gauss-seidel"            # or "jacobi"
    record = ["plant.y", "ctl.u"]      # default: every output
    decimation = 1                     # record every n-th tick
    extrapolation = "hold"             # or "linear": inputs continued with their slopes
    algebraic_loops = "error"          # or "solve": Newton on the loop's cut inputs
    loop_tolerance = 1e-12             # |r_i| <= tol (1 + |v_i|)
    loop_max_iterations = 50           # per tick
    growth_limit = 1e12                # a signal above it is reported (unstable?)
    memory_limit = 4e9                 # bytes a recording may take (default: half the free memory)
    unit_timeout = 5.0                 # s one FMU call of a supervised run may take (default: none)

    [blocks.NAME]
    type = "Gain"                      # a registered type (cosim.blocks.registry)
    rate = 1                           # optional: run every `rate` base ticks
    k = 2.0                            # the block type's parameters

The wiring comes first in the file: in TOML a bare key after a ``[table]`` header belongs
to that table. Files hold values only; nothing in them is evaluated. Parameters that are
paths (a block type's ``PATH_PARAMETERS``) are relative to the diagram file; a bare name
(``model = "ur5e_motors"``) names a shipped file (:func:`resolve_path`).

Overrides ``{"block.param": value}`` (``--set block.param=value`` on the command line,
``simulation.dt`` for the settings) replace file values before the blocks are built;
on the command line a value is read as a TOML value (``2``, ``[1, 2]``, ``"text"``),
a bare word being taken as a string.

Every error is a :class:`~cosim.errors.ConfigError` (or DiagramError for wiring) naming
the file and the key: ``servo.toml: blocks.pid.kpp: unknown parameter (did you mean
'kp'?)``.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cosim.blocks.registry import (
    REQUIRED,
    block_type,
    load_plugin,
    parameters_of_type,
    plugin_modules,
)
from cosim.config import subsystem
from cosim.core.block import EXTRAPOLATIONS, Block, suggest
from cosim.core.diagram import LOOP_MODES, SCHEMES, Diagram, Settings
from cosim.errors import ConfigError, DiagramError

_TOP_KEYS = ("name", "description", "connections", "simulation", "blocks")
_SIM_KEYS = (
    "t_end",
    "dt",
    "t0",
    "scheme",
    "record",
    "decimation",
    "extrapolation",
    "algebraic_loops",
    "loop_tolerance",
    "loop_max_iterations",
    "growth_limit",
    "memory_limit",
    "unit_timeout",
)


@dataclass(frozen=True)
class BlockSpec:
    """One ``[blocks.NAME]`` table."""

    name: str
    type: str
    params: Mapping[str, Any] = field(default_factory=dict)  # rate included when given


@dataclass(frozen=True)
class DiagramSpec:
    """A parsed diagram file: pure data, every key checked, nothing built."""

    name: str
    file: str | None
    text: str | None
    base_dir: Path
    settings: Settings
    blocks: tuple[BlockSpec, ...]
    connections: tuple[str, ...]
    overrides: Mapping[str, Any] = field(default_factory=dict)  # applied on top of the file
    plugins: tuple[str, ...] = ()  # the --plugin modules its block types come from


_suggest = suggest


# --------------------------------------------------------------------------- parsing


def parse_diagram(
    text: str, *, file: str | Path | None = None, base_dir: str | Path | None = None
) -> DiagramSpec:
    """Parse and check the text of a diagram file (nothing is built)."""
    fname = None if file is None else str(file)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"malformed TOML: {exc}", file=fname) from None
    except RecursionError:  # tomllib recurses once per level of nested arrays and tables
        raise ConfigError(
            "malformed TOML: arrays or tables nested too deeply", file=fname
        ) from None
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(f"unknown key{_suggest(key, _TOP_KEYS)}", file=fname, key=key)

    name = data.get("name", Path(fname).stem if fname else "diagram")
    if not isinstance(name, str):
        raise ConfigError("must be a string", file=fname, key="name")
    if not isinstance(data.get("description", ""), str):
        raise ConfigError("must be a string", file=fname, key="description")

    conns = data.get("connections", [])
    if not isinstance(conns, list):
        raise ConfigError(
            "must be a list of 'block.port -> block.port' strings", file=fname, key="connections"
        )
    for i, c in enumerate(conns):
        if not isinstance(c, str):
            raise ConfigError(
                f"must be a string 'block.port -> block.port', got {c!r}",
                file=fname,
                key=f"connections[{i}]",
            )

    settings = _settings(data.get("simulation", {}), fname)

    blocks_tab = data.get("blocks", {})
    if not isinstance(blocks_tab, dict):
        raise ConfigError("must be a table of [blocks.NAME] tables", file=fname, key="blocks")
    if not blocks_tab:
        raise ConfigError("no blocks: add [blocks.NAME] tables", file=fname, key="blocks")
    blocks = []
    for bname, tab in blocks_tab.items():
        if not isinstance(tab, dict):
            raise ConfigError("must be a table", file=fname, key=f"blocks.{bname}")
        if "type" not in tab:
            raise ConfigError("missing key", file=fname, key=f"blocks.{bname}.type")
        btype = tab["type"]
        if not isinstance(btype, str):
            raise ConfigError("must be a string", file=fname, key=f"blocks.{bname}.type")
        params = {k: v for k, v in tab.items() if k != "type"}
        blocks.append(BlockSpec(bname, btype, params))
        _check_block(blocks[-1], fname)

    base = Path(base_dir) if base_dir is not None else (Path(fname).parent if fname else Path.cwd())
    plugins = plugin_modules(b.type for b in blocks)  # so a sweep's workers load them too
    return DiagramSpec(
        name, fname, text, base, settings, tuple(blocks), tuple(conns), plugins=plugins
    )


def _settings(tab: Any, fname: str | None) -> Settings:
    if not isinstance(tab, dict):
        raise ConfigError("must be a table", file=fname, key="simulation")
    for key in tab:
        if key not in _SIM_KEYS:
            raise ConfigError(
                f"unknown key{_suggest(key, _SIM_KEYS)}", file=fname, key=f"simulation.{key}"
            )
    s = Settings()
    for key in ("t_end", "dt", "t0"):
        if key in tab:
            v = tab[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(
                    f"must be a finite number, got {v!r}", file=fname, key=f"simulation.{key}"
                )
            setattr(s, key, float(v))
    if s.dt is not None and s.dt <= 0:
        raise ConfigError(f"must be > 0, got {s.dt!r}", file=fname, key="simulation.dt")
    if s.t_end is not None and s.t_end < 0:
        raise ConfigError(f"must be >= 0, got {s.t_end!r}", file=fname, key="simulation.t_end")
    if "scheme" in tab:
        if tab["scheme"] not in SCHEMES:
            raise ConfigError(
                f"must be one of {', '.join(SCHEMES)}, got {tab['scheme']!r}"
                f"{_suggest(str(tab['scheme']), SCHEMES)}",
                file=fname,
                key="simulation.scheme",
            )
        s.scheme = tab["scheme"]
    if "record" in tab:
        rec = tab["record"]
        if not isinstance(rec, list) or not all(isinstance(r, str) for r in rec):
            raise ConfigError(
                "must be a list of 'block.port' strings", file=fname, key="simulation.record"
            )
        s.record = list(rec)
    if "decimation" in tab:
        dec = tab["decimation"]
        if isinstance(dec, bool) or not isinstance(dec, int) or dec < 1:
            raise ConfigError(
                f"must be an integer >= 1, got {dec!r}", file=fname, key="simulation.decimation"
            )
        s.decimation = dec
    for key, options in (("extrapolation", EXTRAPOLATIONS), ("algebraic_loops", LOOP_MODES)):
        if key in tab:
            v = tab[key]
            if v not in options:
                raise ConfigError(
                    f"must be one of {', '.join(options)}, got {v!r}{_suggest(str(v), options)}",
                    file=fname,
                    key=f"simulation.{key}",
                )
            setattr(s, key, v)
    for key in ("loop_tolerance", "growth_limit", "memory_limit", "unit_timeout"):
        if key in tab:
            v = tab[key]
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v <= 0
            ):
                raise ConfigError(
                    f"must be a finite number > 0, got {v!r}", file=fname, key=f"simulation.{key}"
                )
            setattr(s, key, float(v))
    if "loop_max_iterations" in tab:
        v = tab["loop_max_iterations"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(
                f"must be an integer >= 1, got {v!r}",
                file=fname,
                key="simulation.loop_max_iterations",
            )
        s.loop_max_iterations = v
    return s


def _check_block(spec: BlockSpec, fname: str | None) -> None:
    if spec.type == subsystem.SUBSYSTEM:  # another diagram file as a block
        subsystem.check_spec(spec, fname)
        return
    key = f"blocks.{spec.name}"
    try:
        cls = block_type(spec.type)
    except ConfigError as exc:
        raise ConfigError(
            subsystem.unknown_type(spec.type, exc.reason), file=fname, key=key
        ) from None
    valid = parameters_of_type(cls)
    for p in spec.params:
        if p not in valid:
            raise ConfigError(
                f"unknown parameter{_suggest(p, valid)}; parameters of {spec.type}: "
                f"{', '.join(valid) or 'none'}",
                file=fname,
                key=f"{key}.{p}",
            )
    for p, default in valid.items():
        if default is REQUIRED and p not in spec.params:
            raise ConfigError(f"missing parameter of {spec.type}", file=fname, key=f"{key}.{p}")
    rate = spec.params.get("rate", 1)
    if isinstance(rate, bool) or not isinstance(rate, int) or rate < 1:
        raise ConfigError(f"must be an integer >= 1, got {rate!r}", file=fname, key=f"{key}.rate")


# --------------------------------------------------------------------------- overrides


def parse_override(text: str) -> tuple[str, Any]:
    """``"pid.kp=80"`` -> ``("pid.kp", 80)``; the value is read as a TOML value."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE (e.g. pid.kp=80)")
    key, _, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ConfigError(f"override {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:
        raise ConfigError(f"override {key!r}: the value is nested too deeply") from None
    except tomllib.TOMLDecodeError as exc:
        if raw and raw[0] in "[{\"'":  # meant as an array, table or string, but broken
            reason = re.sub(r" \(at [^)]*\)$", "", str(exc))  # its position is ours
            raise ConfigError(
                f"override {text!r}: the value is not valid TOML ({reason})"
            ) from None
        value = raw  # a bare word: a string
    return key, value


def apply_overrides(spec: DiagramSpec, overrides: Mapping[str, Any]) -> DiagramSpec:
    """A copy of ``spec`` with ``{"block.param" | "simulation.key": value}`` applied."""
    if not overrides:
        return spec
    blocks = {b.name: b for b in spec.blocks}
    sim: dict[str, Any] = {}
    for key, value in overrides.items():
        head, dot, param = key.partition(".")
        if head in blocks and blocks[head].type == subsystem.SUBSYSTEM and param:
            blocks[head] = subsystem.override(blocks[head], param, value, spec.file)
            continue
        if not dot or not head or not param or "." in param:
            raise ConfigError(
                f"override {key!r}: expected 'block.parameter' or 'simulation.key'",
                file=spec.file,
            )
        if head == "simulation":
            sim[param] = value
            continue
        if head not in blocks:
            raise ConfigError(
                f"override '{key}': unknown block '{head}'{_suggest(head, blocks)}",
                file=spec.file,
            )
        b = blocks[head]
        blocks[head] = replace(b, params={**b.params, param: value})
        _check_block(blocks[head], spec.file)
    settings = spec.settings
    if sim:
        current = {k: getattr(settings, k) for k in _SIM_KEYS if getattr(settings, k) is not None}
        settings = _settings({**current, **sim}, spec.file)
    applied = {**spec.overrides, **overrides}
    return replace(spec, blocks=tuple(blocks.values()), settings=settings, overrides=applied)


# --------------------------------------------------------------------------- building


def build_diagram(spec: DiagramSpec) -> Diagram:
    """Construct the blocks and wire them; the result is checked by ``Diagram.build``."""
    for module in spec.plugins:  # a worker process of a sweep: the parent's --plugin
        load_plugin(module)
    diagram = Diagram(spec.name, file=spec.file, text=spec.text, settings=replace(spec.settings))
    diagram.overrides = dict(spec.overrides)
    for b in spec.blocks:
        if b.type == subsystem.SUBSYSTEM:
            subsystem.add_to(diagram, b, spec, load_file=load_diagram, load_spec=_build_spec)
        else:
            diagram.add(_make_block(b, spec))
    for c in spec.connections:
        diagram.connect(c)
    return diagram


#: path parameters that may also name a shipped file (an arm file: ``model = "ur5e"``)
SHIPPED_NAMES = ("model",)


def resolve_path(value: str, base_dir: Path, *, names: bool = False) -> str:
    """A path parameter's value as the block reads it: an absolute path (or ``~``) as
    given, a relative path against the diagram file's folder ``base_dir``; with ``names``,
    a bare name (no folder, no suffix, e.g. ``"ur5e_motors"``) that is not a file there
    stays a name, which the block looks up among the shipped files (arms), so a copied
    diagram still finds them."""
    path = Path(value).expanduser()
    if path.is_absolute():
        return str(path)
    local = base_dir / path
    if names and len(path.parts) == 1 and path.suffix == "" and not local.exists():
        return value
    return str(local)


def _build_spec(spec: DiagramSpec, overrides: Mapping[str, Any]) -> Diagram:
    return build_diagram(apply_overrides(spec, overrides))


def _make_block(b: BlockSpec, spec: DiagramSpec) -> Block:
    cls = block_type(b.type)
    params = dict(b.params)
    relative = set()  # the path parameters read from the diagram file's folder
    for p in getattr(cls, "PATH_PARAMETERS", ()):
        if isinstance(params.get(p), str):
            resolved = resolve_path(params[p], spec.base_dir, names=p in SHIPPED_NAMES)
            if resolved != params[p]:
                relative.add(f"{b.name}.{p}")
            params[p] = resolved
    key = f"blocks.{b.name}"
    try:
        return cls(b.name, **params)
    except ConfigError as exc:
        # blocks key their errors "block.param"; in a file that is "blocks.block.param"
        sub = exc.key if exc.key is not None else b.name
        reason = exc.reason
        if sub in relative and "no such" in reason:
            reason += "; a path is relative to the diagram file"
        raise ConfigError(reason, file=spec.file, key=f"blocks.{sub}") from None
    except DiagramError as exc:
        raise ConfigError(str(exc), file=spec.file, key=key) from None
    except (TypeError, ValueError) as exc:  # a safety net: a block's own check was missing
        raise ConfigError(
            f"invalid parameters for {b.type}: {exc}", file=spec.file, key=key
        ) from None


def loads_diagram(
    text: str,
    overrides: Mapping[str, Any] | None = None,
    *,
    file: str | Path | None = None,
    base_dir: str | Path | None = None,
) -> Diagram:
    """Build a diagram from TOML text (``file`` only names it in errors)."""
    spec = apply_overrides(parse_diagram(text, file=file, base_dir=base_dir), overrides or {})
    return build_diagram(spec)


def load_diagram(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Diagram:
    """Read a TOML diagram file, apply ``overrides`` and build it (checked, not yet run).

    :func:`cosim.config.load_diagram` (:mod:`cosim.config.files`) reads SSP files too.

    >>> d = load_diagram("models/diagrams/servo_tf.toml", overrides={"ctl.num": [2.0, 10.0]})
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no such diagram file", file=p) from None
    except UnicodeDecodeError:
        raise ConfigError("not a UTF-8 text file", file=p) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=p) from None
    diagram = loads_diagram(text, overrides, file=p, base_dir=p.resolve().parent)
    return diagram
