"""Tetrahedralization of repaired surfaces: a deterministic default, fTetWild as fallback.

The default mesher (``mesher: gmsh``, physcomp.mesh.tasks) gives the same tet mesh for
the same input and settings in every process: the surface is made closed and free of
self-intersections (kept as it is when it already is; else the isosurface of its
generalized winding number, physcomp.mesh.implicit), remeshed with MMG (well-shaped
triangles within a Hausdorff distance of the input) and filled with gmsh. fTetWild
(PyPI ``pytetwild``, not deterministic from run to run) is the fallback when that
fails, or the mesher by setting. Each runs in a child process with a time and memory
limit that dies with its parent (physcomp.mesh.child), so a crash or a hang fails only
that input, with a :class:`~physcomp.errors.MeshingError`.

The meshers see the surface in the unit frame (longest bounding-box side 1): no setting
depends on the absolute size. ``edge_length_fac`` (target edge length) and ``epsilon``
(how far the boundary may stray from the input) are RELATIVE to the bounding-box
diagonal; the resolution profiles fast, paper and fine in
``configs/tetrahedralize.yaml`` set them (docs/tetrahedralize.md has the measured trade).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from physcomp import settings as settings_mod
from physcomp.mesh import surface
from physcomp.errors import ConfigError, InvalidValue, MeshingError
from physcomp.mesh.child import ChildResult, run_task
from physcomp.mesh.tetmesh import TetMesh

SIZE_M = surface.SIZE_M

MESHERS = ("gmsh", "ftetwild")


@dataclass(frozen=True)
class TetrahedralizeSettings:
    """How a surface becomes a tet mesh; the defaults are the ``paper`` profile."""

    mesher: str = "gmsh"
    """``gmsh`` (deterministic: winding-number repair, MMG remeshing, gmsh) or ``ftetwild``."""
    fallback: bool = True
    """When the ``gmsh`` mesher fails, try fTetWild (recorded as the mesher that was used)."""
    edge_length_fac: float = 0.05
    """Target edge length of the boundary (and fTetWild's), relative to the bounding-box
    diagonal (-); edges get shorter where the surface curves, down to ``min_edge_ratio``
    of it."""
    epsilon: float = 4e-3
    """Max distance of the output boundary from the (repaired) input, relative to the
    bounding-box diagonal (-): MMG's Hausdorff bound, fTetWild's envelope."""
    min_edge_ratio: float = 0.1
    """Shortest boundary edge over ``edge_length_fac`` (-); shorter ones let MMG fold
    sharp tips of isosurfaces."""
    max_error_ratio: float = 1.5
    """The remeshed boundary is verified (sampled, both ways) to lie within this times
    ``epsilon`` of the surface it remeshes; where it does not, it is remeshed finer
    there (physcomp.mesh.remesh) (-)."""
    remesh_attempts: int = 3
    """Remeshings tried to pass the check (the best is kept; a fourth changed no paper
    shape's acceptance and cost ogre and the bunny 3-5 s CPU)."""
    split_edge_ratio: float = 0.5
    """Input edges longer than this times the target edge length are bisected before
    remeshing (exact; MMG bulges out of coarse faces) (-)."""
    split_max_faces: int = 200_000
    """Bound on that bisection: it stops before the surface has more faces."""
    max_surface_faces: int = 60_000
    """Bound on the remeshing work: no refinement whose predicted triangle count passes
    this (the unit frame; about 2-3 tets per boundary triangle)."""
    refine_min_ratio: float = 0.125
    """Where the check fails, edges are refined down to this times the smallest edge
    (``min_edge_ratio`` x ``edge_length_fac``) (-)."""
    iso_refine_hausd_factor: float = 4.0
    """In the refined remeshings of an isosurface, MMG's Hausdorff target is raised by this
    factor, so that its curvature sizing with the lowered smallest edge does not refine
    the whole surface to its cell-sized bumps; the given sizes and the check bound the
    result instead (-)."""
    iso_ridge_deg: float = 0.0
    """Ridge angle when remeshing an isosurface [deg]; 0: none (marching cubes' small
    creases would become ridges, and the triangles at their corners slivers: paper
    profile, ogre 0.6 deg min dihedral with 45, 5.5 deg without)."""
    iso_retry_ridge_deg: float = 45.0
    """When the remeshed isosurface misses the boundary budget (below), it is remeshed
    again with ridges at this angle [deg] and the closer one kept (MMG without ridges
    rounds a box's edges); 0: never."""
    boundary_budget: float = 0.01
    """The acceptance's bound on the boundary's distance from the input (fraction of the
    diagonal): on the isosurface route the remeshing should stay within it less the
    grid's error (half a cell diagonal), else the retry above (-)."""
    refill_hausd_ratio: float = 0.25
    """When gmsh rejects a remeshed isosurface (MMG made a narrow part self-intersect), it
    is remeshed again with the Hausdorff target times this (-)."""
    size_grading: float = 1.5
    """Max ratio of the sizes of neighbouring boundary edges (-)."""
    interior_edge_fac: float = 0.1
    """Interior tet edge length, relative to the bounding-box diagonal (-); gmsh grades
    from the boundary's sizes to it."""
    thin_hausd_ratio: float = 0.125
    """Thin parts keep their cross-section and narrow gaps stay open: where the surface is
    locally thinner, or closer to another part, than epsilon / this, the remeshing must
    stay within this times the local thickness or gap (-); 0 off."""
    thin_edge_ratio: float = 4.0
    """Boundary edges on thin parts at most this times the local thickness or gap (-);
    longer edges across a thin part leave only flat tets to fill it; 0 off."""
    ridge_angle_deg: float = 45.0
    """Keep edges of the input surface sharper than this as ridges when remeshing [deg]
    (0 off); isosurfaces are remeshed without (their staircase would count as ridges)."""
    optimize_netgen: bool = True
    """Run Netgen's tet optimizer after gmsh's (better min dihedral, about 2x the time)."""
    grid_cells: int = 256
    """Isosurface repair: cells along the longest side (-)."""
    max_grid_cells: float = 1.0e5
    """Isosurface repair: bound on the work, the surface area over the squared cell size
    (about the number of cells marching cubes visits); a larger surface gets larger cells
    (at paper the bunny, area 2.4: cell 1/206 instead of 1/256, 19 s CPU instead of 24)."""
    grid_offset_cells: float = 0.0
    """Isosurface repair: the solid is grown by this many cells, so that every part is at
    least twice that thick and narrower gaps close (remeshing cannot make two close sheets
    cross then), at the price of that much more volume (-)."""
    thin_miss_cells: float = 1.0
    """Isosurface repair: an input sample farther than this many cells from the
    isosurface marks a lost thin part, restored as a tube of radius ``min_thickness``/2."""
    carve_cells: float = 1.0
    """Isosurface repair: the walls of a slit or cavity narrower than a cell, which the grid
    closes, are carved open by balls of this many cells around the input samples on them
    (they move by about that much) (-)."""
    stop_energy: float = 10.0
    """fTetWild stops optimizing when the max conformal AMIPS energy falls below this (-)."""
    num_opt_iter: int = 80
    """fTetWild's maximum number of mesh-improvement passes."""
    coarsen: bool = False
    """Let fTetWild coarsen the result as far as quality allows."""
    ftetwild_max_faces: int = 20000
    """Bound on fTetWild's work: an (edge-manifold) input with more faces is decimated to
    this many first (qslim); its input simplification otherwise took minutes on a dense scan."""
    min_thickness: float = 0.005
    """Thickness given to zero-thickness sheets and to closed pieces of smaller mean thickness
    (2 volume / area), relative to the longest bounding-box side of the prepared surface (-);
    0 disables both."""
    sheet_samples: int = 128
    """Faces probed (seeded random subset) to find sheets."""
    sheet_probe: float = 1e-4
    """Probe distance from a face for the sheet test, relative to the longest side (-)."""
    num_threads: int = 0
    """Mesher threads (fTetWild, and libigl's point queries; gmsh and MMG use one); 0 takes
    the allocation (SLURM_CPUS_PER_TASK, else the CPU affinity). The ``gmsh`` mesher's
    result does not depend on it."""
    time_limit_s: float = 600.0
    """Wall-clock limit of one mesher run [s]; past it the run fails with MeshingError."""
    memory_limit_gb: float = 8.0
    """Address-space limit of the mesher process [GiB]; 0 = none."""
    colour_spacing: float = 0.25
    """A coloured input's colours go to each tet vertex from the nearest of samples of its
    surface this far apart, relative to the tet mesh's mean boundary edge (-)
    (physcomp.mesh.colour)."""

    def __post_init__(self):
        settings_mod.check_ranges(self, {"stop_energy": "positive", "num_opt_iter": "int >= 0",
                                         "num_threads": "int >= 0", "sheet_probe": "positive",
                                         "colour_spacing": "positive"})
        if self.mesher not in MESHERS:
            raise InvalidValue(f"mesher must be one of {', '.join(MESHERS)}")
        if not 0 < self.edge_length_fac <= 1 or not 0 < self.interior_edge_fac <= 1:
            raise InvalidValue("edge_length_fac and interior_edge_fac must be in (0, 1]")
        if not 0 < self.epsilon < 1 or not 0 < self.min_edge_ratio <= 1:
            raise InvalidValue("epsilon must be in (0, 1) and min_edge_ratio in (0, 1]")
        if self.size_grading <= 1 or self.grid_cells < 8 or self.max_grid_cells <= 0:
            raise InvalidValue("size_grading > 1, grid_cells >= 8 and max_grid_cells > 0 needed")
        if self.min_thickness < 0 or self.sheet_samples < 1 or self.time_limit_s <= 0:
            raise InvalidValue("min_thickness >= 0, sheet_samples >= 1 and time_limit_s > 0 needed")
        if self.memory_limit_gb < 0 or self.thin_miss_cells <= 0 or self.carve_cells <= 0:
            raise InvalidValue("memory_limit_gb >= 0, thin_miss_cells > 0 and carve_cells > 0 needed")
        if self.max_error_ratio < 1 or self.remesh_attempts < 1:
            raise InvalidValue("max_error_ratio >= 1 and remesh_attempts >= 1 needed")
        if self.split_edge_ratio <= 0 or self.split_max_faces < 1 or self.max_surface_faces < 1:
            raise InvalidValue("split_edge_ratio > 0, split_max_faces >= 1 and "
                             "max_surface_faces >= 1 needed")
        if not 0 < self.refine_min_ratio <= 1 or self.iso_refine_hausd_factor < 1:
            raise InvalidValue("refine_min_ratio must be in (0, 1] and iso_refine_hausd_factor >= 1")
        if self.thin_hausd_ratio < 0 or self.thin_edge_ratio < 0:
            raise InvalidValue("thin_hausd_ratio and thin_edge_ratio must be >= 0")
        if not 0 < self.boundary_budget < 1 or self.iso_retry_ridge_deg < 0:
            raise InvalidValue("boundary_budget must be in (0, 1) and iso_retry_ridge_deg >= 0")
        if not 0 < self.refill_hausd_ratio <= 1:
            raise InvalidValue("refill_hausd_ratio must be in (0, 1]")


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


def mesher_options(mesher: str, settings: TetrahedralizeSettings, vertices: np.ndarray,
                   num_threads: int) -> dict:
    """The task options of ``mesher`` for a surface in the unit frame (absolute there)."""
    if mesher == "ftetwild":
        return dict(edge_length_fac=settings.edge_length_fac, epsilon=settings.epsilon,
                    stop_energy=settings.stop_energy, num_opt_iter=settings.num_opt_iter,
                    coarsen=settings.coarsen, num_threads=num_threads, quiet=True,
                    max_faces=settings.ftetwild_max_faces)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    hmax = settings.edge_length_fac * diag
    return dict(hmax=hmax, hmin=settings.min_edge_ratio * hmax, hausd=settings.epsilon * diag,
                hgrad=settings.size_grading, size_max=settings.interior_edge_fac * diag,
                ridge_angle_deg=settings.ridge_angle_deg, optimize_netgen=settings.optimize_netgen,
                cell=1.0 / settings.grid_cells, max_cells=settings.max_grid_cells,
                tube=settings.min_thickness / 2, miss_tol_cells=settings.thin_miss_cells,
                offset_cells=settings.grid_offset_cells, carve_cells=settings.carve_cells,
                max_error=settings.max_error_ratio * settings.epsilon * diag,
                remesh_attempts=settings.remesh_attempts,
                refill_hausd_ratio=settings.refill_hausd_ratio,
                iso_ridge_deg=settings.iso_ridge_deg,
                iso_retry_ridge_deg=settings.iso_retry_ridge_deg,
                boundary_budget=settings.boundary_budget * diag,
                thin_ratio=settings.thin_hausd_ratio, thin_edge_ratio=settings.thin_edge_ratio,
                thin_floor=0.1 * settings.min_edge_ratio * hmax,
                refine_min_ratio=settings.refine_min_ratio,
                iso_refine_hausd_factor=settings.iso_refine_hausd_factor,
                split_length=settings.split_edge_ratio * hmax,
                split_max_faces=settings.split_max_faces,
                max_surface_faces=settings.max_surface_faces)


def run_mesher(mesher: str, vertices: np.ndarray, faces: np.ndarray,
               settings: TetrahedralizeSettings, num_threads: int,
               progress: Callable[[str], None] | None = None) -> ChildResult:
    """One mesher on a surface (V (N, 3), F (M, 3)) in its child process.

    The surface is moved to the unit frame and the result back. Returns the child's
    result with arrays vertices (N', 3) and tets (Z, 4) as the mesher orients them.
    MeshingError when it fails, crashes, passes the time or memory limit, or makes no tet
    (so that the fallback gets its turn).  ``progress`` gets the mesher's progress lines.
    """
    lo = vertices.min(axis=0)
    length = float(np.ptp(vertices, axis=0).max())
    unit = (vertices - lo) / length
    result = run_task(mesher, {"vertices": unit, "faces": np.asarray(faces, dtype=np.int64)},
                      mesher_options(mesher, settings, unit, num_threads),
                      time_limit_s=settings.time_limit_s, memory_limit_gb=settings.memory_limit_gb,
                      threads=num_threads, progress=progress)
    if len(result.arrays["tets"]) == 0:
        raise MeshingError(f"{mesher} produced no tets (the surface encloses no volume)")
    result.arrays["vertices"] = result.arrays["vertices"] * length + lo
    return result


def mesh_with_fallback(vertices: np.ndarray, faces: np.ndarray, settings: TetrahedralizeSettings,
                       num_threads: int, progress: Callable[[str], None] | None = None
                       ) -> tuple[ChildResult, dict]:
    """The configured mesher, then fTetWild if it fails and ``fallback`` is on.

    Returns (result, record) with record: name (the mesher that made the mesh),
    fallback_reason (the default's error, or None) and the task's details.  ``progress``
    gets one line per mesher and attempt, and a ``warning:`` line when the fallback runs.
    """
    say = progress or (lambda line: None)
    say(f"meshing with {settings.mesher} ({len(faces)} faces)")
    try:
        result = run_mesher(settings.mesher, vertices, faces, settings, num_threads, progress)
        return result, {"name": settings.mesher, "fallback_reason": None, **result.info}
    except MeshingError as exc:
        if not settings.fallback or settings.mesher == "ftetwild":
            raise
        reason = str(exc)
    say(f"warning: {settings.mesher} failed ({reason}); falling back to fTetWild, which is "
        "not deterministic (another run may give another mesh)")
    try:
        result = run_mesher("ftetwild", vertices, faces, settings, num_threads, progress)
    except MeshingError as exc:
        raise MeshingError(f"{reason}; fallback ftetwild: {exc}") from None
    return result, {"name": "ftetwild", "fallback_reason": reason, **result.info}


def prepare_surface(vertices: np.ndarray, faces: np.ndarray, settings: TetrahedralizeSettings, *,
                    up: str = "z", size_m: float | None = SIZE_M,
                    keep_all_components: bool = False,
                    flatten_base: float | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The surface the mesher gets: pieces kept and turned outward, z up, normalized, base
    flattened, thin pieces inflated, sheets thickened.

    vertices (N, 3) welded, faces (M, 3). ``size_m``: the longest side after normalization
    [m], or None to keep the input's units. ``flatten_base`` is a depth in metres of
    the normalized shape (of the input's units without normalization). Returns
    (V, F, info) with info: n_faces_kept, raw_dropped_volume_fraction (of the pieces left
    out: surface.dropped_volume_share), n_sheet_faces, n_inflated_faces (of closed
    pieces thinner than the minimum thickness), min_thickness_m (absolute).
    """
    dropped = 0.0 if keep_all_components else surface.dropped_volume_share(vertices, faces)
    if not keep_all_components:
        vertices, faces = surface.largest_component(vertices, faces)
    else:
        vertices, faces = surface.remove_unreferenced(vertices, faces)
    faces = surface.orient_outward(vertices, faces)
    vertices = vertices @ surface.up_rotation(up).T
    vertices = vertices if size_m is None else surface.normalize(vertices, size_m)
    if flatten_base is not None:
        vertices = surface.flatten_base(vertices, flatten_base)
    length = float(np.ptp(vertices, axis=0).max())
    if not length > 0:
        raise InvalidValue("the shape has zero extent")
    thickness = settings.min_thickness * length
    sheet = inflated = np.zeros(len(faces), dtype=bool)
    if thickness > 0:
        vertices, inflated = surface.inflate_thin_components(vertices, faces, thickness)
        # The winding-number test wants coordinates of order 1.
        sheet = surface.sheet_faces((vertices - vertices.mean(axis=0)) / length, faces,
                                    probe=settings.sheet_probe,
                                    max_samples=settings.sheet_samples)
    info = {"n_faces_kept": int(len(faces)), "raw_dropped_volume_fraction": dropped,
            "n_sheet_faces": int(sheet.sum()),
            "n_inflated_faces": int(inflated.sum()), "min_thickness_m": thickness}
    if sheet.any():
        vertices, faces = surface.thicken_sheets(vertices, faces, sheet, thickness)
    return vertices, faces, info


def finish_tetmesh(vertices: np.ndarray, tets: np.ndarray, *,
                   size_m: float | None) -> TetMesh:
    """Positively oriented, unreferenced vertices dropped, normalized exactly to a longest
    side of ``size_m`` [m] (SPEC 2; None: the input's units kept).

    MeshingError when no tet is left or a tet has zero volume.
    """
    vertices, tets = surface.remove_unreferenced(np.asarray(vertices, dtype=np.float64),
                                                 np.asarray(tets, dtype=np.int64))
    if len(tets) == 0:
        raise MeshingError("the mesher produced no tets (the surface encloses no volume)")
    if size_m is not None:
        vertices = surface.normalize(vertices, size_m)
    mesh = TetMesh.oriented(vertices, tets)
    if not np.all(mesh.volumes() > 0):
        raise MeshingError(f"{int(np.sum(mesh.volumes() <= 0))} tets of zero volume")
    return mesh


def largest_piece(mesh: TetMesh) -> tuple[np.ndarray, int, float]:
    """(the tets (Z', 4) of the largest piece by volume, tets sharing a vertex forming a piece;
    the number of other pieces; their share of the volume [-])."""
    n, labels = mesh.pieces
    if n <= 1:
        return mesh.tets, 0, 0.0
    volume = np.bincount(labels, weights=np.abs(mesh.volumes()), minlength=n)
    keep = int(np.argmax(volume))
    return mesh.tets[labels == keep], n - 1, float(1.0 - volume[keep] / volume.sum())


def tetrahedralize_surface(vertices: np.ndarray, faces: np.ndarray,
                           settings: TetrahedralizeSettings = TetrahedralizeSettings(), *,
                           up: str = "z", size_m: float | None = SIZE_M,
                           keep_all_components: bool = False,
                           flatten_base: float | None = None,
                           progress: Callable[[str], None] | None = None
                           ) -> tuple[TetMesh, dict]:
    """Surface (V (N, 3), F (M, 3), welded) to a normalized, positively oriented TetMesh.
    ``size_m``: the longest side after normalization [m], or None to keep the input's units
    (no normalization).  ``progress`` gets the mesher's progress lines
    (:func:`mesh_with_fallback`).

    Returns (mesh, info): info holds what :func:`prepare_surface` did, which mesher made
    the mesh (``name``; ``fallback_reason`` when the default failed) and its details, the
    thread count, the wall times [s] of preparation and meshing and the mesher's CPU time [s].
    """
    t0 = time.perf_counter()
    v, f, info = prepare_surface(vertices, faces, settings, up=up,
                                 size_m=size_m, keep_all_components=keep_all_components,
                                 flatten_base=flatten_base)
    t1 = time.perf_counter()
    threads = settings.num_threads or allocated_threads()
    result, record = mesh_with_fallback(v, f, settings, threads, progress)
    mesh = finish_tetmesh(result.arrays["vertices"], result.arrays["tets"], size_m=size_m)
    pieces, share = 0, 0.0
    if not keep_all_components:  # a repair can split a part joined only by a thin neck
        tets, pieces, share = largest_piece(mesh)
        if pieces:
            mesh = finish_tetmesh(mesh.vertices, tets, size_m=size_m)
    raw = info.get("raw_dropped_volume_fraction", 0.0)
    info.update(tet_pieces_dropped=pieces, tet_dropped_volume_fraction=share,
                dropped_volume_fraction=1.0 - (1.0 - raw) * (1.0 - share))
    # CPU time of the mesher process: a measure of its cost that a busy machine does not inflate
    info.update(record, num_threads=threads, prepare_s=t1 - t0, mesher_s=result.wall_s,
                mesher_cpu_s=result.cpu_s)
    return mesh, info


def prepare_tetmesh(mesh: TetMesh, *, up: str = "z", size_m: float | None = SIZE_M,
                    keep_all_components: bool = False) -> TetMesh:
    """A tet-mesh input passed through: largest piece (tets sharing a vertex, by volume)
    unless all are kept, z up, normalized to ``size_m`` [m] (None: not normalized). Vertex
    order is kept where nothing is dropped."""
    tets = mesh.tets if keep_all_components else largest_piece(mesh)[0]
    vertices = mesh.vertices @ surface.up_rotation(up).T
    return finish_tetmesh(vertices, tets, size_m=size_m)
