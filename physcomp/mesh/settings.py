"""What the command line reads of the mesh layer, without its array code: the normalized size,
the up axes, the mesh file suffixes, and the tetrahedralization settings with their
resolution profiles (``configs/tetrahedralize.yaml``).

Light (no numpy): the command line's help and defaults come from here; the meshing itself is
:mod:`physcomp.mesh.tetrahedralize`, the rotations :mod:`physcomp.mesh.surface`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from physcomp.errors import ConfigError, InvalidValue
from physcomp.settings import check_ranges, config_dir, from_mapping, load_yaml, replace

SIZE_M = 0.05
"""The normalized size: longest side of the bounding box [m] (SPEC section 2: 5 cm, the scale
of the paper's printed objects and of the reference code's examples); the default of every
function that normalizes and of the run's ``size_m``."""

#: Proper rotations (det +1) taking the named axis of a file to +z, by rows
#: (physcomp.mesh.surface.UP_ROTATIONS holds them as arrays).
UP_ROTATION_ROWS = {
    "z": ((1.0, 0, 0), (0, 1, 0), (0, 0, 1)),
    "-z": ((1.0, 0, 0), (0, -1, 0), (0, 0, -1)),
    "y": ((1.0, 0, 0), (0, 0, -1), (0, 1, 0)),
    "-y": ((1.0, 0, 0), (0, 0, 1), (0, -1, 0)),
    "x": ((0.0, 0, -1), (0, 1, 0), (1, 0, 0)),
    "-x": ((0.0, 0, 1), (0, 1, 0), (-1, 0, 0)),
}

#: Surface formats read (physcomp.mesh.io, through trimesh).
SURFACE_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
#: Tet mesh formats read and written (physcomp.mesh.io: meshio, and Vega .veg).
TET_SUFFIXES = (".vtu", ".msh", ".mesh", ".veg")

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
        check_ranges(self, {"stop_energy": "positive", "num_opt_iter": "int >= 0",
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
    path = config_dir() / "tetrahedralize.yaml"
    profiles = load_yaml(path).get("profiles", {})
    if name not in profiles:
        raise ConfigError(f"{path}: unknown resolution profile {name!r} "
                          f"(known: {', '.join(profiles)})")
    base = from_mapping(TetrahedralizeSettings, profiles[name] or {},
                                     f"{path}:profiles.{name}")
    return replace(base, overrides, "tetrahedralize settings")


def allocated_threads() -> int:
    """CPU cores this process may use: SLURM_CPUS_PER_TASK, else the CPU affinity mask."""
    slurm = os.environ.get("SLURM_CPUS_PER_TASK", "")
    if slurm.isdigit() and int(slurm) > 0:
        return int(slurm)
    return len(os.sched_getaffinity(0))
