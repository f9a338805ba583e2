"""Surface colour of an input mesh and its transfer to other points (the tet boundary).

A :class:`SurfaceColour` is the file's own triangle surface (unwelded: a texture's seams split
vertices) with either per-vertex RGB or per-vertex texture coordinates and a texture image.
:func:`transfer_colour` gives each query point the colour of the nearest of a dense set of
samples of that surface: every triangle is subdivided into a barycentric lattice of spacing at
most ``spacing`` (a texture is sampled at every lattice point, vertex colours are interpolated
barycentrically there), and the samples are searched with a KD-tree.  So a coarse surface with
a fine texture gives its texture's colours, not only those at its few corners.

Colours are float RGB in [0, 1]; texture coordinates follow the OBJ/glTF convention of trimesh
(u along the image's columns, v up from its bottom row) and repeat outside [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.errors import InvalidValue

#: Bound on the number of surface samples: beyond it the spacing is widened to fit (memory).
MAX_SAMPLES = 2_000_000
#: Bound on the subdivision of one triangle along an edge (a huge triangle of a textured box).
MAX_SUBDIVISION = 64


@dataclass(frozen=True, eq=False)
class SurfaceColour:
    """A coloured triangle surface: vertex RGB, or texture coordinates and a texture."""

    vertices: np.ndarray
    """(N, 3) in the file's units (or, after :meth:`transformed`, in the tet mesh's) ."""
    faces: np.ndarray
    """(M, 3) int64."""
    rgb: np.ndarray | None = None
    """(N, 3) vertex colours in [0, 1], or None for a textured surface."""
    uv: np.ndarray | None = None
    """(N, 2) texture coordinates of a textured surface."""
    texture: np.ndarray | None = None
    """(H, W, 3) texture image (row 0 at the top): uint8 (0-255), or float in [0, 1]."""

    def __post_init__(self):
        if (self.rgb is None) == (self.uv is None or self.texture is None):
            raise InvalidValue("a SurfaceColour has either vertex colours or a uv texture")

    def transformed(self, rotation: np.ndarray, origin: np.ndarray, scale: float) -> SurfaceColour:
        """The same colours on the surface moved like the tetrahedralize stage moves its
        input: rows v -> (R v - origin) * scale (R (3, 3), origin (3,), scale [-])."""
        moved = (self.vertices @ np.asarray(rotation).T - origin) * scale
        return SurfaceColour(moved, self.faces, self.rgb, self.uv, self.texture)

    def samples(self, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Points (K, 3) on the surface at most ``spacing`` apart along each triangle's edges
        (module docstring) and their colours (K, 3) in [0, 1]."""
        corners = self.vertices[self.faces]                                    # (M, 3, 3)
        longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
        levels = _levels(longest, spacing)
        points, colours = [], []
        for k in np.unique(levels):
            faces = np.nonzero(levels == k)[0]
            bary = _lattice(int(k))                                            # (L, 3)
            points.append(np.einsum("lc,mcd->mld", bary, corners[faces]).reshape(-1, 3))
            colours.append(self._colour_at(faces, bary).reshape(-1, 3))
        return np.concatenate(points), np.concatenate(colours)

    def _colour_at(self, faces: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Colours (len(faces), L, 3) at the barycentric points bary (L, 3) of the faces."""
        corner_ids = self.faces[faces]
        if self.rgb is not None:
            return np.einsum("lc,mcd->mld", bary, self.rgb[corner_ids])
        uv = np.einsum("lc,mcd->mld", bary, self.uv[corner_ids])
        return sample_texture(self.texture, uv)


def _levels(longest: np.ndarray, spacing: float) -> np.ndarray:
    """Subdivisions per triangle (M,) int: its longest edge over the spacing, rounded up, widened
    so that the total stays within MAX_SAMPLES."""
    if not spacing > 0:
        raise InvalidValue(f"colour sample spacing must be positive, got {spacing}")
    levels = np.ones(len(longest), dtype=np.int64)
    for _ in range(8):
        levels = np.clip(np.ceil(longest / spacing), 1, MAX_SUBDIVISION).astype(np.int64)
        total = int(((levels + 1) * (levels + 2) // 2).sum())
        if total <= MAX_SAMPLES:
            break
        spacing *= np.sqrt(total / MAX_SAMPLES)
    return levels


def _lattice(k: int) -> np.ndarray:
    """The barycentric points (i/k, j/k, 1 - i/k - j/k), i + j <= k: ((k+1)(k+2)/2, 3)."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    a, b = i[keep] / k, j[keep] / k
    return np.column_stack([a, b, 1.0 - a - b])


def sample_texture(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples (..., 3) in [0, 1] of a texture (H, W, 3) (uint8 0-255, or float in
    [0, 1]) at texture coordinates uv (..., 2), repeating outside [0, 1]."""
    h, w = texture.shape[:2]
    uv = np.where((uv >= 0.0) & (uv <= 1.0), uv, np.mod(uv, 1.0))
    x = uv[..., 0] * (w - 1)
    y = (1.0 - uv[..., 1]) * (h - 1)
    x0 = np.clip(np.floor(x).astype(np.int64), 0, w - 1)
    y0 = np.clip(np.floor(y).astype(np.int64), 0, h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    scale = 1.0 / 255.0 if texture.dtype == np.uint8 else 1.0

    def at(rows, cols):
        return texture[rows, cols].astype(np.float64) * scale

    top = at(y0, x0) * (1 - fx) + at(y0, x1) * fx
    bottom = at(y1, x0) * (1 - fx) + at(y1, x1) * fx
    return top * (1 - fy) + bottom * fy


def transfer_colour(colour: SurfaceColour, points: np.ndarray, spacing: float) -> np.ndarray:
    """The colour (P, 3) in [0, 1] of the nearest sample of ``colour`` (samples ``spacing``
    apart, same units as the points) to each point (P, 3)."""
    # heavy (scipy.spatial): imported where needed
    from scipy.spatial import cKDTree

    where, rgb = colour.samples(spacing)
    _, nearest = cKDTree(where).query(np.asarray(points, dtype=np.float64))
    return np.clip(rgb[nearest], 0.0, 1.0)
