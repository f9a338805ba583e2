"""The two bent columns of the carving's figures (docs/physics.md "Carving", issue 20), as
surfaces and a manifest at the project defaults, for `physcomp run`:

    python bench/carve_columns.py OUT && physcomp run OUT/columns.yaml -o OUT/run

* bent65: a 12 mm square column 5 cm tall, its axis bent to x = 6.5 z^2 [1/m] (box_mesh
  6 x 6 x 24): its centre of mass 0.57 mm inside its base, below the 1 mm safe margin.
* lean: the issue's acceptance column, a cylinder of radius 0.12 m and height 1.5 m
  (48 sections, subdivided twice) bent by x += 0.35 z^2 [m], normalized to 5 cm by the
  tetrahedralize stage (radius 4 mm): its centre of mass about 5 mm outside its base.
"""

from __future__ import annotations

import sys
from pathlib import Path

import trimesh

from physcomp.mesh.io import write_surface
from physcomp.mesh.tetmesh import box_mesh

MANIFEST = """defaults:
  material: {{E: [5.0e+04, 5.0e+05], nu: 0.45, rho: 1000}}
  size_m: 0.05
  profile: fast
  task: both
entries:
  - {{id: bent65, method: made, path: {out}/bent65.stl}}
  - {{id: lean, method: made, path: {out}/lean.stl}}
"""


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    box = box_mesh(6, 6, 24, (0.012, 0.012, 0.05))
    v = box.vertices.copy()
    v[:, :2] -= 0.006
    v[:, 0] += 6.5 * v[:, 2] ** 2
    write_surface(out / "bent65.stl", v, box.boundary_faces())
    c = trimesh.creation.cylinder(radius=0.12, height=1.5, sections=48).subdivide().subdivide()
    w = c.vertices.copy()
    w[:, 2] += 0.75
    w[:, 0] += 0.35 * w[:, 2] ** 2
    trimesh.Trimesh(w, c.faces).export(out / "lean.stl")
    (out / "columns.yaml").write_text(MANIFEST.format(out=out.resolve()))
    print(f"wrote bent65.stl, lean.stl, columns.yaml into {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "carve_columns"))
