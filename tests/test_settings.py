"""The settings helpers: docstrings, defaults and choices read from the dataclasses."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest

from physcomp.errors import ConfigError
from physcomp.settings import (check_choice, field_choices, field_default, field_docs,
                               format_value, from_mapping)


@dataclass(frozen=True)
class Base:
    """Doc of the class, not of a field."""

    tol: float = 1e-6
    """Residual tolerance [-],
    folded over two lines."""
    mode: Literal["a", "b"] = "a"
    """The mode."""
    undocumented: int = 3


@dataclass(frozen=True)
class Child(Base):
    sizes: tuple[int, ...] = field(default_factory=lambda: (1, 2))
    """Sizes [px]."""
    maybe: Literal["x", "y"] | None = None
    """Optional choice."""

    def __post_init__(self):
        if self.tol < 0:
            raise ConfigError("tol must be >= 0")


def test_field_docs_defaults_and_choices():
    assert field_docs(Child) == {"tol": "Residual tolerance [-], folded over two lines.",
                                 "mode": "The mode.", "sizes": "Sizes [px].",
                                 "maybe": "Optional choice."}
    assert field_default(Child, "tol") == 1e-6 and field_default(Child, "sizes") == (1, 2)
    assert field_choices(Child, "mode") == ("a", "b")
    assert field_choices(Child, "maybe") == ("x", "y")
    with pytest.raises(TypeError):
        field_choices(Child, "tol")
    with pytest.raises(KeyError):
        field_default(Child, "nope")


def test_real_settings_have_their_docstrings():
    from physcomp.fem.static import SolverSettings
    from physcomp.inverse import OptimizeSettings

    assert field_docs(SolverSettings)["max_iter"] == "Newton iteration cap."
    assert field_choices(OptimizeSettings, "task") == ("match", "stand", "both")


def test_format_value_and_check_choice():
    assert [format_value(v) for v in (1e-6, 200, True, None, ("fast", "paper"), 0.5)] == \
        ["1e-06", "200", "true", "none", "fast,paper", "0.5"]
    assert check_choice("b", ("a", "b"), "mode") == "b"
    with pytest.raises(ConfigError, match=r"^mode: 'c' is not one of a, b$"):
        check_choice("c", ("a", "b"), "mode")


def test_from_mapping_names_where_a_check_failed():
    with pytest.raises(ConfigError, match=r"^cfg: tol must be >= 0$"):
        from_mapping(Child, {"tol": -1.0}, "cfg")
    with pytest.raises(ConfigError, match=r"^cfg\.mode: 'z' is not one of a, b$"):
        from_mapping(Child, {"mode": "z"}, "cfg")
