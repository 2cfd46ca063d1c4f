"""The explicit registry of block type names (no implicit discovery).

A diagram file names a block's class by its ``type``; :data:`BLOCK_TYPES` maps every
standard name to its class, and a test builds every entry with default or minimal
parameters.

A user's block types join without editing this file, by an explicit act of the user:

* an installed package's entry points of the group ``cosim.blocks`` (installing the
  package is the consent), ``TypeName = "package.module:Class"`` in its
  ``[project.entry-points."cosim.blocks"]``; an entry point is imported when a diagram
  names its type (or ``cosim blocks`` lists every type), not before;
* ``--plugin MODULE`` on the command line (``run``, ``check``, ``sweep``, ``blocks``):
  :func:`load_plugin` imports the module (a dotted name, or a ``.py`` file) and registers
  its ``BLOCK_TYPES = {"TypeName": Class}``.

A diagram file itself never causes code to run: a type it names is a standard one, an
installed entry point, or one the command line loaded. Plugin types cannot replace a
standard type. :data:`DiagramSpec.plugins <cosim.config.loader.DiagramSpec>` records the
plugins a diagram uses, so that a sweep's worker processes load them too.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Iterator, Mapping, MutableMapping
from pathlib import Path
from typing import Any, Final

from cosim.core.block import Block
from cosim.errors import ConfigError

#: where every standard block type is defined, by the name diagram files use: the module
#: is imported when a diagram (or a caller of :data:`BLOCK_TYPES`) first names the type, so
#: that reading a servo diagram does not import the arm's, the FMU's or the planner's code
STANDARD_MODULES: Final[dict[str, str]] = {
    # sources
    "Constant": "cosim.blocks.sources",
    "Step": "cosim.blocks.sources",
    "Ramp": "cosim.blocks.sources",
    "Sine": "cosim.blocks.sources",
    "Table": "cosim.blocks.table",
    # math
    "Gain": "cosim.blocks.math",
    "Sum": "cosim.blocks.math",
    "Product": "cosim.blocks.math",
    # routing
    "Mux": "cosim.blocks.routing",
    "Demux": "cosim.blocks.routing",
    # nonlinear
    "Saturation": "cosim.blocks.nonlinear",
    "DeadZone": "cosim.blocks.nonlinear",
    "Quantizer": "cosim.blocks.nonlinear",
    # discrete
    "UnitDelay": "cosim.blocks.discrete",
    "ZeroOrderHold": "cosim.blocks.discrete",
    # continuous
    "Integrator": "cosim.blocks.continuous",
    "TransferFunction": "cosim.blocks.continuous",
    "StateSpace": "cosim.blocks.continuous",
    # control and servo
    "PID": "cosim.blocks.pid",
    "ServoPlant": "cosim.blocks.servo",
    # sinks
    "Recorder": "cosim.blocks.sinks",
    # the arm
    "QuinticPlanner": "cosim.blocks.planner",
    "CartesianLine": "cosim.blocks.planner",
    "ArmDynamics": "cosim.blocks.arm",
    "InverseDynamics": "cosim.blocks.arm",
    "ForwardKinematics": "cosim.blocks.arm",
    # co-simulation units
    "FMU": "cosim.blocks.fmu",
}


class _StandardTypes(MutableMapping[str, type[Block]]):
    """The standard block types by name, each class imported from
    :data:`STANDARD_MODULES` on first use (its name and order are known without importing
    anything). It is a mapping like the dict it replaced: iterating gives the names,
    ``BLOCK_TYPES[name]`` the class, and an entry can be set or deleted (a test's
    stand-in type)."""

    def __init__(self, modules: Mapping[str, str]):
        self._modules: dict[str, str | None] = dict(modules)
        self._classes: dict[str, type[Block]] = {}

    def __getitem__(self, name: str) -> type[Block]:
        cls = self._classes.get(name)
        if cls is None:
            module = self._modules[name]  # KeyError: not a standard type
            assert module is not None
            cls = self._classes[name] = getattr(importlib.import_module(module), name)
        return cls

    def __setitem__(self, name: str, cls: type[Block]) -> None:
        self._modules[name] = None
        self._classes[name] = cls

    def __delitem__(self, name: str) -> None:
        del self._modules[name]
        self._classes.pop(name, None)

    def __contains__(self, name: object) -> bool:
        return name in self._modules

    def __iter__(self) -> Iterator[str]:
        return iter(self._modules)

    def __len__(self) -> int:
        return len(self._modules)

    def __repr__(self) -> str:
        return f"BLOCK_TYPES({', '.join(self._modules)})"


#: every standard block type, by the name diagram files use (a mapping that imports a
#: type's module when the type is first looked up)
BLOCK_TYPES: Final[MutableMapping[str, type[Block]]] = _StandardTypes(STANDARD_MODULES)


class _Required:
    """The default of a parameter that has none (it must be given)."""

    def __repr__(self) -> str:
        return "REQUIRED"


#: stands for "no default" in :func:`parameters_of_type`
REQUIRED: Final = _Required()


#: the entry-point group of installed packages' block types
ENTRY_POINT_GROUP: Final = "cosim.blocks"
#: how a user's type is registered, as the unknown-type error says it
HOW_TO_REGISTER: Final = (
    "a type of your own is registered by an installed package's 'cosim.blocks' entry "
    "point or by --plugin MODULE (docs/writing-blocks.md)"
)


class _Plugin:
    """A user's block type: its class and where it came from."""

    def __init__(self, cls: type[Block], source: str, module: str | None):
        self.cls, self.source, self.module = cls, source, module


# The process's plugin registry, like sys.modules: filled only by the user's explicit acts
# (an installed entry point that a diagram names, --plugin), never by a diagram file.
_PLUGINS: dict[str, _Plugin] = {}


def _register(name: str, cls: Any, source: str, module: str | None) -> None:
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"{source}: a block type name must be an identifier, got {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Block)):
        raise ConfigError(f"{source}: '{name}' is {cls!r}, not a cosim Block class")
    if name in BLOCK_TYPES:
        raise ConfigError(f"{source}: '{name}' is a standard block type; choose another name")
    known = _PLUGINS.get(name)
    if known is not None and known.cls is not cls:
        raise ConfigError(f"{source}: block type '{name}' is already registered by {known.source}")
    _PLUGINS[name] = _Plugin(cls, source, module)


def _entry_points(name: str | None = None) -> list[Any]:
    from importlib.metadata import entry_points

    found = entry_points(group=ENTRY_POINT_GROUP)
    return [ep for ep in found if name is None or ep.name == name]


def _load_entry_point(ep: Any) -> None:
    dist = getattr(getattr(ep, "dist", None), "name", None)
    source = f"entry point {ep.name} = {ep.value!r}" + (f" of {dist}" if dist else "")
    try:
        cls = ep.load()
    except Exception as exc:  # a broken plugin is one line naming it
        raise ConfigError(f"{source}: cannot load it ({type(exc).__name__}: {exc})") from None
    _register(ep.name, cls, source, None)


def load_plugin(module: str) -> list[str]:
    """Import ``module`` (a dotted module name, or the path of a ``.py`` file) and register
    its ``BLOCK_TYPES = {"TypeName": Class}``; returns the names registered. Loading the
    same module again is a no-op.

    Raises
    ------
    ConfigError
        ``--plugin MODULE: ...``: no such module or file, an error while importing it, no
        ``BLOCK_TYPES`` dict, a name that is a standard type or another plugin's.
    """
    where = f"--plugin {module}"
    try:
        if module.endswith(".py"):
            path = Path(module).expanduser().resolve()
            if not path.is_file():
                raise ConfigError(f"{where}: no such file")
            key = "cosim_plugin_" + "".join(c if c.isalnum() else "_" for c in str(path))
            loaded = sys.modules.get(key)
            if loaded is None:
                spec = importlib.util.spec_from_file_location(key, path)
                assert spec is not None
                assert spec.loader is not None
                loaded = importlib.util.module_from_spec(spec)
                sys.modules[key] = loaded
                try:
                    spec.loader.exec_module(loaded)
                except BaseException:
                    del sys.modules[key]
                    raise
            module = str(path)
        else:
            loaded = importlib.import_module(module)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(
            f"{where}: no module named {exc.name!r} (a module on the Python path, or a .py file)"
        ) from None
    except Exception as exc:
        raise ConfigError(f"{where}: importing it failed ({type(exc).__name__}: {exc})") from None
    types = getattr(loaded, "BLOCK_TYPES", None)
    if not isinstance(types, dict) or not types:
        raise ConfigError(f"{where}: the module defines no BLOCK_TYPES = {{name: Block class}}")
    for name, cls in types.items():
        _register(name, cls, where, module)
    return list(types)


def plugin_modules(names: Any) -> tuple[str, ...]:
    """The --plugin modules that registered the types ``names`` (entry points and
    standard types need none), in first-use order: what a worker process must load."""
    out: dict[str, None] = {}
    for name in names:
        plugin = _PLUGINS.get(name)
        if plugin is not None and plugin.module is not None:
            out[plugin.module] = None
    return tuple(out)


def all_block_types() -> dict[str, type[Block]]:
    """Every block type: the standard ones, then every installed entry point's (each is
    imported) and every --plugin's, sorted within each kind."""
    for ep in _entry_points():
        if ep.name not in _PLUGINS:
            _load_entry_point(ep)
    plugins = {name: _PLUGINS[name].cls for name in sorted(_PLUGINS)}
    return {**BLOCK_TYPES, **plugins}


def type_source(name: str) -> str:
    """Where type ``name`` comes from: ``"cosim"`` or the plugin's source."""
    if name in BLOCK_TYPES:
        return "cosim"
    block_type(name)
    return _PLUGINS[name].source


def block_type(name: str) -> type[Block]:
    """The block class registered as ``name``: a standard type, a --plugin's, or an
    installed entry point's (imported now, the first time a diagram names it).

    Raises
    ------
    ConfigError
        ``unknown block type 'Gian' (did you mean 'Gain'?)`` — the closest registered
        name, compared without regard to case; without a close one, the valid names; both
        end with how a type of one's own is registered.
    """
    if not isinstance(name, str):
        raise ConfigError(f"a block type must be a string, got {name!r}")
    cls = BLOCK_TYPES.get(name)
    if cls is not None:
        return cls
    if name not in _PLUGINS:
        for ep in _entry_points(name)[:1]:
            _load_entry_point(ep)
    if name in _PLUGINS:
        return _PLUGINS[name].cls
    known = [*BLOCK_TYPES, *_PLUGINS]
    lower = {n.lower(): n for n in known}
    close = difflib.get_close_matches(name.lower(), list(lower), n=1)
    if close:
        raise ConfigError(
            f"unknown block type '{name}' (did you mean '{lower[close[0]]}'?); {HOW_TO_REGISTER}"
        )
    valid = ", ".join(sorted(known))
    raise ConfigError(f"unknown block type '{name}'; valid types: {valid}; {HOW_TO_REGISTER}")


def parameters_of_type(cls: type[Block]) -> dict[str, Any]:
    """The parameters a block type accepts, ``{name: default}``, in constructor order.

    They are the keyword-only parameters of ``cls.__init__`` (``rate`` included, the
    block ``name`` not); a parameter without a default maps to :data:`REQUIRED`.
    """
    out: dict[str, Any] = {}
    for p in inspect.signature(cls.__init__).parameters.values():
        if p.kind is inspect.Parameter.KEYWORD_ONLY:
            out[p.name] = REQUIRED if p.default is inspect.Parameter.empty else p.default
    return out
