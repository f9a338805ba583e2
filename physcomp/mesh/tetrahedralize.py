"""Tetrahedralization of repaired surfaces with fTetWild (PyPI ``pytetwild``).

fTetWild meshes the space whose generalized winding number exceeds 1/2, which
makes it robust to open, non-manifold, self-intersecting and multi-piece input.
It runs in a separate Python process with a time limit, so a crash or a hang
fails only that input, with a :class:`~physcomp.errors.MeshingError`.

Two fTetWild settings are RELATIVE to the diagonal of the input's bounding box:
``edge_length_fac`` (target edge length) and ``epsilon`` (envelope: how far the
output boundary may stray from the input). The resolution profiles fast, paper
and fine in ``configs/tetrahedralize.yaml`` set them (docs/tetrahedralize.md has
the measured speed/accuracy trade).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physcomp import settings as settings_mod
from physcomp.mesh import surface
from physcomp.errors import ConfigError, MeshingError
from physcomp.mesh.quality import cell_components
from physcomp.mesh.tetmesh import TetMesh


@dataclass(frozen=True)
class TetrahedralizeSettings:
    """How a surface becomes a tet mesh; the defaults are the ``paper`` profile."""

    edge_length_fac: float = 0.05
    """fTetWild target edge length, relative to the bounding-box diagonal (-)."""
    epsilon: float = 2e-3
    """fTetWild envelope: max distance of the output boundary from the input, relative to the
    bounding-box diagonal (-)."""
    stop_energy: float = 10.0
    """fTetWild stops optimizing when the max conformal AMIPS energy falls below this (-)."""
    num_opt_iter: int = 80
    """fTetWild's maximum number of mesh-improvement passes."""
    coarsen: bool = False
    """Let fTetWild coarsen the result as far as quality allows."""
    min_thickness: float = 0.005
    """Thickness given to zero-thickness sheets and to closed pieces of smaller mean thickness
    (2 volume / area), relative to the longest bounding-box side of the prepared surface (-);
    0 disables both."""
    sheet_samples: int = 128
    """Faces probed (seeded random subset) to find sheets."""
    sheet_probe: float = 1e-4
    """Probe distance from a face for the sheet test, relative to the longest side (-)."""
    num_threads: int = 0
    """Mesher threads; 0 takes the allocation (SLURM_CPUS_PER_TASK, else the CPU affinity)."""
    time_limit_s: float = 1800.0
    """Wall-clock limit of one mesher run [s]; past it the input fails with MeshingError."""

    def __post_init__(self):
        if not 0 < self.edge_length_fac <= 1:
            raise ValueError("edge_length_fac must be in (0, 1]")
        if not 0 < self.epsilon < 1:
            raise ValueError("epsilon must be in (0, 1)")
        if self.min_thickness < 0 or self.sheet_samples < 1 or self.time_limit_s <= 0:
            raise ValueError("min_thickness >= 0, sheet_samples >= 1 and time_limit_s > 0 needed")


PROFILES = ("fast", "paper", "fine")


def load_profile(name: str, overrides: dict | None = None) -> TetrahedralizeSettings:
    """The resolution profile ``name`` of ``configs/tetrahedralize.yaml``, with overrides."""
    path = settings_mod.config_dir() / "tetrahedralize.yaml"
    profiles = settings_mod.load_yaml(path).get("profiles", {})
    if name not in profiles:
        raise ConfigError(f"{path}: unknown resolution profile {name!r} "
                          f"(known: {', '.join(profiles)})")
    base = settings_mod.from_mapping(TetrahedralizeSettings, profiles[name] or {},
                                     f"{path}:profiles.{name}")
    return settings_mod.replace(base, overrides, "tetrahedralize settings")


def allocated_threads() -> int:
    """CPU cores this process may use: SLURM_CPUS_PER_TASK, else the CPU affinity mask."""
    slurm = os.environ.get("SLURM_CPUS_PER_TASK", "")
    if slurm.isdigit() and int(slurm) > 0:
        return int(slurm)
    return len(os.sched_getaffinity(0))


def _mesher_main(argv: list[str]) -> int:
    """Child process entry: ``python -m physcomp.mesh.tetrahedralize IN.npz OUT.npz KWARGS_JSON``."""
    import pytetwild

    data = np.load(argv[0])
    v, t = pytetwild.tetrahedralize(data["vertices"], data["faces"].astype(np.int32),
                                    **json.loads(argv[2]))
    np.savez(argv[1], vertices=np.asarray(v, dtype=np.float64), tets=np.asarray(t, dtype=np.int64))
    return 0


def run_ftetwild(vertices: np.ndarray, faces: np.ndarray, settings: TetrahedralizeSettings,
                 num_threads: int) -> tuple[np.ndarray, np.ndarray]:
    """fTetWild on a surface (V (N, 3), F (M, 3)) in a child Python process with a time limit.

    Returns the raw output (vertices (N', 3), tets (Z, 4), as fTetWild orients them).
    MeshingError when the mesher fails, crashes or passes ``settings.time_limit_s``
    (the child is killed). A plain subprocess, so callers need no ``__main__`` guard.
    """
    kwargs = dict(edge_length_fac=settings.edge_length_fac, epsilon=settings.epsilon,
                  stop_energy=settings.stop_energy, num_opt_iter=settings.num_opt_iter,
                  coarsen=settings.coarsen, num_threads=num_threads, quiet=True)
    with tempfile.TemporaryDirectory(prefix="physcomp-ftetwild-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, vertices=vertices, faces=faces)
        # The child finds this physcomp even where it is not installed.
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        try:
            proc = subprocess.run([sys.executable, "-m", "physcomp.mesh.tetrahedralize", str(src),
                                   str(dst), json.dumps(kwargs)], capture_output=True, text=True,
                                  timeout=settings.time_limit_s, env=env, cwd=tmp)  # fTetWild writes scratch files to its cwd
        except subprocess.TimeoutExpired:
            raise MeshingError(f"fTetWild passed its time limit of {settings.time_limit_s:g} s") \
                from None
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
            if proc.returncode < 0:
                raise MeshingError(f"fTetWild crashed (signal {-proc.returncode})")
            raise MeshingError(f"fTetWild failed: {last}")
        with np.load(dst) as out:
            return out["vertices"], out["tets"]


def prepare_surface(vertices: np.ndarray, faces: np.ndarray, settings: TetrahedralizeSettings, *,
                    up: str = "z", normalize: bool = True, size_m: float = 1.0,
                    keep_all_components: bool = False,
                    flatten_base: float | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The surface fTetWild gets: pieces kept and turned outward, z up, normalized, base
    flattened, thin pieces inflated, sheets thickened.

    vertices (N, 3) welded, faces (M, 3). ``flatten_base`` is a depth in metres of
    the normalized shape (of the input's units with normalize=False). Returns
    (V, F, info) with info: n_faces_kept, n_sheet_faces, n_inflated_faces (of closed
    pieces thinner than the minimum thickness), min_thickness_m (absolute).
    """
    if not keep_all_components:
        vertices, faces = surface.largest_component(vertices, faces)
    else:
        vertices, faces = surface.remove_unreferenced(vertices, faces)
    faces = surface.orient_outward(vertices, faces)
    vertices = vertices @ surface.up_rotation(up).T
    vertices = surface.normalize(vertices, size_m) if normalize else vertices
    if flatten_base is not None:
        vertices = surface.flatten_base(vertices, flatten_base)
    length = float(np.ptp(vertices, axis=0).max())
    if not length > 0:
        raise ValueError("the shape has zero extent")
    thickness = settings.min_thickness * length
    sheet = inflated = np.zeros(len(faces), dtype=bool)
    if thickness > 0:
        vertices, inflated = surface.inflate_thin_components(vertices, faces, thickness)
        # The winding-number test wants coordinates of order 1.
        sheet = surface.sheet_faces((vertices - vertices.mean(axis=0)) / length, faces,
                                    probe=settings.sheet_probe,
                                    max_samples=settings.sheet_samples)
    info = {"n_faces_kept": int(len(faces)), "n_sheet_faces": int(sheet.sum()),
            "n_inflated_faces": int(inflated.sum()), "min_thickness_m": thickness}
    if sheet.any():
        vertices, faces = surface.thicken_sheets(vertices, faces, sheet, thickness)
    return vertices, faces, info


def finish_tetmesh(vertices: np.ndarray, tets: np.ndarray, *, normalize: bool,
                   size_m: float) -> TetMesh:
    """Positively oriented, unreferenced vertices dropped, normalized exactly (SPEC 2).

    MeshingError when no tet is left or a tet has zero volume.
    """
    vertices, tets = surface.remove_unreferenced(np.asarray(vertices, dtype=np.float64),
                                                 np.asarray(tets, dtype=np.int64))
    if len(tets) == 0:
        raise MeshingError("the mesher produced no tets (the surface encloses no volume)")
    if normalize:
        vertices = surface.normalize(vertices, size_m)
    mesh = TetMesh.oriented(vertices, tets)
    if not np.all(mesh.volumes() > 0):
        raise MeshingError(f"{int(np.sum(mesh.volumes() <= 0))} tets of zero volume")
    return mesh


def tetrahedralize_surface(vertices: np.ndarray, faces: np.ndarray,
                           settings: TetrahedralizeSettings = TetrahedralizeSettings(), *,
                           up: str = "z", normalize: bool = True, size_m: float = 1.0,
                           keep_all_components: bool = False,
                           flatten_base: float | None = None) -> tuple[TetMesh, dict]:
    """Surface (V (N, 3), F (M, 3), welded) to a normalized, positively oriented TetMesh.

    Returns (mesh, info): info holds what :func:`prepare_surface` did, the thread
    count, the wall times [s] of preparation and meshing and the mesher's CPU time [s].
    """
    t0 = time.perf_counter()
    v, f, info = prepare_surface(vertices, faces, settings, up=up, normalize=normalize,
                                 size_m=size_m, keep_all_components=keep_all_components,
                                 flatten_base=flatten_base)
    t1 = time.perf_counter()
    threads = settings.num_threads or allocated_threads()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    tv, tt = run_ftetwild(v, f, settings, threads)
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t2 = time.perf_counter()
    mesh = finish_tetmesh(tv, tt, normalize=normalize, size_m=size_m)
    # CPU time of the mesher process: a measure of its cost that a busy machine does not inflate
    cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    info.update(num_threads=threads, prepare_s=t1 - t0, mesher_s=t2 - t1, mesher_cpu_s=cpu)
    return mesh, info


def prepare_tetmesh(mesh: TetMesh, *, up: str = "z", normalize: bool = True, size_m: float = 1.0,
                    keep_all_components: bool = False) -> TetMesh:
    """A tet-mesh input passed through: largest piece (tets sharing a vertex, by volume)
    unless all are kept, z up, normalized. Vertex order is kept where nothing is dropped."""
    tets = mesh.tets
    if not keep_all_components:
        n, labels = cell_components(tets, mesh.n_vertices)
        if n > 1:
            volume = np.bincount(labels, weights=mesh.volumes(), minlength=n)
            tets = tets[labels == np.argmax(volume)]
    vertices = mesh.vertices @ surface.up_rotation(up).T
    return finish_tetmesh(vertices, tets, normalize=normalize, size_m=size_m)


if __name__ == "__main__":
    sys.exit(_mesher_main(sys.argv[1:]))
