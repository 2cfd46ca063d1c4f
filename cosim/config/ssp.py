"""SSP 1.0 system structures (``.ssp`` archives, ``.ssd`` files) -> a diagram of FMU blocks.

:func:`load_ssp` reads an SSP 1.0 System Structure Description (validated against the
SSP 1.0 schema that fmpy ships, ``fmpy.ssp``), and builds the pure-data
:class:`~cosim.config.loader.DiagramSpec` of the same system — one ``FMU`` block per
component, one connection per SSD connection — so overrides and the run settings work
as for a TOML diagram file::

    load_diagram("system.ssp")                  # or a bare SystemStructure.ssd
    cosim run system.ssp --dt 0.001

What maps:

* ``ssd:Component`` (an FMU, ``source`` relative to the archive or the ``.ssd`` file) →
  a block named after the component (characters a block name cannot hold become ``_``);
  its connected ``input`` connectors become its input ports (an unconnected input keeps
  its start value), its ``output`` connectors its output ports (all outputs when it
  declares none);
* ``ssd:Connection`` between two components → a connection; a connection from a
  component to one of the system's own ``output`` connectors needs nothing (every
  output is recorded);
* ``ssd:ParameterBinding`` with inline ``ssv:ParameterValues`` or a ``source`` .ssv file,
  on a component (names are its variables, after the binding's ``prefix``) or on the
  system (names ``component.variable``): Real, Integer and Boolean values become the
  blocks' ``parameters`` (start values), later bindings overriding earlier ones;
* ``ssd:DefaultExperiment`` → ``t0`` and ``t_end``; the step ``dt`` is the smallest
  ``DefaultExperiment/stepSize`` of the components' FMUs (SSP 1.0 has no master step).

* a nested ``ssd:System`` → a ``Subsystem`` block (:mod:`cosim.config.subsystem`) named
  after it, its components and connections inside, its own ``input`` / ``output``
  connectors the subsystem's exposed ports (blocks ``system__component`` in the flat
  diagram; its parameter bindings bind its own components);

What does not, each one error naming the element: signal dictionaries,
connection transformations and differing connector units (unit conversions), parameter
mappings, String / Enumeration / Binary parameter values, inout and parameter
connections, inputs of the system itself (nothing outside drives them), components that
are not FMUs or only Model Exchange, other SSP versions.
"""

from __future__ import annotations

import atexit
import hashlib
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.blocks.fmu import describe_cached, fmi_unit, port_name
from cosim.config.loader import BlockSpec, DiagramSpec, apply_overrides, build_diagram
from cosim.core.diagram import Diagram, Settings
from cosim.errors import ConfigError, printable

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_SSV_TYPE = "application/x-ssp-parameter-set"
_PRESENTATION = {"ElementGeometry", "SystemGeometry", "GraphicalElements", "Annotations"}
_unpacked: dict[str, Path] = {}


def _tag(element: Any) -> str:
    return str(element.tag).rpartition("}")[2]


class _Reader:
    """Reads one SSD into a DiagramSpec; every refusal names the element."""

    def __init__(self, file: Path, root_dir: Path, text: str):
        self.file, self.root_dir, self.text = file, root_dir, text

    def refuse(self, what: str, why: str) -> ConfigError:
        return ConfigError(f"{what}: {why}", file=self.file)

    def spec(self) -> DiagramSpec:
        from lxml import etree

        try:
            root = etree.fromstring(self.text.encode())
        except etree.XMLSyntaxError as exc:
            raise ConfigError(f"SystemStructure.ssd: {exc}", file=self.file) from None
        if _tag(root) != "SystemStructureDescription" or root.nsmap.get(root.prefix) != NS["ssd"]:
            raise self.refuse("SystemStructure.ssd", "not an SSP 1.0 system structure description")
        version = root.get("version")
        if version != "1.0":
            raise self.refuse(
                f"SystemStructureDescription version {version!r}", "cosim reads SSP 1.0"
            )
        self.validate(root, "SystemStructureDescription.xsd")
        system = root.find("ssd:System", NS)
        assert system is not None  # the schema requires it
        inner = self.system(system, None)
        blocks, connections, steps = inner.blocks, inner.connections, inner.steps
        settings = Settings()
        experiment = root.find("ssd:DefaultExperiment", NS)
        if experiment is not None:
            if experiment.get("startTime") is not None:
                settings.t0 = float(experiment.get("startTime"))
            if experiment.get("stopTime") is not None:
                settings.t_end = float(experiment.get("stopTime"))
        if steps:
            settings.dt = min(steps)
        name = root.get("name") or self.file.stem
        return DiagramSpec(
            name=name,
            file=str(self.file),
            text=self.text,
            base_dir=self.root_dir,
            settings=settings,
            blocks=tuple(blocks),
            connections=tuple(connections),
        )

    def system(self, system: Any, parent: str | None) -> _System:
        """The blocks and connections of ``system`` (``parent``: the enclosing system's
        description, None at the top): FMU components become FMU blocks, a nested system
        a ``Subsystem`` block of the spec of its own contents, its connectors the
        subsystem's exposed ports."""
        sname = system.get("name")
        where = f"system '{sname}'" if parent is None else f"{parent}: system '{sname}'"
        for child in system:
            tag = _tag(child)
            if tag == "SignalDictionaries":
                raise self.refuse(
                    f"{where}: SignalDictionaries", "signal dictionaries are not supported"
                )
        components: dict[str, tuple[str, Any]] = {}  # SSD name -> (block name, element)
        for element in system.findall("ssd:Elements/*", NS):
            tag, ename = _tag(element), element.get("name")
            if tag == "SignalDictionaryReference":
                raise self.refuse(
                    f"{where}: signal dictionary reference '{ename}'",
                    "signal dictionaries are not supported",
                )
            block = port_name(ename, empty="component", prefix="c")
            if any(b == block for b, _ in components.values()):
                raise self.refuse(
                    f"{where}: component '{ename}'", f"its block name '{block}' is taken"
                )
            components[ename] = (block, element)
        if not components:
            raise self.refuse(where, "has no components")
        system_ports = {
            c.get("name"): c.get("kind") for c in system.findall("ssd:Connectors/ssd:Connector", NS)
        }
        out = _System()
        connections, inputs = self.connections(
            system, where, components, system_ports, out if parent is not None else None
        )
        out.connections = connections
        params: dict[str, dict[str, Any]] = {ename: {} for ename in components}
        for name, value in self.bindings(system, where, system=True):
            comp, dot, var = name.partition(".")
            if not dot or comp not in components:
                raise self.refuse(
                    f"{where}: parameter '{name}'",
                    "a system's parameters name a component's variable as 'component.variable'",
                )
            if _tag(components[comp][1]) == "System":
                raise self.refuse(
                    f"{where}: parameter '{name}'",
                    f"names a variable inside the nested system '{comp}': bind it there",
                )
            params[comp][var] = value
        for ename, (block, element) in components.items():
            if _tag(element) == "System":  # a nested system: a subsystem
                inner = self.system(element, where)
                out.steps += inner.steps
                spec = DiagramSpec(
                    name=block,
                    file=str(self.file),
                    text=None,
                    base_dir=self.root_dir,
                    settings=Settings(),
                    blocks=tuple(inner.blocks),
                    connections=tuple(inner.connections),
                )
                sub: dict[str, Any] = {"diagram": spec}
                if inner.inputs:
                    sub["inputs"] = dict(inner.inputs)
                if inner.outputs:
                    sub["outputs"] = dict(inner.outputs)
                out.blocks.append(BlockSpec(block, "Subsystem", sub))
                continue
            cwhere = f"component '{ename}'" if parent is None else f"{where}: component '{ename}'"
            path = self.component_file(element, cwhere)
            out.steps += self.default_step(path)
            outputs = [
                c.get("name")
                for c in element.findall("ssd:Connectors/ssd:Connector", NS)
                if c.get("kind") == "output"
            ]
            for c in element.findall("ssd:Connectors/ssd:Connector", NS):
                if c.get("kind") == "inout":
                    raise self.refuse(
                        f"{cwhere}: connector '{c.get('name')}'",
                        "inout connectors are not supported",
                    )
            own = dict(self.bindings(element, cwhere, system=False))
            values = {**own, **params[ename]}
            p: dict[str, Any] = {"path": str(path), "inputs": inputs.get(ename, [])}
            if outputs:
                p["outputs"] = outputs
            if values:
                p["parameters"] = values
            out.blocks.append(BlockSpec(block, "FMU", p))
        return out

    def validate(self, root: Any, schema: str) -> None:
        """fmpy's SSP 1.0 schemas (one line naming the first problem)."""
        from fmpy.ssp.ssd import validate_tree

        try:
            validate_tree(root, schema)
        except Exception as exc:
            lines = [line for line in str(exc).splitlines() if line.strip()]
            first = lines[1] if len(lines) > 1 else (lines[0] if lines else type(exc).__name__)
            raise ConfigError(f"not valid SSP 1.0 ({first.strip()})", file=self.file) from None

    def connections(
        self,
        system: Any,
        where: str,
        components: dict[str, tuple[str, Any]],
        system_ports: dict[str, str | None],
        exposed: _System | None = None,
    ) -> tuple[list[str], dict[str, list[str]]]:
        """The diagram's connection strings and each component's connected inputs; in a
        nested system (``exposed``), what its own connectors expose."""
        kinds: dict[tuple[str, str], tuple[str | None, str | None]] = {}
        for ename, (_, element) in components.items():
            for c in element.findall("ssd:Connectors/ssd:Connector", NS):
                real = c.find("ssc:Real", NS)
                unit = real.get("unit") if real is not None else None
                kinds[(ename, c.get("name"))] = (c.get("kind"), unit)
        out: list[str] = []
        inputs: dict[str, list[str]] = {}
        for conn in system.findall("ssd:Connections/ssd:Connection", NS):
            a, ac = conn.get("startElement"), conn.get("startConnector")
            b, bc = conn.get("endElement"), conn.get("endConnector")
            text = f"{where}: connection {a or sname(system)}.{ac} -> {b or sname(system)}.{bc}"
            for child in conn:
                tag = _tag(child)
                if tag not in ("ConnectionGeometry", "Annotations"):
                    raise self.refuse(
                        f"{text}: {tag}", "transformations (unit conversions) are not supported"
                    )
            if a is None or b is None:  # the system's own connectors
                outer = ac if a is None else bc
                kind = system_ports.get(outer)
                inside = b if a is None else a
                if exposed is not None and inside in components and (a is None) != (b is None):
                    block = components[inside][0]
                    if kind == "input" and a is None:  # the nested system's input feeds it
                        exposed.inputs.setdefault(port_name(outer), []).append(
                            f"{block}.{port_name(bc)}"
                        )
                        if _tag(components[inside][1]) != "System":
                            inputs.setdefault(inside, []).append(bc)
                        continue
                    if kind == "output" and b is None:  # shown outside: an exposed output
                        exposed.outputs[port_name(outer)] = f"{block}.{port_name(ac)}"
                        continue
                if kind == "output" and b is None:
                    continue  # a component output shown outside: recorded anyway
                raise self.refuse(
                    text,
                    f"the system's {kind or 'unknown'} connector '{outer}' has no source in "
                    "cosim: connect the components directly",
                )
            for e in (a, b):
                if e not in components:
                    raise self.refuse(text, f"no component '{e}'")
            ka, ua = kinds.get((a, ac), (None, None))
            kb, ub = kinds.get((b, bc), (None, None))
            if (ka, kb) == ("input", "output"):  # written the other way round
                (a, ac, ka, ua), (b, bc, kb, ub) = (b, bc, kb, ub), (a, ac, ka, ua)
            if ka not in ("output", None) or kb not in ("input", None):
                raise self.refuse(
                    text,
                    f"connects a {ka or 'undeclared'} to a {kb or 'undeclared'} connector; "
                    "cosim connects outputs to inputs",
                )
            if ua is not None and ub is not None and fmi_unit(ua) != fmi_unit(ub):
                raise self.refuse(
                    text, f"connects '{ua}' to '{ub}': unit conversions are not supported"
                )
            out.append(f"{components[a][0]}.{port_name(ac)} -> {components[b][0]}.{port_name(bc)}")
            if _tag(components[b][1]) != "System":  # a nested system's input is exposed
                inputs.setdefault(b, []).append(bc)
        return out, inputs

    def bindings(self, element: Any, where: str, *, system: bool) -> list[tuple[str, Any]]:
        """The parameter values bound to ``element``, in order (prefix applied)."""
        values: list[tuple[str, Any]] = []
        for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            bwhere = f"{where}: parameter binding" + (
                f" '{binding.get('source')}'" if binding.get("source") else ""
            )
            if binding.get("type", _SSV_TYPE) != _SSV_TYPE:
                raise self.refuse(bwhere, f"type {binding.get('type')!r} is not a parameter set")
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise self.refuse(bwhere, "parameter mappings are not supported")
            prefix = binding.get("prefix") or ""
            sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
            if binding.get("source") is not None:
                sets.append(self.ssv(binding.get("source"), bwhere))
            for pset in sets:
                for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                    values.append((prefix + p.get("name"), self.value(p, bwhere)))
        return values

    def ssv(self, source: str, where: str) -> Any:
        from lxml import etree

        path = self.contained(source, where, "parameter file")
        try:
            tree = etree.parse(str(path))
        except OSError:
            raise self.refuse(where, f"no file '{source}'") from None
        except etree.XMLSyntaxError as exc:
            raise self.refuse(where, f"{source}: {exc}") from None
        root = tree.getroot()
        self.validate(root, "SystemStructureParameterValues.xsd")
        return root

    def value(self, p: Any, where: str) -> Any:
        name = p.get("name")
        for child in p:
            tag = _tag(child)
            text = child.get("value")
            if tag == "Real":
                return float(text)
            if tag == "Integer":
                return int(text)
            if tag == "Boolean":
                return text.strip().lower() in ("true", "1")
            if tag in ("String", "Enumeration", "Binary"):
                raise self.refuse(
                    f"{where}: parameter '{name}'",
                    f"{tag} values are not supported (Real, Integer and Boolean are)",
                )
        raise self.refuse(f"{where}: parameter '{name}'", "has no value")

    def component_file(self, element: Any, where: str) -> Path:
        kind = element.get("type", _FMU_TYPE)
        if kind != _FMU_TYPE:
            raise self.refuse(where, f"type {kind!r}: cosim runs FMU components")
        if element.get("implementation", "any") == "ModelExchange":
            raise self.refuse(
                where, "implementation 'ModelExchange': cosim co-simulates Co-Simulation FMUs"
            )
        source = element.get("source")
        path = self.contained(source, where, "FMU")
        if not path.is_file():
            raise self.refuse(where, f"no FMU '{source}'")
        return path

    def contained(self, source: str | None, where: str, what: str) -> Path:
        """``source`` resolved inside the archive (or the ``.ssd`` file's folder), or refused.

        A relative path climbing out (``../../x.fmu``), an absolute path or a symbolic link
        pointing elsewhere would load a file the SSP does not ship: refused, naming ``where``
        (the component or binding) and the source as written.
        """
        if not source:
            raise self.refuse(where, f"no {what} source given")
        root = self.root_dir.resolve()
        path = (root / source).resolve()
        if Path(source).is_absolute() or not path.is_relative_to(root):
            raise self.refuse(where, f"{what} source '{printable(source)}' is outside the archive")
        return path

    def default_step(self, path: Path) -> list[float]:
        try:
            step = describe_cached(path).default_experiment.get("step")
        except ConfigError:
            return []  # the FMU block reports the problem with its key
        return [] if step is None else [float(step)]


@dataclass
class _System:
    """What :meth:`_Reader.system` reads from one ``ssd:System``."""

    blocks: list[BlockSpec] = field(default_factory=list)
    connections: list[str] = field(default_factory=list)
    steps: list[float] = field(default_factory=list)
    inputs: dict[str, list[str]] = field(default_factory=dict)  # exposed input -> inner
    outputs: dict[str, str] = field(default_factory=dict)  # exposed output -> inner


def sname(system: Any) -> str:
    return str(system.get("name"))


def _unpack(path: Path) -> Path:
    """An .ssp archive unpacked once per process and content."""
    data = path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    folder = _unpacked.get(digest)
    if folder is None:
        try:
            with zipfile.ZipFile(path) as zf:
                if "SystemStructure.ssd" not in zf.namelist():
                    raise ConfigError("no SystemStructure.ssd in the archive", file=path)
                folder = Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
                atexit.register(shutil.rmtree, folder, True)
                zf.extractall(folder)
        except zipfile.BadZipFile:
            raise ConfigError("not an SSP archive (not a zip file)", file=path) from None
        _unpacked[digest] = folder
    return folder


def parse_ssp(path: str | Path) -> DiagramSpec:
    """The DiagramSpec of an ``.ssp`` archive or ``.ssd`` file (nothing built)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("no such file", file=p)
    if p.suffix.lower() == ".ssp":
        root_dir = _unpack(p)
        ssd = root_dir / "SystemStructure.ssd"
    else:
        root_dir, ssd = p.resolve().parent, p
    try:
        text = ssd.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError("SystemStructure.ssd is not UTF-8 text", file=p) from None
    return _Reader(p, root_dir, text).spec()


def load_ssp(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Diagram:
    """Build the diagram of an SSP 1.0 system (see the module docstring)."""
    spec = apply_overrides(parse_ssp(path), overrides or {})
    return build_diagram(spec)
