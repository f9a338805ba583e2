"""Shaded RGB and mask images of triangle meshes: a vectorized numpy z-buffer rasterizer.

The camera (SPEC section 4, metric 4) is orthographic and looks along +y: image
columns run along +x, image rows down along -z, and depth is y (the camera sits
at y = -infinity, so smaller y is nearer).  :func:`frame_camera` frames a box
(the target shape's bounding box): the frame is the square centred on the box's
x-z centre whose half width is (1 + margin) times half the longer of its x and z
extents.  The same camera renders the target and the simulated static shapes, so
the images are comparable pixel for pixel; a normalized shape (longest side 1 m)
is framed at about 1.1 m.  Pixels are square; pixel (i, j) samples the point at
its centre, without anti-aliasing.

Shading is flat Lambert with one directional light and an ambient term, two-sided
(|n . l|) so that open surfaces with inconsistent normals still render; the
background is white.  Images are float (H, W, 3) in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSettings:
    """How the default camera frames and shades a shape."""

    margin: float = 0.1
    """Frame half width = (1 + margin) x half the longer x or z extent of the framed box (fraction)."""
    light: tuple[float, float, float] = (-0.4, -1.0, 0.6)
    """Direction towards the directional light (any length; normalized when used)."""
    ambient: float = 0.25
    """Ambient intensity in [0, 1]."""
    diffuse: float = 0.7
    """Diffuse (Lambert) intensity in [0, 1]; ambient + diffuse <= 1 keeps shades below white."""


@dataclass(frozen=True)
class Camera:
    """An orthographic camera looking along +y at the square frame it covers."""

    center: tuple[float, float]
    """Frame centre (x, z) [m]."""
    half_width: float
    """Half the side of the square frame [m]."""
    light: tuple[float, float, float] = CameraSettings.light
    """Direction towards the light."""
    ambient: float = CameraSettings.ambient
    """Ambient intensity in [0, 1]."""
    diffuse: float = CameraSettings.diffuse
    """Diffuse intensity in [0, 1]."""


#: Candidate (triangle, pixel) pairs rasterized per batch (bounds memory to ~100 MB).
_BATCH = 1 << 22


def frame_camera(vertices: np.ndarray, settings: CameraSettings = CameraSettings()) -> Camera:
    """The camera framing the bounding box of ``vertices`` (N, 3) [m] (see module docstring)."""
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    half = 0.5 * max(hi[0] - lo[0], hi[2] - lo[2]) * (1.0 + settings.margin)
    if not half > 0:
        raise ValueError("cannot frame a shape with no extent in x or z")
    return Camera(center=(float((lo[0] + hi[0]) / 2), float((lo[2] + hi[2]) / 2)),
                  half_width=float(half), light=settings.light, ambient=settings.ambient,
                  diffuse=settings.diffuse)


def render(vertices: np.ndarray, faces: np.ndarray, camera: Camera, size: int):
    """Render triangles with the camera into a size x size image.

    vertices: (N, 3) [m]; faces: (F, 3) int.  Returns ``(rgb, mask)``: rgb
    (size, size, 3) float in [0, 1] on a white background, mask (size, size)
    bool where a triangle covers the pixel centre.
    """
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]  # (F, 3, 3)
    pix = 2.0 * camera.half_width / size
    u = (p[..., 0] - camera.center[0] + camera.half_width) / pix  # column coordinate (F, 3)
    v = (camera.center[1] + camera.half_width - p[..., 2]) / pix  # row coordinate (F, 3)
    depth = p[..., 1]
    area2 = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0])
    col0 = np.clip(np.ceil(u.min(axis=1) - 0.5), 0, size).astype(np.int64)
    col1 = np.clip(np.floor(u.max(axis=1) - 0.5), -1, size - 1).astype(np.int64)
    row0 = np.clip(np.ceil(v.min(axis=1) - 0.5), 0, size).astype(np.int64)
    row1 = np.clip(np.floor(v.max(axis=1) - 0.5), -1, size - 1).astype(np.int64)
    width = np.maximum(col1 - col0 + 1, 0)
    counts = width * np.maximum(row1 - row0 + 1, 0)
    counts[np.abs(area2) < 1e-12] = 0  # degenerate in the image plane: covers no pixel centre
    live = np.nonzero(counts)[0]

    zbuf = np.full(size * size, np.inf)
    pix_all, depth_all, face_all = [], [], []
    ends = np.cumsum(counts[live])
    starts = np.searchsorted(ends, np.arange(0, ends[-1] if len(ends) else 0, _BATCH), side="right")
    for lo_i, hi_i in zip(starts, np.append(starts[1:], len(live))):
        f = live[lo_i:hi_i]
        if not len(f):
            continue
        n = counts[f]
        face = np.repeat(f, n)
        local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        col = col0[face] + local % width[face]
        row = row0[face] + local // width[face]
        pu, pv = col + 0.5, row + 0.5
        uf, vf = u[face], v[face]
        # Barycentric coordinates from the edge functions of the two opposite vertices.
        w0 = ((uf[:, 1] - pu) * (vf[:, 2] - pv) - (uf[:, 2] - pu) * (vf[:, 1] - pv)) / area2[face]
        w1 = ((uf[:, 2] - pu) * (vf[:, 0] - pv) - (uf[:, 0] - pu) * (vf[:, 2] - pv)) / area2[face]
        w2 = 1.0 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        d = np.einsum("ij,ij->i", np.stack([w0, w1, w2], axis=1)[inside], depth[face[inside]])
        flat = row[inside] * size + col[inside]
        np.minimum.at(zbuf, flat, d)
        pix_all.append(flat)
        depth_all.append(d)
        face_all.append(face[inside])

    face_id = np.full(size * size, -1, dtype=np.int64)
    if pix_all:
        flat, d, face = (np.concatenate(a) for a in (pix_all, depth_all, face_all))
        nearest = d == zbuf[flat]
        face_id[flat[nearest]] = face[nearest]
    mask = face_id >= 0

    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    light = np.asarray(camera.light, dtype=np.float64)
    light /= np.linalg.norm(light)
    shade = np.clip(camera.ambient + camera.diffuse * np.abs(normals @ light), 0.0, 1.0)
    rgb = np.ones((size * size, 3))
    rgb[mask] = shade[face_id[mask], None]
    return rgb.reshape(size, size, 3), mask.reshape(size, size)
