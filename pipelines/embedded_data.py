"""The embedded default data: small baseline-like shapes that the project generates itself.

``python -m pipelines.embedded_data`` rebuilds ``pipelines/data/`` (surface meshes and target
pictures) and ``data_manifest.yaml`` at the repository root; the files are committed, so the
README's first command needs no download.  The shapes imitate the failure cases of
single-image reconstructions (the paper's Figure 1 and Table 1 categories), each built from
trimesh primitives in the same units as the normalized output (longest side 1):

- ``plant``: a pot, a thin stem and three leaf slabs that droop under gravity;
- ``giraffe``: a body on four legs with a long, thin, forward-leaning neck and a head
  (stored y-up, to exercise the manifest's ``up``);
- ``leaning_figure``: a top-heavy character whose head overhangs its feet, so it topples;
- ``mushroom``: a wide cap on a thin stalk;
- ``chair_fragments``: a chair with small detached fragments floating around it, as
  marching-cubes outputs often have (counted by ``n_components``; the tetrahedralize stage
  keeps the largest component).

Overlapping primitives are merged into one closed surface by the project's deterministic
mesher (physcomp.mesh.tetrahedralize with the gmsh mesher and no fTetWild fallback: the
winding-number isosurface of the primitives' union, remeshed by MMG, filled by gmsh) and its
boundary kept, so that every shape except the fragments is one connected component, as a
reconstruction's output is; regenerating gives byte-identical files.  The target pictures
(what the reconstruction method was given) are renders of the intended shape, without
fragments, with physcomp.metrics.render on a white background.

The manifest takes the defaults users get: the 5 cm size, the material rule (E 5e4 or 5e5
per shape), the fast profile.  At 5 cm and E 5e4 the leaves, the mushroom's cap and the
giraffe's neck sag visibly, and the leaning figure stands as designed (its centre of mass
inside its base by more than the 1 mm safe margin) but bends further forward under its own
weight until it topples: the optimized rest shape is what brings it back to standing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Side of the target pictures [pixels] (the evaluate stage resizes them).
IMAGE_SIZE = 256
#: Mesh-resolution profile (configs/tetrahedralize.yaml) of the mesher that merges primitives.
MERGE_RESOLUTION = "paper"
#: Depth of the bottom clipped flat after merging, in the units of the shapes (longest side
#: about 1) [-]: the isosurface of the union roughens and rounds the primitives' flat soles
#: by up to a grid cell (1/256), and the shapes are meant to rest on flat feet.
FLAT_BASE = 0.006
#: Entries of the manifest: (id, method, shape builder name, up axis of the stored file).
ENTRIES = (
    ("plant_wonder3d", "Wonder3D", "plant", "z"),
    ("mushroom_wonder3d", "Wonder3D", "mushroom", "z"),
    ("giraffe_lgm", "LGM", "giraffe", "y"),
    ("chair_fragments_lgm", "LGM", "chair_fragments", "z"),
    ("leaning_figure_triposr", "TripoSR", "leaning_figure", "z"),
)

#: Forward lean of the leaning figure's body from the vertical [deg].
LEAN_DEG = 26.0
#: Radius of the leaning figure's body, in the units of the shapes [-].
BODY_RADIUS = 0.093

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"


def _move(mesh, translate=(0.0, 0.0, 0.0), angle_deg: float = 0.0, axis=(0.0, 0.0, 1.0)):
    """``mesh`` rotated about ``axis`` through the origin by ``angle_deg``, then translated."""
    # heavy (trimesh): loaded when used
    from trimesh.transformations import rotation_matrix, translation_matrix

    mesh.apply_transform(translation_matrix(translate) @ rotation_matrix(np.radians(angle_deg),
                                                                         axis))
    return mesh


def _rod(start, end, radius: float, sections: int = 12):
    """A closed cylinder from point ``start`` to point ``end``."""
    # heavy (trimesh): loaded when used
    from trimesh.creation import cylinder

    return cylinder(radius=radius, segment=np.array([start, end], dtype=float), sections=sections)


def plant() -> tuple[list, list]:
    # heavy (trimesh): loaded when used
    from trimesh.creation import box, cylinder

    parts = [cylinder(radius=0.22, height=0.3, sections=24).apply_translation([0, 0, 0.15]),
             _rod([0, 0, 0.25], [0, 0, 0.9], 0.1, 16)]
    for angle, height in ((0, 0.5), (120, 0.63), (240, 0.76)):
        leaf = _move(box([0.36, 0.14, 0.07]), (0.26, 0, 0), -8, (0, 1, 0))
        parts.append(_move(leaf, (0, 0, height), angle))
    return parts, []


def mushroom() -> tuple[list, list]:
    # heavy (trimesh): loaded when used
    from trimesh.creation import icosphere

    cap = icosphere(subdivisions=3, radius=1.0)
    cap.apply_scale([0.5, 0.5, 0.05])
    return [_rod([0, 0, 0], [0, 0, 0.42], 0.16, 20), cap.apply_translation([0, 0, 0.42])], []


def giraffe() -> tuple[list, list]:
    # heavy (trimesh): loaded when used
    from trimesh.creation import box

    parts = [box([0.45, 0.22, 0.2]).apply_translation([0, 0, 0.45])]
    parts += [_rod([x, y, 0], [x, y, 0.4], 0.06) for x in (-0.17, 0.17) for y in (-0.05, 0.05)]
    lean = np.radians(40)
    neck_top = np.array([0.2 + 0.45 * np.sin(lean), 0, 0.5 + 0.45 * np.cos(lean)])
    parts.append(_rod([0.17, 0, 0.5], neck_top, 0.05))
    parts.append(box([0.2, 0.09, 0.09]).apply_translation(neck_top + [0.06, 0, 0.02]))
    return parts, []


def leaning_figure() -> tuple[list, list]:
    """Feet, a slender body leaning forward (+x) and a head: its centre of mass lies inside
    the feet's footprint, but the body is a cantilever that bends further forward under its
    own weight (and the head's).  The feet are taller than the 5 mm attachment band."""
    # heavy (trimesh): loaded when used
    from trimesh.creation import box, icosphere

    lean, radius, length = np.radians(LEAN_DEG), BODY_RADIUS, 0.62
    hip = np.array([-0.06, 0, 0.12])
    neck = hip + length * np.array([np.sin(lean), 0, np.cos(lean)])
    parts = [box([0.32, 0.3, 0.14]).apply_translation([0, 0, 0.07]), _rod(hip, neck, radius, 20),
             icosphere(subdivisions=2, radius=0.15).apply_translation(neck + [0.05, 0, 0.08])]
    return parts, []


def chair_fragments() -> tuple[list, list]:
    # heavy (trimesh): loaded when used
    from trimesh.creation import box, icosphere

    parts = [box([0.5, 0.5, 0.06]).apply_translation([0, 0, 0.45])]
    parts += [_rod([x, y, 0], [x, y, 0.44], 0.045) for x in (-0.2, 0.2) for y in (-0.2, 0.2)]
    # A thin, reclined back: it bends further back under its own weight.
    back = _move(box([0.5, 0.05, 0.42]), (0, 0, 0.2), -16, (1, 0, 0))
    parts.append(back.apply_translation([0, 0.2, 0.45]))
    fragments = [icosphere(subdivisions=1, radius=r).apply_translation(c) for r, c in (
        (0.04, [0.33, 0.1, 0.8]), (0.03, [-0.35, -0.2, 0.6]), (0.025, [0.1, -0.34, 0.2]))]
    fragments.append(box([0.06, 0.05, 0.04]).apply_translation([-0.15, 0.0, 1.0]))
    # Turned so that the camera (looking along +y) sees the chair from the side.
    return [_move(p, angle_deg=-70) for p in parts], [_move(f, angle_deg=-70) for f in fragments]


SHAPES = {f.__name__: f for f in (plant, mushroom, giraffe, leaning_figure, chair_fragments)}


def merge_primitives(parts: list):
    """One closed surface (trimesh.Trimesh) of the union of overlapping primitives, by the
    deterministic mesher (no fTetWild fallback: a failure is an error, not a random mesh)."""
    # heavy (trimesh): loaded when used
    import trimesh

    from physcomp.mesh.surface import flatten_base
    from physcomp.mesh.tetrahedralize import load_profile, tetrahedralize_surface

    soup = trimesh.util.concatenate(parts)
    settings = load_profile(MERGE_RESOLUTION, {"mesher": "gmsh", "fallback": False,
                                               "num_threads": 1})
    mesh, _ = tetrahedralize_surface(np.asarray(soup.vertices), np.asarray(soup.faces),
                                     settings, size_m=None, keep_all_components=True)
    used, faces = np.unique(mesh.boundary_faces(), return_inverse=True)
    vertices = flatten_base(mesh.vertices[used], FLAT_BASE)
    return trimesh.Trimesh(vertices, faces.reshape(-1, 3), process=True)


def target_picture(mesh) -> np.ndarray:
    """A (IMAGE_SIZE, IMAGE_SIZE, 3) uint8 render of the intended shape (z-up)."""
    # heavy (physcomp.metrics.render: the mesher or solver stack): imported when used
    from physcomp.metrics.render import frame_camera, render

    rgb, _ = render(mesh.vertices, mesh.faces, frame_camera(mesh.vertices), IMAGE_SIZE)
    return np.round(rgb * 255).astype(np.uint8)


def write_entry(entry: tuple, data: Path = DATA) -> tuple[Path, Path]:
    """Write one entry of :data:`ENTRIES`: its shape (``meshes/<id>.obj``, stored with its
    ``up`` axis) and its picture (``images/<id>.png``); returns both paths."""
    # heavy (trimesh): loaded when used
    import trimesh
    from PIL import Image

    from physcomp.mesh.surface import UP_ROTATIONS

    entry_id, _, shape, up = entry
    (data / "meshes").mkdir(parents=True, exist_ok=True)
    (data / "images").mkdir(parents=True, exist_ok=True)
    parts, fragments = SHAPES[shape]()
    body = merge_primitives(parts)
    picture = data / "images" / f"{entry_id}.png"
    Image.fromarray(target_picture(body)).save(picture, optimize=True)
    output = trimesh.util.concatenate([body, *fragments]) if fragments else body
    # Store the file with `up` as its up axis: undo the rotation taking `up` to +z.
    output.vertices = output.vertices @ UP_ROTATIONS[up]
    mesh_path = data / "meshes" / f"{entry_id}.obj"
    output.export(mesh_path, digits=4)
    return mesh_path, picture


def manifest_text(data: Path = DATA, manifest: Path = REPO / "data_manifest.yaml") -> str:
    """The manifest of the entries in ``data``, at the defaults users get (the size, the
    material rule's candidates), with the fast profile."""
    # heavy (physcomp.inverse.material_rule: the mesher or solver stack): imported when used
    from physcomp.inverse.material_rule import DEFAULT_CANDIDATES
    from physcomp.settings import field_default
    from pipelines.config import PipelineSettings

    candidates = ", ".join(f"{E:.1e}" for E in DEFAULT_CANDIDATES)
    lines = ["# The embedded default data (generated by `python -m pipelines.embedded_data`).",
             "defaults:",
             f"  material: {{E: [{candidates}], nu: 0.45, rho: 1000}}   # the material rule",
             f"  size_m: {field_default(PipelineSettings, 'size_m')}",
             "  profile: fast",
             "  task: both",
             "entries:"]
    rel = data.relative_to(manifest.parent)
    for entry_id, method, _, up in ENTRIES:
        lines += [f"  - id: {entry_id}", f"    method: {method}",
                  f"    path: {rel / 'meshes' / f'{entry_id}.obj'}",
                  f"    image: {rel / 'images' / f'{entry_id}.png'}"]
        if up != "z":
            lines.append(f"    up: {up}")
    return "\n".join(lines) + "\n"


def generate(data: Path = DATA, manifest: Path = REPO / "data_manifest.yaml") -> list[Path]:
    """Write every shape, its picture and the manifest; returns the written paths."""
    written = [path for entry in ENTRIES for path in write_entry(entry, data)]
    manifest.write_text(manifest_text(data, manifest))
    return written + [manifest]


if __name__ == "__main__":
    for path in generate():
        print(f"{path.relative_to(REPO)}  {path.stat().st_size / 1024:.0f} KB")
