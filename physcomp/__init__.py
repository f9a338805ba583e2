"""physcomp: physically compatible 3D shapes from single-image reconstructions.

The library is importable without the command line: mesh I/O and geometry
(:mod:`physcomp.mesh.tetmesh`, :mod:`physcomp.mesh.io`), the FEM core
(:mod:`physcomp.fem.material`, :mod:`physcomp.fem.elements`, :mod:`physcomp.fem.static`),
the rest-shape optimization (:mod:`physcomp.inverse`) and the metrics
(:mod:`physcomp.metrics`).  Units are SI throughout; up is +z.
"""

__version__ = "0.1.0"
