"""No import cycle among the modules of physcomp/ and pipelines/, function-level imports
included (an import inside a function hides a cycle from Python, not from the design)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("physcomp", "pipelines")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(node: ast.AST, module: str, is_package: bool, known: set[str]) -> set[str]:
    """The modules of ``known`` that one import statement of ``module`` loads."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            parent = module.split(".")[: len(module.split(".")) - node.level + is_package]
            base = ".".join(parent + ([base] if base else []))
        # ``from package import module`` depends on the submodule (every import loads the
        # parent packages first, which is no dependency of the design), ``from module import
        # name`` on the module
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                 for a in node.names]
    out = set()
    for name in names:
        while name and name not in known:
            name = name.rpartition(".")[0]
        if name and name != module:
            out.add(name)
    return out


def import_graph() -> dict[str, set[str]]:
    """{module: modules of physcomp/ and pipelines/ it imports anywhere in its body}."""
    paths = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    known = {_module_name(p) for p in paths}
    graph = {}
    for path in paths:
        module = _module_name(path)
        tree = ast.parse(path.read_text())
        graph[module] = set().union(*[
            _imported(n, module, path.name == "__init__.py", known) for n in ast.walk(tree)
            if isinstance(n, (ast.Import, ast.ImportFrom))])
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of the graph as [a, b, ..., a], or [] when it has none (depth-first)."""
    state: dict[str, int] = {}          # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return []

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return []


def test_the_cycle_finder_finds_a_cycle_and_only_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_the_graph_sees_function_level_imports():
    graph = import_graph()
    assert "pipelines.store" in graph["pipelines.runner"]          # at the top
    assert "pipelines.tetrahedralize" in graph["pipelines.stages"]  # inside a stage adapter


def test_no_import_cycle_in_physcomp_and_pipelines():
    cycle = find_cycle(import_graph())
    assert not cycle, " -> ".join(cycle)
