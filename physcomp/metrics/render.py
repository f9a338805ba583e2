"""Shaded RGB and mask images of triangle meshes: a vectorized numpy z-buffer rasterizer.

The camera (SPEC section 4, metric 4) is orthographic, or perspective at a given distance.  Its
view is given by an azimuth and an elevation in degrees (:func:`view_basis`): the camera sits in
the direction (sin az cos el, -cos az cos el, sin el) from the object and looks back at it, with
the image's up as close to +z as the view allows.  The default view (0, 0) looks along +y: image
columns run along +x, image rows down along -z, and depth is y.  Positive azimuths turn the camera
counter-clockwise about +z seen from above (az 90: the camera on +x looking along -x, image
columns along +y); positive elevations raise it (el 90 would look straight down, and is excluded).
:func:`frame_camera` frames a shape in a view: the frame is the square centred on the box that
bounds the shape's projection, whose half width is (1 + margin) times half the box's longer side.
A perspective camera looks at the centre of the shape's bounding box from a distance in longest
sides of the box, and scales the image-plane coordinates about that centre by
d / (d + depth offset) (:meth:`Camera.project`).
The same camera renders the target and the simulated static shapes, so the images are comparable
pixel for pixel.  Pixels are square; pixel (i, j) samples the point at its centre, without
anti-aliasing.

Shading is flat Lambert with one directional light, fixed to the camera, and an ambient term,
two-sided (|n . l|) so that open surfaces with inconsistent normals still render; the background
is white.  A shape with vertex colours (a coloured input's, carried by the tet mesh) is drawn
with the same shading factor times its colour, interpolated across each face; one without is
grey (colour 1).  Images are float (H, W, 3) in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from physcomp.errors import InvalidValue
# the camera's settings (light, for the command line), here beside the renderer that uses them
from physcomp.metrics.settings import CameraSettings


@dataclass(frozen=True)
class Camera:
    """A camera looking at the square frame it covers (see the module docstring)."""

    center: tuple[float, float]
    """Frame centre in the image plane (along image right, along image up) [m]; (x, z) in the
    default view."""
    half_width: float
    """Half the side of the square frame [m] (for a perspective camera: at the pivot's depth)."""
    light: tuple[float, float, float] = CameraSettings.light
    """Direction towards the light in the camera's frame (CameraSettings.light)."""
    ambient: float = CameraSettings.ambient
    """Ambient intensity in [0, 1]."""
    diffuse: float = CameraSettings.diffuse
    """Diffuse intensity in [0, 1]."""
    azimuth_deg: float = 0.0
    """Azimuth of the view [deg] (module docstring)."""
    elevation_deg: float = 0.0
    """Elevation of the view [deg], in (-90, 90)."""
    distance_m: float | None = None
    """Distance of a perspective camera's eye from the pivot [m]; None: orthographic."""
    pivot: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The point a perspective camera looks at [m] (the framed shape's bounding-box centre)."""

    def basis(self) -> np.ndarray:
        """:func:`view_basis` of this camera's view, (3, 3)."""
        return view_basis(self.azimuth_deg, self.elevation_deg)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Image-plane coordinates (right, up) [m] and depth [m] (..., 3) of points (..., 3).

        Orthographic: the coordinates along the basis.  Perspective: right and up scaled by
        d / (d + depth - pivot depth), so that the pivot's depth plane keeps its scale.
        """
        q = np.asarray(points, dtype=np.float64) @ self.basis().T
        if self.distance_m is None:
            return q
        c = np.asarray(self.pivot, dtype=np.float64) @ self.basis().T
        scale = self.distance_m / np.maximum(self.distance_m + q[..., 2] - c[2],
                                             1e-3 * self.distance_m)
        q[..., :2] = c[:2] + (q[..., :2] - c[:2]) * scale[..., None]
        return q


#: Candidate (triangle, pixel) pairs rasterized per batch (bounds the working memory to ~150 MB).
_BATCH = 1 << 20


def view_basis(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Rows: image right, image up and viewing direction (3, 3), unit vectors, of a view [deg]."""
    if not -90.0 < elevation_deg < 90.0:
        raise InvalidValue(f"view elevation must lie strictly between -90 and 90 degrees, "
                         f"got {elevation_deg}")
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    forward = -np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
    right = np.array([np.cos(az), np.sin(az), 0.0])  # = forward x z, normalized
    return np.stack([right, np.cross(right, forward), forward])


def frame_camera(vertices: np.ndarray, settings: CameraSettings = CameraSettings(),
                 azimuth_deg: float = 0.0, elevation_deg: float = 0.0,
                 distance: float | None = None) -> Camera:
    """The camera of a view framing the projection of ``vertices`` (N, 3) [m] (module docstring).

    distance: a perspective camera's distance from the vertices' bounding-box centre, in
    longest sides of the box (at least 1, so that the whole shape lies in front of the eye);
    None: orthographic.
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    distance_m = None
    if distance is not None:
        if not distance >= 1.0:
            raise InvalidValue(f"camera distance must be at least 1 longest side, got {distance}")
        distance_m = float(distance * (hi - lo).max())
    camera = Camera(center=(0.0, 0.0), half_width=1.0, azimuth_deg=float(azimuth_deg),
                    elevation_deg=float(elevation_deg), distance_m=distance_m,
                    pivot=tuple(float(c) for c in (lo + hi) / 2))
    uv = camera.project(v)[:, :2]
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    half = 0.5 * float((hi - lo).max()) * (1.0 + settings.margin)
    if not half > 0:
        raise InvalidValue("cannot frame a shape with no extent in the image plane")
    return replace(camera, center=(float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)),
                   half_width=half, light=settings.light, ambient=settings.ambient,
                   diffuse=settings.diffuse)


def _corners(op, a: np.ndarray) -> np.ndarray:
    """op (np.minimum or np.maximum) over the 3 corners of a (F, 3): several times faster than
    a.min(axis=1) over so short an axis."""
    return op(op(a[:, 0], a[:, 1]), a[:, 2])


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

    col0 = np.clip(np.ceil(_corners(np.minimum, u) - 0.5), 0, size).astype(np.int64)
    col1 = np.clip(np.floor(_corners(np.maximum, u) - 0.5), -1, size - 1).astype(np.int64)
    row0 = np.clip(np.ceil(_corners(np.minimum, v) - 0.5), 0, size).astype(np.int64)
    row1 = np.clip(np.floor(_corners(np.maximum, v) - 0.5), -1, size - 1).astype(np.int64)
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


def _face_ids(vertices: np.ndarray, faces: np.ndarray, camera: Camera, size: int) -> np.ndarray:
    """The nearest face per pixel (size * size,) int, -1 for the background."""
    faces = np.asarray(faces, dtype=np.int64)
    q = camera.project(vertices)[faces]  # (F, 3, 3): (right, up, depth) of the corners
    pix = 2.0 * camera.half_width / size
    u = (q[..., 0] - camera.center[0] + camera.half_width) / pix  # column coordinate (F, 3)
    v = (camera.center[1] + camera.half_width - q[..., 1]) / pix  # row coordinate (F, 3)
    return _rasterize(u, v, q[..., 2], size)


def render_mask(vertices: np.ndarray, faces: np.ndarray, camera: Camera, size: int) -> np.ndarray:
    """The (size, size) bool mask of :func:`render`, without shading."""
    return (_face_ids(vertices, faces, camera, size) >= 0).reshape(size, size)


def render(vertices: np.ndarray, faces: np.ndarray, camera: Camera, size: int,
           colours: np.ndarray | None = None):
    """Render triangles with the camera into a size x size image.

    vertices: (N, 3) [m]; faces: (F, 3) int; colours: (N, 3) vertex colours in [0, 1], or
    None for grey.  Returns ``(rgb, mask)``: rgb (size, size, 3) float in [0, 1] on a white
    background, mask (size, size) bool where a triangle covers the pixel centre.  A pixel's
    value is the shading factor of its face (flat Lambert, module docstring) times its
    colour: the vertex colours interpolated at the pixel centre (barycentric in the image
    plane), or 1 without colours.
    """
    face_id = _face_ids(vertices, faces, camera, size)
    mask = face_id >= 0
    corners = np.asarray(faces, dtype=np.int64)[face_id[mask]]
    p = np.asarray(vertices, dtype=np.float64)[corners]
    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # of the visible face per pixel
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    light = np.asarray(camera.light, dtype=np.float64) @ camera.basis()[[0, 2, 1]]  # to world
    light /= np.linalg.norm(light)
    rgb = np.ones((size * size, 3))
    shade = np.clip(camera.ambient + camera.diffuse * np.abs(normals @ light), 0.0, 1.0)
    if colours is None:
        rgb[mask] = shade[:, None]
    else:
        bary = _pixel_barycentrics(camera.project(p)[..., :2], camera, size, np.nonzero(mask)[0])
        colour = np.einsum("pc,pcd->pd", bary, np.asarray(colours, dtype=np.float64)[corners])
        rgb[mask] = shade[:, None] * np.clip(colour, 0.0, 1.0)
    return rgb.reshape(size, size, 3), mask.reshape(size, size)


def _pixel_barycentrics(corners: np.ndarray, camera: Camera, size: int,
                        pixels: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (P, 3), clipped to the triangle, of the centres of the flat
    pixel indices ``pixels`` (P,) in the image-plane triangles ``corners`` (P, 3, 2) [m]."""
    pix = 2.0 * camera.half_width / size
    row, col = np.divmod(pixels, size)
    centre = np.column_stack([camera.center[0] - camera.half_width + (col + 0.5) * pix,
                              camera.center[1] + camera.half_width - (row + 0.5) * pix])
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    d = centre - corners[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) > 0, det, 1.0)
    b1 = np.clip((d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det, 0.0, 1.0)
    b2 = np.clip((e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det, 0.0, 1.0)
    total = np.maximum(b1 + b2, 1.0)
    b1, b2 = b1 / total, b2 / total
    return np.column_stack([1.0 - b1 - b2, b1, b2])
