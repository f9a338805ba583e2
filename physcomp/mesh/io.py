"""Reading and writing surface and tetrahedral meshes.

Surfaces (.obj .ply .stl .off .glb .gltf) are read with trimesh, scenes flattened
into one mesh, and welded (vertices at identical positions merged: loaders split
them at UV and normal seams). Tet meshes: .vtu .msh .mesh through meshio and Vega
.veg with its own reader/writer (SPEC section 2; 1-based indices). Every reader
raises :class:`~physcomp.errors.InputError` naming the file on a missing,
unreadable, empty or non-finite mesh; every writer goes through :func:`atomic_output`
(a temporary file in the target folder, fsync, rename), so a crash never leaves a
half-written file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from physcomp.errors import InputError
# the file helpers (light), here beside the mesh readers and writers that use them
from physcomp.files import atomic_output, ensure_folder, existing_file, write_text  # noqa: F401
from physcomp.mesh.colour import SurfaceColour
from physcomp.mesh.settings import SURFACE_SUFFIXES, TET_SUFFIXES
from physcomp.mesh.surface import weld
from physcomp.mesh.tetmesh import TetMesh

#: Point-data name of the vertex colours (N, 3) in [0, 1] stored with a tet mesh.
VERTEX_COLOURS = "rgb"
#: Point data of a carved rest.vtu / static.vtu (physcomp.inverse.carve): the input mesh's
#: vertex at the same place (outer surface), -1 for the refill's own vertices.
INPUT_VERTEX = "input_vertex"
#: Point data of a carved rest.vtu / static.vtu: the target on the carved body's vertices
#: (N', 3) [m] (its outer vertices the input's), what the evaluate stage measures the carved
#: result's landing and change against.
CARVED_TARGET = "carved_target"
#: Surface formats that are text only (a binary file under such a name is refused).
TEXT_SURFACES = (".obj", ".off")
#: Bytes read from the start of a text-format file to tell text from binary data.
_TEXT_PROBE = 1 << 16
#: meshio format names of the tet formats it handles (read, write).
_MESHIO_FORMATS = {".vtu": ("vtu", "vtu"), ".msh": ("gmsh", "gmsh22"), ".mesh": ("medit", "medit")}


def mesh_kind(path: str | Path) -> str:
    """``"surface"`` or ``"tets"`` from the file suffix; InputError for anything else."""
    suffix = Path(path).suffix.lower()
    if suffix in SURFACE_SUFFIXES:
        return "surface"
    if suffix in TET_SUFFIXES:
        return "tets"
    known = " ".join(SURFACE_SUFFIXES + TET_SUFFIXES)
    raise InputError(path, f"unknown mesh format {suffix or '(no suffix)'!r} (known: {known})")


def _check_finite(path: Path, vertices: np.ndarray) -> None:
    if not np.all(np.isfinite(vertices)):
        raise InputError(path, "vertex coordinates are not all finite (NaN or inf)")


def _load_surface(path: str | Path):
    """The trimesh mesh of a surface file (scenes flattened), with its arrays checked."""
    # heavy (trimesh): loaded when used
    import trimesh

    path = existing_file(path)
    if mesh_kind(path) != "surface":
        raise InputError(path, "not a surface mesh format")
    _check_text(path)
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types on corrupt files
        raise InputError(path, f"cannot read as a mesh ({type(exc).__name__}: {exc})") from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if len(faces) == 0:
        raise InputError(path, "no triangles could be read (empty or not a mesh)")
    _check_finite(path, vertices)
    return mesh, vertices, faces


def read_surface(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) float64 and triangles (M, 3) int64 of a surface file, welded.

    Scenes are flattened with their transforms; polygons are triangulated by the
    loader; nothing else is repaired (no faces are dropped).
    """
    return weld(*_load_surface(path)[1:])


def read_coloured_surface(path: str | Path) -> tuple[np.ndarray, np.ndarray, SurfaceColour | None]:
    """:func:`read_surface`'s welded (V, F) and the file's colour (None where it has none).

    Colour is per-vertex RGB (.obj ``v x y z r g b``, .ply), per-face RGB (spread to the
    face's own corners), or a texture sampled at the texture coordinates: an .obj's ``map_Kd``
    image (times nothing), a glTF/glb base-colour texture times its base-colour factor, or
    that factor alone.  A material trimesh made up (an .obj with texture coordinates and no
    material file gets a 2 x 2 grey placeholder) is no colour.
    """
    mesh, vertices, faces = _load_surface(path)
    return (*weld(vertices, faces), _surface_colour(mesh, vertices, faces))


def _surface_colour(mesh, vertices: np.ndarray, faces: np.ndarray) -> SurfaceColour | None:
    """The colour of a loaded trimesh mesh (see :func:`read_coloured_surface`)."""
    visual = getattr(mesh, "visual", None)
    kind = getattr(visual, "kind", None)
    if kind == "vertex":
        rgb = np.asarray(visual.vertex_colors, dtype=np.float64)[:, :3] / 255.0
        return SurfaceColour(vertices, faces, rgb=rgb)
    if kind == "face":
        rgb = np.asarray(visual.face_colors, dtype=np.float64)[:, :3] / 255.0
        corners = np.arange(3 * len(faces)).reshape(-1, 3)
        return SurfaceColour(vertices[faces].reshape(-1, 3), corners, rgb=np.repeat(rgb, 3, axis=0))
    if kind != "texture":
        return None
    material = visual.material
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    if image is not None and _is_placeholder(image):
        image = None
    factor = getattr(material, "baseColorFactor", None)
    factor = None if factor is None else np.asarray(factor, dtype=np.float64)[:3] / 255.0
    if image is None or visual.uv is None or len(visual.uv) != len(vertices):
        if factor is None:
            return None
        return SurfaceColour(vertices, faces, rgb=np.tile(factor, (len(vertices), 1)))
    texture = np.asarray(image.convert("RGB"), dtype=np.uint8)  # uint8: textures can be large
    if factor is not None and not np.all(factor == 1.0):
        texture = np.round(texture * factor).astype(np.uint8)
    return SurfaceColour(vertices, faces, uv=np.asarray(visual.uv, dtype=np.float64),
                         texture=texture)


def _is_placeholder(image) -> bool:
    """Whether a material's image is the one trimesh makes up for a mesh without material."""
    # heavy (trimesh): imported where a texture is read
    from trimesh.visual.material import color_image

    made_up = color_image()
    return image.size == made_up.size and image.tobytes() == made_up.convert(image.mode).tobytes()


def read_vertex_colours(path: str | Path) -> np.ndarray | None:
    """The point data ``rgb`` (N, 3) in [0, 1] of a .vtu tet mesh (the tetrahedralize stage's
    colours of a coloured input), or None where it has none."""
    # heavy (meshio): imported when a tet file is read or written
    import meshio

    path = existing_file(path)
    if path.suffix.lower() != ".vtu":
        return None
    try:
        data = meshio.vtu.read(str(path)).point_data
    except Exception as exc:  # meshio raises ReadError, ValueError, ... on bad files
        raise InputError(path, f"cannot read as a tet mesh ({type(exc).__name__}: {exc})") from None
    return np.asarray(data[VERTEX_COLOURS], dtype=np.float64) if VERTEX_COLOURS in data else None


def _check_text(path: Path) -> None:
    """InputError when a file of a text-only format (:data:`TEXT_SURFACES`) holds binary data
    (NUL bytes or bytes that are not UTF-8 in its first :data:`_TEXT_PROBE` bytes)."""
    if path.suffix.lower() not in TEXT_SURFACES:
        return
    with open(path, "rb") as f:
        head = f.read(_TEXT_PROBE)
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:     # a multi-byte character cut at the probe's end is text
        binary = exc.start < len(head) - 3
    else:
        binary = False
    if binary or b"\0" in head:
        raise InputError(path, f"not a text mesh file ({path.suffix.lower()} is a text format; "
                         "this file holds binary data)")


def write_surface(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a triangle surface as .obj or .stl (by suffix)."""
    # heavy (trimesh): loaded when used
    import trimesh

    path = Path(path)
    if path.suffix.lower() not in (".obj", ".stl"):
        raise InputError(path, "surfaces are written as .obj or .stl")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    with atomic_output(path) as tmp:
        mesh.export(tmp)


def read_veg(path: str | Path) -> tuple[TetMesh, dict | None]:
    """A Vega .veg tet mesh and its material ({density, E, nu} or None).

    Vertex order is kept exactly (1-based ids in the file, 0-based here), so index
    lists such as fixed.txt stay valid; tets are flipped where negatively oriented.
    """
    path = existing_file(path)
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    upper = [ln.upper() for ln in lines]

    def block(keyword: str, width: int, skip: int) -> np.ndarray:
        if keyword not in upper:
            raise InputError(path, f"no {keyword} section")
        start = upper.index(keyword) + skip
        try:
            count = int(lines[start].split()[0])
            rows = np.array(" ".join(lines[start + 1:start + 1 + count]).split(), dtype=np.float64)
            rows = rows.reshape(count, width + 1)
        except (IndexError, ValueError):
            raise InputError(path, f"malformed {keyword} section") from None
        return rows[:, 1:]

    vertices = block("*VERTICES", 3, 1)
    tets = block("*ELEMENTS", 4, 2).astype(np.int64) - 1
    if len(tets) == 0:
        raise InputError(path, "the file holds no tets")
    if tets.min() < 0 or tets.max() >= len(vertices):
        raise InputError(path, "tet vertex ids out of range")
    _check_finite(path, vertices)
    material = None
    for ln in lines:
        if ln.upper().startswith("ENU,"):
            rho, young, nu = (float(x) for x in ln.split(",")[1:4])
            material = {"density": rho, "E": young, "nu": nu}
    return TetMesh.oriented(vertices, tets), material


def write_veg(path: str | Path, mesh: TetMesh, material: dict | None = None) -> None:
    """Write a Vega .veg file (1-based ids; 17 significant digits, so it reads back exactly)."""
    n, z = mesh.n_vertices, mesh.n_tets
    with atomic_output(path) as tmp, open(tmp, "w") as out:
        out.write(f"# Vega mesh file.\n# {n} vertices, {z} elements\n\n*VERTICES\n{n} 3 0 0\n")
        np.savetxt(out, np.column_stack([np.arange(1, n + 1), mesh.vertices]),
                   fmt=["%d", "%.17g", "%.17g", "%.17g"])
        out.write(f"\n*ELEMENTS\nTET\n{z} 4 0\n")
        np.savetxt(out, np.column_stack([np.arange(1, z + 1), mesh.tets + 1]), fmt="%d")
        if material is not None:
            out.write(f"\n*MATERIAL defaultMaterial\nENU, {material['density']:.17g}, "
                      f"{material['E']:.17g}, {material['nu']:.17g}\n\n"
                      "*REGION\nallElements, defaultMaterial\n")


def read_tetmesh(path: str | Path) -> TetMesh:
    """A positively oriented TetMesh from .vtu, .msh, .mesh or .veg; vertex order kept.

    Only the tetra cells are used (the triangles of a .mesh or .msh are ignored).
    """
    path = existing_file(path)
    if mesh_kind(path) != "tets":
        raise InputError(path, "not a tet mesh format")
    if path.suffix.lower() == ".veg":
        return read_veg(path)[0]
    # heavy (meshio): loaded when a tet-mesh file is read or written
    import meshio

    try:
        # The format's own reader: meshio.read prints and calls sys.exit on a bad file.
        reader = getattr(meshio, _MESHIO_FORMATS[path.suffix.lower()][0]).read
        m = reader(str(path))
    except Exception as exc:  # meshio raises ReadError, ValueError, ... on bad files
        raise InputError(path, f"cannot read as a tet mesh ({type(exc).__name__}: {exc})") from None
    blocks = [c.data for c in m.cells if c.type == "tetra"]
    if not blocks or sum(len(b) for b in blocks) == 0:
        raise InputError(path, "the file holds no tets")
    vertices = np.asarray(m.points, dtype=np.float64)[:, :3]
    _check_finite(path, vertices)
    try:
        return TetMesh.oriented(vertices, np.concatenate(blocks))
    except (ValueError, IndexError):  # connectivity that names missing vertices
        raise InputError(path, "tet vertex ids out of range") from None


def read_point_data(path: str | Path, name: str) -> np.ndarray | None:
    """The point data array ``name`` (N, ...) of a .vtu file, None where it has none."""
    # heavy (meshio): imported when a tet file is read
    import meshio

    path = existing_file(path)
    try:
        m = meshio.vtu.read(str(path))
    except Exception as exc:  # meshio raises ReadError, ValueError, ... on bad files
        raise InputError(path, f"cannot read as a tet mesh ({type(exc).__name__}: {exc})") from None
    return np.asarray(m.point_data[name]) if name in m.point_data else None


def write_tetmesh(path: str | Path, mesh: TetMesh, cell_data: dict | None = None,
                  point_data: dict | None = None) -> None:
    """Write a tet mesh as .vtu, .msh (gmsh 2.2), .mesh (MEDIT) or .veg by suffix.

    cell_data maps names to arrays (Z, ...) and point_data to arrays (N, ...);
    .veg and .mesh hold no data.
    """
    # heavy (meshio): loaded when a tet-mesh file is read or written
    import meshio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".veg":
        return write_veg(path, mesh)
    if suffix not in _MESHIO_FORMATS:
        raise InputError(path, f"tet meshes are written as {', '.join(_MESHIO_FORMATS)} or .veg")
    out = meshio.Mesh(mesh.vertices, [("tetra", mesh.tets)],
                      cell_data={k: [np.asarray(v)] for k, v in (cell_data or {}).items()},
                      point_data={k: np.asarray(v) for k, v in (point_data or {}).items()})
    with atomic_output(path) as tmp:
        meshio.write(tmp, out, file_format=_MESHIO_FORMATS[suffix][1])


def write_vtu(path: str | Path, mesh: TetMesh, cell_data: dict | None = None,
              point_data: dict | None = None) -> None:
    """Write a .vtu tet mesh with optional cell data (Z, ...) (e.g. ``von_mises`` [Pa]) and
    point data (N, ...)."""
    if Path(path).suffix.lower() != ".vtu":
        raise InputError(path, "expected a .vtu file name")
    write_tetmesh(path, mesh, cell_data, point_data)
