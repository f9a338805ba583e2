"""section.png: a cut through a carved rest shape (physcomp.inverse.carve).

The vertical plane y = y of the centre of mass; every tet it crosses is drawn as its
cross-section (a triangle or a quadrilateral) in x (horizontal) and z, so the voids show as
holes in the filled solid.  The centre of mass and the support's extent along x are marked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from physcomp.mesh.io import atomic_output
from physcomp.mesh.tetmesh import TET_EDGES, TetMesh
from physcomp.metrics.stand import center_of_mass, support_polygon, tet_masses

def plane_sections(vertices: np.ndarray, tets: np.ndarray, y: float) -> list[np.ndarray]:
    """The cross-sections of the tets (Z, 4) at ``vertices`` (N, 3) [m] with the plane
    y = ``y`` [m]: one convex polygon (K, 2) in (x, z) per crossing tet, K = 3 or 4."""
    d = vertices[:, 1] - y
    sd = d[tets]
    crossing = (sd.min(axis=1) < 0) & (sd.max(axis=1) > 0)
    out = []
    for t in tets[crossing]:
        a, b = t[TET_EDGES[:, 0]], t[TET_EDGES[:, 1]]
        cut = (d[a] < 0) != (d[b] < 0)
        a, b = a[cut], b[cut]
        s = d[a] / (d[a] - d[b])
        p = vertices[a] + s[:, None] * (vertices[b] - vertices[a])
        q = p[:, [0, 2]]
        c = q.mean(axis=0)
        out.append(q[np.argsort(np.arctan2(q[:, 1] - c[1], q[:, 0] - c[0]))])
    return out


def write_section(path: str | Path, rest: TetMesh, rho: float, contact_tol: float,
                  removed_fraction: float) -> None:
    """Draw the cut of the carved rest shape ``rest`` through its centre of mass (density
    rho [kg/m^3]) into the PNG ``path``; ``removed_fraction``: the carving's volume [-]."""
    # heavy (matplotlib): imported where a picture is drawn
    import matplotlib

    matplotlib.use("Agg")
    # pyplot after the backend is set (no display)
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    com = center_of_mass(rest.vertices, rest.tets, tet_masses(rest.vertices, rest.tets, rho))
    polygons = plane_sections(rest.vertices, rest.tets, float(com[1]))
    support = support_polygon(rest.vertices, contact_tol)
    fig, ax = plt.subplots(figsize=(5, 6))
    ax.add_collection(PolyCollection([p * 1e3 for p in polygons], facecolors="0.6",
                                     edgecolors="0.45", linewidths=0.2))
    ax.plot(com[0] * 1e3, com[2] * 1e3, "r+", markersize=12, label="centre of mass")
    zmin = rest.vertices[:, 2].min() * 1e3
    ax.plot([support[:, 0].min() * 1e3, support[:, 0].max() * 1e3], [zmin, zmin], "b-", lw=3,
            label="support (x extent)")
    ax.autoscale()
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")
    ax.set_title(f"cut at y = {com[1] * 1e3:.2f} mm (centre of mass); "
                 f"{100 * removed_fraction:.1f} % carved", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
