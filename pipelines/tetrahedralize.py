"""The tetrahedralize stage over files: INPUT (surface or tet mesh) -> OUT.vtu + OUT.json.

The sidecar JSON (the dict :func:`tetrahedralize_file` returns) records what was
done: input path and sha256, the raw component count ``n_components`` (SPEC 4.1),
counts, min dihedral angle, volume, settings, options, which mesher made the mesh
(``mesher_name``: gmsh, ftetwild or passthrough; ``mesher`` holds the details, with
``fallback_reason`` when the default failed), timings and versions.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

import physcomp
from physcomp.mesh import io as mesh_io
from physcomp.errors import InputError, MeshingError
from physcomp.mesh.quality import cell_components, min_dihedral_deg
from physcomp.settings import to_dict
from physcomp.mesh.surface import count_components
from physcomp.mesh.tetrahedralize import (TetrahedralizeSettings, prepare_tetmesh,
                                          tetrahedralize_surface)


def sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def sidecar_path(out_vtu: str | Path) -> Path:
    """OUT.json beside OUT.vtu."""
    return Path(out_vtu).with_suffix(".json")


def tetrahedralize_file(input_path, out_vtu, settings: TetrahedralizeSettings, *, up: str = "z",
                        normalize: bool = True, size_m: float = 1.0,
                        keep_all_components: bool = False,
                        flatten_base: float | None = None) -> dict:
    """Tetrahedralize (or pass through) one mesh file, write OUT.vtu and its sidecar OUT.json.

    A surface is welded, its components counted, the largest kept (unless
    ``keep_all_components``), turned z-up (``up`` names the file's up axis),
    normalized to a longest side of ``size_m`` [m] (unless ``normalize`` is False),
    its bottom ``flatten_base`` metres clipped flat, thin parts thickened, and meshed
    with the configured mesher (the deterministic ``gmsh`` one by default, fTetWild as
    its fallback). A tet mesh is passed through (largest piece, z-up, normalized);
    with ``flatten_base`` its boundary is re-meshed instead. Raises InputError
    (bad file) or MeshingError (mesher failure), each naming ``input_path``.
    """
    t0 = time.perf_counter()
    path = Path(input_path)
    if not path.is_file():
        raise InputError(path, "no such file")
    kind = mesh_io.mesh_kind(path)
    if kind == "surface":
        vertices, faces = mesh_io.read_surface(path)
        n_components = count_components(vertices, faces)
        counts = {"input_vertices": len(vertices), "input_faces": len(faces)}
    else:
        tet_in = mesh_io.read_tetmesh(path)
        n_components = cell_components(tet_in.tets, tet_in.n_vertices)[0]
        counts = {"input_vertices": tet_in.n_vertices, "input_tets": tet_in.n_tets}
    t_read = time.perf_counter() - t0
    options = dict(up=up, normalize=normalize, size_m=size_m,
                   keep_all_components=keep_all_components, flatten_base=flatten_base)
    try:
        if kind == "tets" and flatten_base is None:
            mesh = prepare_tetmesh(tet_in, up=up, normalize=normalize, size_m=size_m,
                                   keep_all_components=keep_all_components)
            info = {"remeshed": False}
        else:
            if kind == "tets":
                vertices, faces = tet_in.vertices, tet_in.boundary_faces()
            mesh, info = tetrahedralize_surface(vertices, faces, settings, **options)
            info["remeshed"] = True
    except ValueError as exc:  # geometric impossibilities of the input (zero extent, ...)
        raise InputError(path, str(exc)) from None
    except MeshingError as exc:
        raise MeshingError(f"{path}: {exc}") from None

    timings = {"read": t_read, **{k[:-2]: info.pop(k) for k in ("prepare_s", "mesher_s",
                                                                 "mesher_cpu_s") if k in info}}
    volumes = mesh.volumes()
    record = {
        "input": str(path),
        "input_sha256": sha256(path),
        "input_kind": kind,
        "output": str(out_vtu),
        "n_components": int(n_components),
        **{k: int(v) for k, v in counts.items()},
        "n_vertices": mesh.n_vertices,
        "n_tets": mesh.n_tets,
        "min_dihedral_deg": min_dihedral_deg(mesh.vertices, mesh.tets),
        "volume_m3": float(volumes.sum()),
        "min_tet_volume_m3": float(volumes.min()),
        "bbox_extent_m": np.ptp(mesh.vertices, axis=0).tolist(),
        "options": options,
        "settings": to_dict(settings),
        "mesher_name": info.get("name", "passthrough"),
        "mesher": info,
        "timings_s": timings,
        "physcomp_version": physcomp.__version__,
        "pytetwild_version": _version("pytetwild"),
        "mesher_versions": {name: _version(name) for name in ("gmsh", "mmgpy", "libigl")},
    }
    mesh_io.write_vtu(out_vtu, mesh)
    timings["total"] = time.perf_counter() - t0
    with mesh_io.atomic_output(sidecar_path(out_vtu)) as tmp:
        tmp.write_text(json.dumps(record, indent=2) + "\n")
    return record


def _version(package: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return "unknown"
