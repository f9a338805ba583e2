"""Constrained tetrahedralization of a closed surface with gmsh, and surface remeshing with MMG.

Both are deterministic: the same input gives the same output in every process (gmsh
runs with one thread; MMG is sequential). :func:`remesh_surface` (MMG's ``mmgs``)
turns any closed surface into one of well-shaped triangles of a target size that stays
within a Hausdorff distance of the input; :func:`tetrahedralize_closed` (gmsh's 3D
Delaunay with its optimizers) fills a closed, non-self-intersecting surface with tets
and keeps the surface triangles as the boundary. Both libraries are only imported
here, in the mesher's child process (physcomp.mesh.child).
"""

from __future__ import annotations

import numpy as np

from physcomp.errors import MeshingError


def remesh_surface(vertices: np.ndarray, faces: np.ndarray, *, hmax: float, hmin: float,
                   hausd: float, hgrad: float, ridge_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic remeshing of a closed surface (V (N, 3), F (M, 3)) with MMG (mmgs).

    Edge lengths between ``hmin`` and ``hmax``, refined where the surface curves so that
    it stays within ``hausd`` of the input (all in vertex units); neighbouring sizes
    differ by at most the ratio ``hgrad``. Edges sharper than ``ridge_angle_deg`` are
    kept as ridges (0: no ridge detection, for smooth or marching-cubes surfaces).
    """
    import mmgpy

    mesh = mmgpy.MmgMeshS(np.ascontiguousarray(vertices, dtype=np.float64),
                          np.ascontiguousarray(faces, dtype=np.int32))
    options = dict(hmax=hmax, hmin=hmin, hausd=hausd, hgrad=hgrad, verbose=-1)
    if ridge_angle_deg > 0:
        options["ar"] = ridge_angle_deg
    else:
        options["angle"] = 0
    try:
        mesh.remesh(**options)
    except RuntimeError as exc:
        raise MeshingError(f"surface remeshing (mmgs) failed: {exc}") from None
    return np.asarray(mesh.get_vertices(), dtype=np.float64), \
        np.asarray(mesh.get_triangles(), dtype=np.int64)


def tetrahedralize_closed(vertices: np.ndarray, faces: np.ndarray, *, size_max: float,
                          optimize_netgen: bool) -> tuple[np.ndarray, np.ndarray]:
    """Tets (V' (N', 3), T (Z, 4)) filling a closed surface whose triangles they keep.

    gmsh's Delaunay 3D (one thread) with interior sizes up to ``size_max`` (vertex
    units; sizes grow from the boundary's), then its tet optimizer and, with
    ``optimize_netgen``, Netgen's. MeshingError when the surface is not a valid
    boundary (gmsh's message: open, or self-intersecting).
    """
    import gmsh

    gmsh.initialize(readConfigFiles=False)
    try:
        for name, value in (("General.Terminal", 0), ("General.NumThreads", 1),
                            ("Mesh.Algorithm3D", 1), ("Mesh.MeshSizeMax", size_max),
                            ("Mesh.Optimize", 1), ("Mesh.OptimizeNetgen", int(optimize_netgen))):
            gmsh.option.setNumber(name, value)
        gmsh.model.add("physcomp")
        tag = gmsh.model.addDiscreteEntity(2)
        gmsh.model.mesh.addNodes(2, tag, np.arange(1, len(vertices) + 1), vertices.ravel())
        gmsh.model.mesh.addElementsByType(tag, 2, [], (faces + 1).ravel())
        gmsh.model.geo.addVolume([gmsh.model.geo.addSurfaceLoop([tag])])
        gmsh.model.geo.synchronize()
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:  # gmsh raises a bare Exception with its last error
            raise MeshingError(f"gmsh could not fill the surface: {exc}") from None
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        _, tet_nodes = gmsh.model.mesh.getElementsByType(4)
    finally:
        gmsh.finalize()
    index = np.zeros(int(node_tags.max()) + 1, dtype=np.int64)
    index[node_tags.astype(np.int64)] = np.arange(len(node_tags))
    tets = index[np.asarray(tet_nodes, dtype=np.int64).reshape(-1, 4)]
    return np.asarray(coords, dtype=np.float64).reshape(-1, 3), tets
