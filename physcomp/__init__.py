"""physcomp: physically compatible 3D shapes from single-image reconstructions.

The library is importable without the command line.  What users do, on meshes and pictures
in memory (the README's "Python" section): :func:`tetrahedralize` a surface,
:func:`make_physical` (the material rule and the rest-shape optimization), :func:`evaluate`
the baseline and ours; their settings come from :func:`load_settings` (a profile of
configs/profiles.yaml; without a name, ``physcomp run``'s defaults) and pictures from
:func:`read_picture`.  These names are loaded when first used: ``import physcomp`` alone
imports no solver.  The parts: mesh I/O and geometry (:mod:`physcomp.mesh`), the FEM core
(:mod:`physcomp.fem`), the rest-shape optimization (:mod:`physcomp.inverse`) and the metrics
(:mod:`physcomp.metrics`).  Units are SI throughout; up is +z.
"""

import importlib

__version__ = "0.1.0"

#: The public names and the modules that define them (imported when first asked for: the
#: solver stack is heavy).
_PUBLIC = {"tetrahedralize": "physcomp.api", "make_physical": "physcomp.api",
           "evaluate": "physcomp.api", "Tetrahedralized": "physcomp.api",
           "Physical": "physcomp.api", "load_settings": "physcomp.profiles",
           "PipelineSettings": "physcomp.profiles", "read_picture": "physcomp.metrics.image",
           "TetMesh": "physcomp.mesh.tetmesh", "Material": "physcomp.fem.material",
           "Scene": "physcomp.fem.scene"}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'physcomp' has no attribute {name!r}")
    return getattr(importlib.import_module(_PUBLIC[name]), name)
