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


#: Candidate (triangle, pixel) pairs rasterized per batch (bounds the working memory to ~150 MB).
_BATCH = 1 << 20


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


def _rasterize(u: np.ndarray, v: np.ndarray, depth: np.ndarray, size: int) -> np.ndarray:
    """Nearest triangle per pixel (size * size,) int, -1 where none covers the pixel centre.

    u, v: image coordinates (F, 3) of the triangle corners in pixels (column, row; pixel
    (i, j) has its centre at (j + 0.5, i + 0.5)); depth: (F, 3), nearer is smaller.  The
    candidates are the pixels of each triangle's bounding box, generated face by face, so
    every per-face quantity is spread to them with np.repeat; barycentric coordinates and
    depth are affine in the pixel position (per-face plane coefficients).
    """
    area2 = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0])
    ok = np.abs(area2) > 1e-12  # degenerate in the image plane: covers no pixel centre
    inv = np.where(ok, 1.0 / np.where(ok, area2, 1.0), 0.0)
    # w_k(pu, pv) = a_k pu + b_k pv + c_k for k = 0, 1 (edge function of the opposite edge).
    coef = []
    for i, j in ((1, 2), (2, 0)):
        coef.append(((v[:, i] - v[:, j]) * inv, (u[:, j] - u[:, i]) * inv,
                     (u[:, i] * v[:, j] - u[:, j] * v[:, i]) * inv))
    # depth = d2 + w0 (d0 - d2) + w1 (d1 - d2), affine in (pu, pv) as well.
    plane_d = [coef[0][k] * (depth[:, 0] - depth[:, 2]) + coef[1][k] * (depth[:, 1] - depth[:, 2])
               for k in range(3)]
    plane_d[2] = plane_d[2] + depth[:, 2]

    col0 = np.clip(np.ceil(u.min(axis=1) - 0.5), 0, size).astype(np.int64)
    col1 = np.clip(np.floor(u.max(axis=1) - 0.5), -1, size - 1).astype(np.int64)
    row0 = np.clip(np.ceil(v.min(axis=1) - 0.5), 0, size).astype(np.int64)
    row1 = np.clip(np.floor(v.max(axis=1) - 0.5), -1, size - 1).astype(np.int64)
    width = np.maximum(col1 - col0 + 1, 0)
    counts = np.where(ok, width * np.maximum(row1 - row0 + 1, 0), 0)
    live = np.nonzero(counts)[0]

    zbuf = np.full(size * size, np.inf)
    face_id = np.full(size * size, -1, dtype=np.int64)
    ends = np.cumsum(counts[live])
    starts = np.searchsorted(ends, np.arange(0, ends[-1] if len(ends) else 0, _BATCH), side="right")
    for lo_i, hi_i in zip(starts, np.append(starts[1:], len(live))):
        f = live[lo_i:hi_i]
        if not len(f):
            continue
        n = counts[f]

        def spread(q):
            return np.repeat(q[f], n)

        local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        w = spread(width)
        drow = local // w
        col = spread(col0) + local - drow * w
        row = spread(row0) + drow
        pu, pv = col + 0.5, row + 0.5
        w0 = spread(coef[0][0]) * pu + spread(coef[0][1]) * pv + spread(coef[0][2])
        w1 = spread(coef[1][0]) * pu + spread(coef[1][1]) * pv + spread(coef[1][2])
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w0 + w1 <= 1.0 + 1e-9)
        d = (spread(plane_d[0]) * pu + spread(plane_d[1]) * pv + spread(plane_d[2]))[inside]
        flat = (row * size + col)[inside]
        face = np.repeat(f, n)[inside]
        # Keep the nearest: a later batch's nearer candidate overwrites an earlier winner.
        np.minimum.at(zbuf, flat, d)
        nearest = d == zbuf[flat]
        face_id[flat[nearest]] = face[nearest]
    return face_id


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
    face_id = _rasterize(u, v, p[..., 1], size)
    mask = face_id >= 0

    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    light = np.asarray(camera.light, dtype=np.float64)
    light /= np.linalg.norm(light)
    shade = np.clip(camera.ambient + camera.diffuse * np.abs(normals @ light), 0.0, 1.0)
    rgb = np.ones((size * size, 3))
    rgb[mask] = shade[face_id[mask], None]
    return rgb.reshape(size, size, 3), mask.reshape(size, size)
