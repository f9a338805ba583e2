"""Rules of the library's interface, as tests that fail.

Narrow signatures: no function of physcomp/ or pipelines/ takes more than 8 parameters (wider
ones take a parameter object), except the numba kernels (compiled loops take arrays; a record
would cost a copy per call).  Typed errors: the library raises no bare ValueError; a bad
value is a physcomp.errors.InvalidValue, which reaches a user as one line."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted([*(ROOT / "physcomp").rglob("*.py"), *(ROOT / "pipelines").rglob("*.py")])
MAX_PARAMETERS = 8


def _compiled(node: ast.FunctionDef) -> bool:
    names = [ast.unparse(d.func if isinstance(d, ast.Call) else d) for d in node.decorator_list]
    return any(n.split(".")[-1] in ("njit", "jit") for n in names)


def _parameters(node: ast.FunctionDef) -> int:
    a = node.args
    names = [p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    return len([n for n in names if n not in ("self", "cls")]) + bool(a.vararg) + bool(a.kwarg)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_parameter_list_over_eight(path):
    wide = [f"{n.name}: {_parameters(n)}" for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _compiled(n)
            and _parameters(n) > MAX_PARAMETERS]
    assert not wide, wide


LIBRARY = sorted((ROOT / "physcomp").rglob("*.py"))


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_library_raises_no_bare_value_error(path):
    bare = [n.lineno for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Raise) and n.exc is not None
            and ast.unparse(n.exc.func if isinstance(n.exc, ast.Call) else n.exc) == "ValueError"]
    assert not bare, f"raise ValueError at lines {bare}: raise physcomp.errors.InvalidValue"


def test_an_invalid_value_is_one_line_for_the_user_and_a_value_error():
    from physcomp.errors import ConfigError
    from physcomp.fem.scene import Scene

    with pytest.raises(ConfigError, match="fix_below must be >= 0") as caught:
        Scene(fix_below=-1.0)
    assert isinstance(caught.value, ValueError)
