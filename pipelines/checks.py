"""Checks made before any work: input files, output locations, degenerate geometry.

Every command calls these first, so that a bad path or an unusable mesh is one line
naming it (an :class:`~physcomp.errors.InputError`) before minutes of meshing or
optimizing, not a traceback or a lost result afterwards:

- :func:`input_file`: the input exists and is a file ("is a directory", "no such file");
- :func:`writable_folder` / :func:`output_file`: the output folder can be created *and
  written* (a probe file is made and removed: permission bits, read-only mounts, quotas
  and ACLs all show), and an output file name is not an existing folder;
- :func:`check_coordinates` / :func:`check_tetmesh`: the mesh is not degenerate
  (coordinates absurdly large, all at one point or on one line; tets of zero volume),
  limits in :class:`InputLimits`;
- :func:`weight_warnings`: entries so large for their stiffest E that they will collapse
  under their own weight (a warning line before the work, not an error).
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from physcomp.errors import InputError
from physcomp.fem.scene import GRAVITY
from physcomp.mesh.io import ensure_folder, existing_file
from physcomp.mesh.tetmesh import TetMesh


@dataclass(frozen=True)
class InputLimits:
    """What an input mesh must satisfy to be meshed or simulated."""

    max_abs_coordinate: float = 1.0e9
    """Largest coordinate magnitude accepted [the file's units; metres for tet meshes that
    are simulated as given]: larger values are corrupt numbers (1e30), not a shape."""
    min_extent_ratio: float = 1.0e-9
    """Vertices whose spread across the longest direction is below this fraction of the
    spread along it lie on one line (or at one point): no volume to mesh [-]."""
    min_tet_volume_ratio: float = 1.0e-12
    """A tet whose volume is below this fraction of the mesh's mean tet volume is a
    zero-volume (degenerate) element: its deformation gradient cannot be inverted [-]."""


def weight_warnings(entries: Sequence, size_m: float, max_sag: float) -> list[str]:
    """One warning line per manifest entry whose estimated self-weight strain at its
    stiffest E, ``rho |g| size / E`` [-], exceeds ``max_sag`` (the material rule's limit of
    the RMS sag over the size): no candidate will hold it, which the run would find out
    only after its solves.  ``size_m`` [m]: the run's size, for entries without their own."""
    out = []
    for entry in entries:
        size = entry.size_m if entry.size_m is not None else size_m
        stiffest = max(entry.E_candidates) if entry.E_candidates else entry.material.E
        strain = entry.material.rho * float(np.linalg.norm(GRAVITY)) * size / stiffest
        if strain > max_sag:
            out.append(f"entry {entry.id}: size_m {size:g} m: its self-weight strain "
                       f"rho*g*size/E is about {strain:.2g} even at its stiffest E {stiffest:.3g}"
                       f" Pa (the material rule allows a sag of {100 * max_sag:g} % of the "
                       "size), so it will collapse; give a smaller size_m (metres; default "
                       "0.05) or a stiffer E")
    return out


#: ``path`` when it is an existing file, else an InputError saying what it is (the readers'
#: check, physcomp.mesh.io.existing_file).
input_file = existing_file


def input_folder(path: str | Path) -> Path:
    """``path`` when it is an existing folder, else an InputError saying what it is."""
    path = Path(path)
    if path.is_dir():
        return path
    raise InputError(path, "is a file, not a folder" if path.exists() else "no such folder")


def writable_folder(path: str | Path) -> Path:
    """``path`` as a folder (created with its parents) that this process can write into."""
    folder = ensure_folder(path)
    probe = folder / f".physcomp-write-test-{secrets.token_hex(6)}"
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        os.unlink(probe)
    except OSError as exc:
        raise InputError(folder, f"cannot write into the folder ({exc.strerror or exc})") \
            from None
    return folder


def output_file(path: str | Path, suffixes: Sequence[str] = ()) -> Path:
    """``path`` when a file can be written there: one of ``suffixes`` (when given), not an
    existing folder, and in a folder this process can write into (created if needed)."""
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise InputError(path, f"the output must be a {' or '.join(suffixes)} file")
    if path.is_dir():
        raise InputError(path, "is a directory; give a file name")
    writable_folder(path.parent)
    return path


def check_coordinates(path: str | Path, vertices: np.ndarray,
                      limits: InputLimits = InputLimits()) -> None:
    """InputError naming ``path`` when the vertices (N, 3) are not finite, absurdly large,
    all at one point or all on one line."""
    if not np.all(np.isfinite(vertices)):
        raise InputError(path, "vertex coordinates are not all finite (NaN or inf)")
    largest = float(np.abs(vertices).max()) if vertices.size else 0.0
    if largest > limits.max_abs_coordinate:
        raise InputError(path, f"coordinates up to {largest:.3g}: beyond "
                         f"{limits.max_abs_coordinate:g} they are not a shape (corrupt numbers?)")
    spread = _spread(vertices)
    if not spread[0] > 0:
        raise InputError(path, "all vertices are at one point: the shape has no extent")
    if spread[1] <= limits.min_extent_ratio * spread[0]:
        raise InputError(path, "all vertices lie on one line: the shape has no volume")


def _spread(vertices: np.ndarray) -> np.ndarray:
    """Singular values (3,) of the centred vertices (N, 3): their spread along the principal
    directions, largest first."""
    if len(vertices) < 2:
        return np.zeros(3)
    values = np.linalg.svd(vertices - vertices.mean(axis=0), compute_uv=False)
    return np.pad(values, (0, 3 - len(values)))


def check_tetmesh(path: str | Path, mesh: TetMesh, limits: InputLimits = InputLimits()) -> None:
    """:func:`check_coordinates`, and an InputError naming ``path`` when the vertices lie in
    one plane or a tet has zero volume (a simulation would meet a singular element)."""
    check_coordinates(path, mesh.vertices, limits)
    spread = _spread(mesh.vertices)
    if spread[2] <= limits.min_extent_ratio * spread[0]:
        raise InputError(path, "all vertices lie in one plane: the tets have no volume")
    volumes = np.abs(mesh.volumes())
    bad = volumes <= limits.min_tet_volume_ratio * float(volumes.mean())
    if bad.any():
        raise InputError(path, f"{int(bad.sum())} of {mesh.n_tets} tets have zero volume "
                         f"(degenerate elements, e.g. tet {int(np.argmax(bad))}); a tet mesh with "
                         "them is not accepted: mesh the shape's surface file (.obj .stl .ply) "
                         "with `physcomp tetrahedralize`")
