"""The tetrahedralize stage over files: INPUT (surface or tet mesh) -> OUT.vtu + OUT.json.

A coloured surface (vertex colours or a texture, physcomp.mesh.io.read_coloured_surface) gives
OUT.vtu the point data ``rgb`` (N, 3) in [0, 1] (:func:`tet_colours`), which the later stages
draw and carry.  The sidecar JSON (the dict :func:`tetrahedralize_file` returns) records what was
done: the input, the raw component count ``n_components`` (SPEC 4.1), counts, min
dihedral angle, volume, which mesher made the mesh (``mesher_name``: gmsh, ftetwild or
passthrough; ``mesher`` holds the details, with ``fallback_reason`` when the default
failed), timings, whether the mesh got colours (``coloured``) and the ``provenance``
(:func:`pipelines.provenance.provenance`: settings and options, the input's sha256, versions,
host).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from physcomp.errors import ConfigError, InputError, MeshingError
from physcomp.mesh import io as mesh_io
from physcomp.mesh.colour import SurfaceColour, transfer_colour
from physcomp.mesh.components import cell_components
from physcomp.mesh.quality import min_dihedral_deg
from physcomp.mesh.surface import (SIZE_M, count_components, largest_component, normalization,
                                   up_rotation)
from physcomp.mesh.tetmesh import TetMesh
from physcomp.mesh.tetrahedralize import (TetrahedralizeSettings, prepare_tetmesh,
                                          tetrahedralize_surface)
from pipelines.checks import check_coordinates, check_tetmesh, input_file, output_file
from pipelines.config import check_size
from pipelines.provenance import provenance
from pipelines.store import to_json


def sidecar_path(out_vtu: str | Path) -> Path:
    """OUT.json beside OUT.vtu."""
    return Path(out_vtu).with_suffix(".json")


def tetrahedralize_file(input_path, out_vtu, settings: TetrahedralizeSettings, *, up: str = "z",
                        size_m: float | None = SIZE_M,
                        keep_all_components: bool = False,
                        flatten_base: float | None = None,
                        progress: Callable[[str], None] | None = None) -> dict:
    """Tetrahedralize (or pass through) one mesh file, write OUT.vtu and its sidecar OUT.json.

    A surface is welded, its components counted, the largest kept (unless
    ``keep_all_components``), turned z-up (``up`` names the file's up axis),
    normalized to a longest side of ``size_m`` [m] (None: not normalized),
    its bottom ``flatten_base`` metres clipped flat, thin parts thickened, and meshed
    with the configured mesher (the deterministic ``gmsh`` one by default, fTetWild as
    its fallback). A tet mesh is passed through (largest piece, z-up, normalized);
    with ``flatten_base`` its boundary is re-meshed instead. Raises InputError
    (bad file, degenerate geometry, unwritable output) or MeshingError (mesher
    failure), each naming the file, before any meshing where it can.  ``progress`` gets
    the mesher's progress lines and the warning when it falls back to fTetWild.
    """
    t0 = time.perf_counter()
    path = input_file(input_path)
    up_rotation(up)            # an unknown axis is a ConfigError before any work
    if size_m is not None:
        check_size(size_m)
    if flatten_base is not None and not 0 <= flatten_base < float("inf"):
        raise ConfigError(f"flatten_base: expected a depth >= 0 [m], got {flatten_base!r}")
    output_file(out_vtu, (".vtu",))
    output_file(sidecar_path(out_vtu))
    source = read_input(path)
    t_read = time.perf_counter() - t0
    options = dict(up=up, size_m=size_m,
                   keep_all_components=keep_all_components, flatten_base=flatten_base)
    mesh, info = _mesh_input(path, source, settings, options, progress)
    timings = {"read": t_read, **{k[:-2]: info.pop(k) for k in ("prepare_s", "mesher_s",
                                                                 "mesher_cpu_s") if k in info}}
    record = {
        "input": str(path),
        "input_kind": source.kind,
        "output": str(out_vtu),
        "n_components": source.n_components,
        **source.counts,
        **mesh_figures(mesh),
        "mesher_name": info["name"],
        "mesher": info,
        "timings_s": timings,
        "provenance": provenance({"tetrahedralize": settings, "options": options},
                                 {"input": path}),
    }
    rgb = tet_colours(source, mesh, settings, options)
    record["coloured"] = rgb is not None
    mesh_io.write_vtu(out_vtu, mesh,
                      point_data=None if rgb is None else {mesh_io.VERTEX_COLOURS: rgb})
    timings["total"] = time.perf_counter() - t0
    mesh_io.write_text(sidecar_path(out_vtu), to_json(record))
    return record


@dataclass(frozen=True, eq=False)
class InputMesh:
    """A file read for the tetrahedralize stage."""

    kind: str
    """"surface" or "tets"."""
    surface: tuple[np.ndarray, np.ndarray] | None
    """(V (N, 3), F (M, 3)) of a surface file, welded; None for a tet mesh."""
    tets: TetMesh | None
    """The tet mesh of a tet-mesh file; None for a surface."""
    n_components: int
    """Connected components of the raw input (SPEC metric 1)."""
    counts: dict
    """input_vertices and input_faces or input_tets."""
    colour: SurfaceColour | None = None
    """The surface's colour in the file's frame (physcomp.mesh.io.read_coloured_surface)."""


def read_input(path: Path) -> InputMesh:
    """Read a surface or tet-mesh file and count its pieces."""
    if mesh_io.mesh_kind(path) == "surface":
        vertices, faces, colour = mesh_io.read_coloured_surface(path)
        check_coordinates(path, vertices)
        return InputMesh("surface", (vertices, faces), None, int(count_components(vertices, faces)),
                         {"input_vertices": len(vertices), "input_faces": len(faces)}, colour)
    mesh = mesh_io.read_tetmesh(path)
    check_tetmesh(path, mesh)
    return InputMesh("tets", None, mesh, int(cell_components(mesh.tets, mesh.n_vertices)[0]),
                     {"input_vertices": mesh.n_vertices, "input_tets": mesh.n_tets})


def tet_colours(source: InputMesh, mesh: TetMesh, settings: TetrahedralizeSettings,
                options: dict) -> np.ndarray | None:
    """Vertex colours (N, 3) in [0, 1] of the tet mesh made from a coloured surface, or None.

    The coloured surface is moved as the mesher's input was (its largest piece, unless all
    are kept, turned z up and normalized: physcomp.mesh.tetrahedralize.prepare_surface), and
    every tet vertex takes the colour of its nearest surface sample
    (physcomp.mesh.colour.transfer_colour; interior vertices too, though never drawn).
    """
    if source.colour is None:
        return None
    vertices, faces = source.surface
    if not options["keep_all_components"]:
        vertices = largest_component(vertices, faces)[0]
    rotation = up_rotation(options["up"])
    origin, scale = np.zeros(3), 1.0
    if options["size_m"] is not None:
        origin, scale = normalization(vertices @ rotation.T, options["size_m"])
    edges = mesh.boundary_faces()
    edges = mesh.vertices[edges] - mesh.vertices[np.roll(edges, 1, axis=1)]
    spacing = settings.colour_spacing * float(np.linalg.norm(edges, axis=2).mean())
    return transfer_colour(source.colour.transformed(rotation, origin, scale), mesh.vertices,
                           spacing)


def _mesh_input(path: Path, source: InputMesh, settings: TetrahedralizeSettings,
                options: dict, progress: Callable[[str], None] | None = None
                ) -> tuple[TetMesh, dict]:
    """The stage's tet mesh of ``source`` and what the mesher did: a tet mesh is passed
    through unless its base is flattened, anything else is meshed (gmsh, or its fTetWild
    fallback)."""
    try:
        if source.kind == "tets" and options["flatten_base"] is None:
            mesh = prepare_tetmesh(source.tets, **{k: options[k] for k in (
                "up", "size_m", "keep_all_components")})
            return mesh, {"name": "passthrough", "remeshed": False}
        vertices, faces = source.surface or (source.tets.vertices, source.tets.boundary_faces())
        mesh, info = tetrahedralize_surface(
            vertices, faces, settings, up=options["up"],
            size_m=options["size_m"],
            keep_all_components=options["keep_all_components"],
            flatten_base=options["flatten_base"], progress=progress)
        return mesh, {**info, "remeshed": True}
    except ValueError as exc:  # geometric impossibilities of the input (zero extent, ...)
        raise InputError(path, str(exc)) from None
    except MeshingError as exc:
        raise MeshingError(f"{path}: {exc}") from None


def mesh_figures(mesh: TetMesh) -> dict:
    """Counts, quality and size of a tet mesh, as recorded in the sidecar."""
    volumes = mesh.volumes()
    return {"n_vertices": mesh.n_vertices, "n_tets": mesh.n_tets,
            "min_dihedral_deg": min_dihedral_deg(mesh.vertices, mesh.tets),
            "volume_m3": float(volumes.sum()), "min_tet_volume_m3": float(volumes.min()),
            "bbox_extent_m": np.ptp(mesh.vertices, axis=0).tolist()}
