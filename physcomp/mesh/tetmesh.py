"""The tetrahedral mesh type and its geometry.

A :class:`TetMesh` holds vertices (N, 3) float64 in metres and tets (Z, 4) int64,
every tet positively oriented: det[X1-X0, X2-X0, X3-X0] > 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from physcomp.errors import InvalidValue
from physcomp.mesh.components import cell_components


def signed_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume of each tet (Z,) in m^3: det[X1-X0, X2-X0, X3-X0] / 6."""
    return np.linalg.det(edge_matrices(vertices, tets)) / 6.0


def edge_matrices(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Edge matrices D (Z, 3, 3) with columns X1-X0, X2-X0, X3-X0."""
    p = vertices[tets]  # (Z, 4, 3)
    return np.swapaxes(p[:, 1:, :] - p[:, :1, :], 1, 2)


def orient_positive(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Tets with the last two indices swapped where the signed volume is negative."""
    tets = np.array(tets, dtype=np.int64, copy=True)
    neg = signed_volumes(vertices, tets) < 0
    tets[neg, 2], tets[neg, 3] = tets[neg, 3].copy(), tets[neg, 2].copy()
    return tets


#: Local edges (6, 2) of a tet: the vertex pairs of its four corners.
TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])

# Local faces of a tet, ordered so that their normals point out of a positive tet.
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """Triangles (F, 3) used by exactly one tet, outward oriented for positive tets."""
    faces = tets[:, _TET_FACES].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def face_adjacency(tets: np.ndarray) -> np.ndarray:
    """Pairs (P, 2) of tet indices that share a face (each pair once, i < j)."""
    faces = np.sort(tets[:, _TET_FACES].reshape(-1, 3), axis=1)
    owner = np.repeat(np.arange(len(tets)), 4)
    order = np.lexsort(faces.T[::-1])
    faces, owner = faces[order], owner[order]
    same = np.all(faces[1:] == faces[:-1], axis=1)
    pairs = np.stack([owner[:-1][same], owner[1:][same]], axis=1)
    return np.sort(pairs, axis=1)


# The Kuhn split of a cube into 6 tets along its main diagonal, as corner numbers
# (bit 2: x, bit 1: y, bit 0: z).
_KUHN = np.array([[0, a, a | b, 7] for a, b in ((1, 2), (1, 4), (2, 1), (2, 4), (4, 1), (4, 2))])


def box_mesh(nx: int = 2, ny: int = 2, nz: int = 2, size=(1.0, 1.0, 1.0)) -> "TetMesh":
    """A box [0, sx] x [0, sy] x [0, sz] [m] of nx*ny*nz cubes, 6 tets each (Kuhn split).

    Vertices (nx+1)(ny+1)(nz+1), numbered (i (ny+1) + j) (nz+1) + k; tets cube by cube.
    """
    xs = [np.linspace(0.0, s, n + 1) for s, n in zip(size, (nx, ny, nz))]
    vertices = np.stack(np.meshgrid(*xs, indexing="ij"), axis=-1).reshape(-1, 3)
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    base = ((i * (ny + 1) + j) * (nz + 1) + k).ravel()
    bits = np.arange(8)
    corner = ((bits >> 2) & 1) * (ny + 1) * (nz + 1) + ((bits >> 1) & 1) * (nz + 1) + (bits & 1)
    tets = base[:, None, None] + corner[_KUHN][None]
    return TetMesh.oriented(vertices, tets.reshape(-1, 4))


@dataclass(frozen=True, eq=False)
class TetMesh:
    """Vertices (N, 3) float64 [m] and positively oriented tets (Z, 4) int64."""

    vertices: np.ndarray
    tets: np.ndarray

    def __post_init__(self):
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        t = np.ascontiguousarray(self.tets, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InvalidValue(f"vertices must have shape (N, 3), got {v.shape}")
        if t.ndim != 2 or t.shape[1] != 4:
            raise InvalidValue(f"tets must have shape (Z, 4), got {t.shape}")
        if len(t) and (t.min() < 0 or t.max() >= len(v)):
            raise InvalidValue("tet indices out of range")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "tets", t)

    @classmethod
    def oriented(cls, vertices: np.ndarray, tets: np.ndarray) -> "TetMesh":
        """A mesh with every tet flipped to positive orientation."""
        vertices = np.asarray(vertices, dtype=np.float64)
        return cls(vertices, orient_positive(vertices, tets))

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_tets(self) -> int:
        return len(self.tets)

    @cached_property
    def pieces(self) -> tuple[int, np.ndarray]:
        """(count, labels (Z,)) of the mesh's pieces, tets sharing a vertex
        (:func:`physcomp.mesh.components.cell_components`); computed once per mesh, which the
        static problems derived from it share."""
        return cell_components(self.tets, self.n_vertices)

    def volumes(self) -> np.ndarray:
        """Signed tet volumes (Z,) in m^3 (positive for a valid mesh)."""
        return signed_volumes(self.vertices, self.tets)

    def boundary_faces(self) -> np.ndarray:
        """Outward boundary triangles (F, 3)."""
        return boundary_faces(self.tets)

    def with_vertices(self, vertices: np.ndarray) -> "TetMesh":
        """Same connectivity, new positions (not re-oriented)."""
        return TetMesh(vertices, self.tets)
