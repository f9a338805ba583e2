"""Public names of a package imported on first use (PEP 562), so that importing the package,
or a light module in it such as its settings, does not import its solver stack (numba,
scipy.sparse, CHOLMOD: about a second at start-up).
"""

from __future__ import annotations

import importlib
from typing import Callable, Mapping


def lazy_attributes(package: str, sources: Mapping[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package`` that imports each public name of ``sources``
    (name -> module it is defined in) when it is first asked for, and keeps it.  A name that
    is also a submodule's must be imported eagerly instead: importing the submodule binds
    the name to it in the package before ``__getattr__`` is ever asked."""

    def __getattr__(name: str):
        if name not in sources:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(sources[name]), name)
        setattr(importlib.import_module(package), name, value)
        return value

    return __getattr__
