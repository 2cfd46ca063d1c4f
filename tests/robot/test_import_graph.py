"""The import structure of cosim.robot: free functions below, the Arm facade on top.

Read from the sources (ast), every import statement counts: module level, inside
functions (lazy imports) and under ``if TYPE_CHECKING:``, since each is a dependency of
the module that a reader has to follow. Before this structure, 15 of the 21 modules were
one import cycle (the algorithms imported ``Arm`` to unwrap it).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROBOT = Path(__file__).resolve().parents[2] / "cosim" / "robot"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROBOT.parents[1]).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROBOT.rglob("*.py"))}


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, by full name (``from a import b`` gives ``a.b`` when
    that is a module of the package, else ``a``)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import"
            assert node.module is not None
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                found.add(full if full in MODULES else node.module)
    return found


GRAPH = {name: _imports(path) for name, path in MODULES.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` (restricted to its own nodes), or []."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(v: str) -> list[str]:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph[v] & graph.keys()):
            if state.get(w) == 1:
                return [*stack[stack.index(w) :], w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        stack.pop()
        state[v] = 2
        return []

    for v in sorted(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return []


def test_the_sources_were_found() -> None:
    # a guard against a silently empty walk (moved package, wrong root)
    assert {"cosim.robot", "cosim.robot.arm", "cosim.robot.model", "cosim.robot.ik"} <= set(MODULES)
    assert "cosim.robot.trajectory._cartesian" in MODULES
    assert "cosim.robot.model" in GRAPH["cosim.robot.arm"]


def test_only_the_package_init_imports_the_arm_facade() -> None:
    importers = sorted(m for m, deps in GRAPH.items() if "cosim.robot.arm" in deps)
    assert importers == ["cosim.robot"]


def test_the_module_import_graph_is_acyclic() -> None:
    cycle = _cycle(GRAPH)
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle() -> None:
    # the check above is only as good as this search
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "numpy"}, "b": set()}) == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_robot_imports_only_numpy_scipy_numba_and_cosim_errors(module: str) -> None:
    """docs/design.md's dependency rule (control is allowed there; nothing here needs it)."""
    allowed_third_party = {"numpy", "scipy", "numba"}
    for name in sorted(GRAPH[module]):
        top = name.split(".")[0]
        if top in sys.stdlib_module_names or top in allowed_third_party:
            continue
        assert name == "cosim.errors" or name.startswith("cosim.robot"), (module, name)
