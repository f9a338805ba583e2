"""The layout's rules (docs/DESIGN.md): small functions and classes in the library, and no
library module that imports upward (pipelines, the CLI)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = sorted((ROOT / "physcomp").rglob("*.py"))
MAX_FUNCTION_LINES, MAX_CLASS_LINES = 60, 150


def _nodes(path: Path, kinds):
    return [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, kinds)]


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: str(p.relative_to(ROOT)))
def test_library_functions_and_classes_stay_small(path):
    long = [f"{n.name}: {n.end_lineno - n.lineno + 1} lines"
            for n in _nodes(path, (ast.FunctionDef, ast.AsyncFunctionDef))
            if n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    long += [f"class {n.name}: {n.end_lineno - n.lineno + 1} lines"
             for n in _nodes(path, ast.ClassDef) if n.end_lineno - n.lineno + 1 > MAX_CLASS_LINES]
    assert not long, long


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_library_never_imports_the_pipelines_or_the_cli(path):
    names = [a.name for n in _nodes(path, ast.Import) for a in n.names]
    names += [n.module or "" for n in _nodes(path, ast.ImportFrom)]
    upward = [m for m in names if m.split(".")[0] in ("pipelines", "physcomp_cli")]
    assert not upward, upward
