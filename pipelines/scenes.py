"""Scenes from files: the fixed-vertex list of a scene is read here, not by the library.

``physcomp.fem.scene.Scene.fixed_vertices`` holds vertex indices; the CLI's ``--fixed FILE``
and a manifest's ``scene: {fixed_vertices: FILE}`` name a text file of them, which
:func:`read_vertex_list` reads (the library checks them against the mesh).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from physcomp.errors import InputError
from physcomp.fem.scene_settings import Scene
from physcomp.settings import replace


def read_vertex_list(path: str | Path) -> tuple[int, ...]:
    """0-based vertex indices from a text file, one integer >= 0 per line."""
    import numpy as np  # heavy: numpy, where a file is read (config and manifests stay light)

    path = Path(path)
    try:
        idx = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except OSError:
        raise InputError(path, "cannot read the fixed-vertex list") from None
    except ValueError:
        raise InputError(path, "fixed-vertex list must hold one integer index per line") from None
    if idx.size and (np.any(idx != np.round(idx)) or idx.min() < 0):
        raise InputError(path, "fixed-vertex indices must be integers >= 0")
    return tuple(int(i) for i in idx)


def scene_with_overrides(base: Scene, overrides: Mapping, where: str) -> Scene:
    """``base`` with (manifest) overrides applied; a ``fixed_vertices`` given as a file path
    is read as the vertex list; ``resting`` or ``glued`` alone names the scene's kind."""
    overrides = {"kind": overrides} if isinstance(overrides, str) else dict(overrides)
    if isinstance(overrides.get("fixed_vertices"), (str, Path)):
        overrides["fixed_vertices"] = read_vertex_list(overrides["fixed_vertices"])
    return replace(base, overrides, where)
