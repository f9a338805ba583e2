"""physcomp: physically compatible 3D shapes from single-image reconstructions.

The library is importable without the command line: mesh I/O and geometry
(:mod:`physcomp.tetmesh`, :mod:`physcomp.mesh_io`), the FEM core
(:mod:`physcomp.material`, :mod:`physcomp.elements`, :mod:`physcomp.static`),
the rest-shape optimization (:mod:`physcomp.optimize`) and the metrics
(:mod:`physcomp.metrics`).  Units are SI throughout; up is +z.
"""

__version__ = "0.1.0"
