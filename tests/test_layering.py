"""The layering of cosim's packages, read from the sources (ast).

Every import statement counts: module level, inside functions (lazy imports) and under
``if TYPE_CHECKING:`` — each is a dependency a reader has to follow, and a lazy import
only hides a cycle from the interpreter. ``cosim.core`` imports no other cosim package
(``cosim.errors``, a module, is below everything; ``cosim`` itself gives the version),
and no module imports itself back
through others: the graph of modules, and so the graph of packages, is acyclic. The
cycles this test found: cosim.verify.ik <-> cosim.figures.kinematics (the verify command
drew its figures through the figures package, which reads the verification's
thresholds), cosim.config.loader <-> cosim.config.ssp (the loader dispatched to the SSP
reader, which builds with the loader) and cosim.figures.registry <-> cosim.figures.sweep.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest

COSIM = Path(__file__).resolve().parents[1] / "cosim"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(COSIM.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(COSIM.rglob("*.py"))}


def _imports(name: str, path: Path) -> dict[str, int]:
    """The cosim modules ``name`` imports, each with the line of its first import (``from
    a import b`` is the module ``a.b`` when there is one, else ``a``; relative imports
    resolved)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                targets.append(full if full in MODULES else base)
        for target in targets:
            if target in MODULES and target != name:
                found.setdefault(target, node.lineno)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _package(module: str) -> str:
    """``cosim.core.master`` -> ``cosim.core``; a top-level module is its own package."""
    return ".".join(module.split(".")[:2])


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or []."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(v: str) -> list[str]:
        state[v] = 1
        path.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                return [*path[path.index(w) :], w]
            if w not in state and (found := visit(w)):
                return found
        state[v] = 2
        path.pop()
        return []

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return []


def _explain(cycle: list[str]) -> str:
    """The cycle with the line of each module's import of the next."""
    steps = []
    for a, b in itertools.pairwise(cycle):
        lines = [f"{m}:{n}" for m, n in _edges(a, b)]
        steps.append(f"{a} -> {b} ({', '.join(lines[:3])})")
    return "import cycle:\n  " + "\n  ".join(steps)


def _edges(a: str, b: str) -> list[tuple[str, int]]:
    """Where the modules of ``a`` import those of ``b`` (modules or packages)."""
    return [
        (f"{MODULES[m].relative_to(COSIM.parent)}", line)
        for m, targets in GRAPH.items()
        if m == a or _package(m) == a
        for t, line in targets.items()
        if t == b or _package(t) == b
    ]


def test_the_graph_is_read_from_the_sources() -> None:
    """The reading can fail: known imports, a lazy one among them, are seen."""
    assert "cosim.core.block" in GRAPH["cosim.core.master"]
    assert "cosim.core.compiled" in GRAPH["cosim.core.master"]  # inside a method
    assert "cosim.config.ssp" in GRAPH["cosim.config.files"]  # inside a function
    assert "cosim.errors" in GRAPH["cosim.core.block"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) == []


def test_core_imports_no_other_cosim_package() -> None:
    outside = {
        f"{MODULES[m].relative_to(COSIM.parent)}:{line} imports {t}"
        for m, targets in GRAPH.items()
        if _package(m) == "cosim.core"
        for t, line in targets.items()
        if _package(t) not in ("cosim.core", "cosim.errors", "cosim")  # cosim: __version__
    }
    assert not outside, "\n".join(sorted(outside))


@pytest.mark.parametrize("level", ["packages", "modules"])
def test_there_is_no_import_cycle(level: str) -> None:
    if level == "modules":
        graph = {m: set(targets) for m, targets in GRAPH.items()}
    else:
        graph = {}
        for m, targets in GRAPH.items():
            graph.setdefault(_package(m), set()).update(
                _package(t) for t in targets if _package(t) != _package(m)
            )
    cycle = _cycle(graph)
    assert cycle == [], _explain(cycle)
