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

Overlapping primitives are merged into one closed surface by tetrahedralizing their union
with fTetWild (pytetwild) and keeping the boundary, so that every shape except the fragments
is one connected component, as a reconstruction's output is.  fTetWild is not deterministic:
regenerating gives equivalent but not byte-identical files.  The target pictures (what the
reconstruction method was given) are renders of the intended shape, without fragments, with
physcomp.metrics.render on a white background.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Side of the target pictures [pixels] (the evaluate stage resizes them).
IMAGE_SIZE = 256
#: fTetWild edge length used to merge the primitives, relative to the bounding-box diagonal.
MERGE_EDGE_FAC = 0.04
#: Entries of the manifest: (id, method, shape builder name, up axis of the stored file).
ENTRIES = (
    ("plant_wonder3d", "Wonder3D", "plant", "z"),
    ("mushroom_wonder3d", "Wonder3D", "mushroom", "z"),
    ("giraffe_lgm", "LGM", "giraffe", "y"),
    ("chair_fragments_lgm", "LGM", "chair_fragments", "z"),
    ("leaning_figure_triposr", "TripoSR", "leaning_figure", "z"),
)

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"


def _move(mesh, translate=(0.0, 0.0, 0.0), angle_deg: float = 0.0, axis=(0.0, 0.0, 1.0)):
    """``mesh`` rotated about ``axis`` through the origin by ``angle_deg``, then translated."""
    from trimesh.transformations import rotation_matrix, translation_matrix

    mesh.apply_transform(translation_matrix(translate) @ rotation_matrix(np.radians(angle_deg),
                                                                         axis))
    return mesh


def _rod(start, end, radius: float, sections: int = 12):
    """A closed cylinder from point ``start`` to point ``end``."""
    from trimesh.creation import cylinder

    return cylinder(radius=radius, segment=np.array([start, end], dtype=float), sections=sections)


def plant() -> tuple[list, list]:
    from trimesh.creation import box, cylinder

    parts = [cylinder(radius=0.22, height=0.3, sections=24).apply_translation([0, 0, 0.15]),
             _rod([0, 0, 0.25], [0, 0, 0.9], 0.1, 16)]
    for angle, height in ((0, 0.5), (120, 0.63), (240, 0.76)):
        leaf = _move(box([0.36, 0.14, 0.07]), (0.26, 0, 0), -8, (0, 1, 0))
        parts.append(_move(leaf, (0, 0, height), angle))
    return parts, []


def mushroom() -> tuple[list, list]:
    from trimesh.creation import icosphere

    cap = icosphere(subdivisions=3, radius=1.0)
    cap.apply_scale([0.5, 0.5, 0.08])
    return [_rod([0, 0, 0], [0, 0, 0.42], 0.16, 20), cap.apply_translation([0, 0, 0.42])], []


def giraffe() -> tuple[list, list]:
    from trimesh.creation import box

    parts = [box([0.45, 0.22, 0.2]).apply_translation([0, 0, 0.45])]
    parts += [_rod([x, y, 0], [x, y, 0.4], 0.06) for x in (-0.17, 0.17) for y in (-0.05, 0.05)]
    lean = np.radians(40)
    neck_top = np.array([0.2 + 0.45 * np.sin(lean), 0, 0.5 + 0.45 * np.cos(lean)])
    parts.append(_rod([0.17, 0, 0.5], neck_top, 0.05))
    parts.append(box([0.2, 0.09, 0.09]).apply_translation(neck_top + [0.06, 0, 0.02]))
    return parts, []


def leaning_figure() -> tuple[list, list]:
    from trimesh.creation import box, icosphere

    lean, radius = np.radians(25), 0.17
    # The body starts high enough that the feet are the lowest part (the ground attachment).
    hip = np.array([0.0, 0, 0.05 + radius * np.sin(lean)])
    neck = hip + 0.5 * np.array([np.sin(lean), 0, np.cos(lean)])
    parts = [box([0.3, 0.3, 0.1]).apply_translation([0, 0, 0.05]), _rod(hip, neck, radius, 20),
             icosphere(subdivisions=2, radius=0.2).apply_translation(neck + [0.1, 0, 0.12])]
    return parts, []


def chair_fragments() -> tuple[list, list]:
    from trimesh.creation import box, icosphere

    parts = [box([0.5, 0.5, 0.06]).apply_translation([0, 0, 0.45])]
    parts += [_rod([x, y, 0], [x, y, 0.44], 0.055) for x in (-0.2, 0.2) for y in (-0.2, 0.2)]
    back = _move(box([0.5, 0.09, 0.42]), (0, 0, 0.2), -10, (1, 0, 0))
    parts.append(back.apply_translation([0, 0.2, 0.45]))
    fragments = [icosphere(subdivisions=1, radius=r).apply_translation(c) for r, c in (
        (0.04, [0.33, 0.1, 0.8]), (0.03, [-0.35, -0.2, 0.6]), (0.025, [0.1, -0.34, 0.2]))]
    fragments.append(box([0.06, 0.05, 0.04]).apply_translation([-0.15, 0.0, 1.0]))
    # Turned so that the camera (looking along +y) sees the chair from the side.
    return [_move(p, angle_deg=-70) for p in parts], [_move(f, angle_deg=-70) for f in fragments]


SHAPES = {f.__name__: f for f in (plant, mushroom, giraffe, leaning_figure, chair_fragments)}


def merge_primitives(parts: list):
    """One closed surface (trimesh.Trimesh) of the union of overlapping primitives."""
    import pytetwild
    import trimesh

    from physcomp.mesh.tetmesh import boundary_faces, orient_positive

    soup = trimesh.util.concatenate(parts)
    vertices, tets = pytetwild.tetrahedralize(soup.vertices, soup.faces.astype(np.int32),
                                              edge_length_fac=MERGE_EDGE_FAC)
    faces = boundary_faces(orient_positive(vertices, tets.astype(np.int64)))
    used, faces = np.unique(faces, return_inverse=True)
    return trimesh.Trimesh(vertices[used], faces.reshape(-1, 3), process=True)


def target_picture(mesh) -> np.ndarray:
    """A (IMAGE_SIZE, IMAGE_SIZE, 3) uint8 render of the intended shape (z-up)."""
    from physcomp.metrics.render import frame_camera, render

    rgb, _ = render(mesh.vertices, mesh.faces, frame_camera(mesh.vertices), IMAGE_SIZE)
    return np.round(rgb * 255).astype(np.uint8)


def generate(data: Path = DATA, manifest: Path = REPO / "data_manifest.yaml") -> list[Path]:
    """Write every shape (``meshes/<id>.obj``), its picture (``images/<id>.png``) and the
    manifest; returns the written paths."""
    import trimesh
    from PIL import Image

    from physcomp.mesh.surface import UP_ROTATIONS

    (data / "meshes").mkdir(parents=True, exist_ok=True)
    (data / "images").mkdir(parents=True, exist_ok=True)
    written = []
    lines = ["# The embedded default data (generated by `python -m pipelines.embedded_data`).",
             "defaults:",
             "  material: {E: 5.0e+5, nu: 0.45, rho: 1000}",
             "  size_m: 1.0",
             "  profile: fast",
             "  task: both",
             "entries:"]
    for entry_id, method, shape, up in ENTRIES:
        parts, fragments = SHAPES[shape]()
        body = merge_primitives(parts)
        picture = Path("images") / f"{entry_id}.png"
        Image.fromarray(target_picture(body)).save(data / picture, optimize=True)
        output = trimesh.util.concatenate([body, *fragments]) if fragments else body
        # Store the file with `up` as its up axis: undo the rotation taking `up` to +z.
        output.vertices = output.vertices @ UP_ROTATIONS[up]
        mesh_path = Path("meshes") / f"{entry_id}.obj"
        output.export(data / mesh_path, digits=5)
        written += [data / mesh_path, data / picture]
        rel = data.relative_to(manifest.parent)
        lines += [f"  - id: {entry_id}", f"    method: {method}", f"    path: {rel / mesh_path}",
                  f"    image: {rel / picture}"]
        if up != "z":
            lines.append(f"    up: {up}")
    manifest.write_text("\n".join(lines) + "\n")
    return written + [manifest]


if __name__ == "__main__":
    for path in generate():
        print(f"{path.relative_to(REPO)}  {path.stat().st_size / 1024:.0f} KB")
