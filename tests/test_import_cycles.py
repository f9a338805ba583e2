"""No import cycle among the modules of physcomp/ and pipelines/, function-level imports
included (an import inside a function hides a cycle from Python, not from the design)."""

from __future__ import annotations

import ast
import re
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


def _commented(lines: list[str], first: int) -> bool:
    """Whether the import statement starting at line ``first`` (1-based) carries a comment, on
    its line or above it (over the imports of its group and blank lines)."""
    if "#" in lines[first - 1]:
        return True
    k = first - 1
    while k >= 1:
        text = lines[k - 1].strip()
        if text.startswith("#"):
            return True
        continued = re.fullmatch(r"[\w\s,()]*[,)]", text)   # the names of a wrapped import
        if text and not text.startswith(("import ", "from ")) and not continued:
            return False
        k -= 1
    return False


def test_function_level_imports_say_why():
    """An import inside a function is there because the module is heavy or optional: a
    comment says which (DESIGN.md)."""
    silent = []
    for path in [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]:
        text = path.read_text()
        lines = text.splitlines()
        for fn in ast.walk(ast.parse(text)):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            silent += [f"{path.relative_to(ROOT)}:{n.lineno}" for n in ast.walk(fn)
                       if isinstance(n, (ast.Import, ast.ImportFrom))
                       and not _commented(lines, n.lineno)]
    assert not silent, sorted(set(silent))
