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


def face_clearance(vertices: np.ndarray, faces: np.ndarray, floor: float) -> np.ndarray:
    """Local thickness or gap (M,) at each face of a closed outward surface: the distance
    from its centroid along its normal, inward and outward, to the next face hit (the
    smaller of the two; inf where neither hits).

    Thin parts (inward) and narrow gaps between parts (outward) are where remeshing must
    stay close, or it changes the cross-section or makes the parts intersect. The rays
    start ``floor`` (vertex units) off the face, so that creases smaller than that (a
    marching-cubes staircase, a small fold) do not count.
    """
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    t = vertices[faces]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = normal / np.where(length > 0, length, 1.0)
    tree = igl.AABB()
    tree.init(vertices, faces)
    out = np.full(len(faces), np.inf)
    for side in (-1.0, 1.0):
        direction = side * normal
        hit, dist, _ = tree.intersect_ray_first(vertices, faces,
                                                t.mean(axis=1) + floor * direction, direction)
        out = np.minimum(out, np.where(hit >= 0, dist + floor, np.inf))
    return out


def remesh_surface(vertices: np.ndarray, faces: np.ndarray, *, hmax: float, hmin: float,
                   hausd: float, hgrad: float, ridge_angle_deg: float,
                   sizes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic remeshing of a closed surface (V (N, 3), F (M, 3)) with MMG (mmgs).

    Edge lengths between ``hmin`` and ``hmax``, refined where the surface curves so that
    it stays within ``hausd`` of the input (all in vertex units); neighbouring sizes
    differ by at most the ratio ``hgrad``. Edges sharper than ``ridge_angle_deg`` are
    kept as ridges (0: no ridge detection, for smooth or marching-cubes surfaces).
    ``sizes`` (N,) are target edge lengths at the input vertices (MMG's isotropic
    metric, clipped to [hmin, hmax] and combined with the curvature sizes).
    """
    # heavy (MMG): loaded when a surface is remeshed
    import mmgpy

    mesh = mmgpy.MmgMeshS(np.ascontiguousarray(vertices, dtype=np.float64),
                          np.ascontiguousarray(faces, dtype=np.int32))
    if sizes is not None:
        mesh.set_field("metric", np.ascontiguousarray(sizes, dtype=np.float64)[:, None])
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

    gmsh's Delaunay 3D (one thread) with interior sizes ``size_max`` (vertex units; the
    boundary's sizes are not carried inwards), then its tet optimizer and, with
    ``optimize_netgen``, Netgen's. MeshingError when the surface is not a valid
    boundary (gmsh's message: open, or self-intersecting).
    """
    # heavy (gmsh): loaded when it meshes
    import gmsh

    gmsh.initialize(readConfigFiles=False)
    try:
        for name, value in (("General.Terminal", 0), ("General.NumThreads", 1),
                            ("Mesh.Algorithm3D", 1), ("Mesh.MeshSizeMax", size_max),
                            ("Mesh.MeshSizeExtendFromBoundary", 0),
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
    if len(tet_nodes) == 0:  # gmsh can give up on a boundary without an error
        raise MeshingError("gmsh made no tet from the surface (boundary not recovered)")
    index = np.zeros(int(node_tags.max()) + 1, dtype=np.int64)
    index[node_tags.astype(np.int64)] = np.arange(len(node_tags))
    tets = index[np.asarray(tet_nodes, dtype=np.int64).reshape(-1, 4)]
    return np.asarray(coords, dtype=np.float64).reshape(-1, 3), tets
