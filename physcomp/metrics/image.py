"""Image L1 (SPEC section 4, metric 4) and reading target pictures.

Images are float arrays (H, W, 3) with values in [0, 1] on a white background.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import ndimage

from physcomp.errors import InputError


def image_l1(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference over all pixels and channels of two (H, W, 3) images in [0, 1]."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"image shapes differ: {a.shape} vs {b.shape}")
    return float(np.abs(a - b).mean())


def foreground_mask(rgba: np.ndarray, background_tol: float) -> np.ndarray:
    """Foreground (H, W) bool of a picture (H, W, 3 or 4) in [0, 1].

    With an alpha channel the foreground is alpha > 0.5.  Otherwise the
    background colour is the median of the border pixels, and the background is
    the pixels within background_tol of it (every channel) that are connected
    (4-neighbours) to the border; so object parts of the background's colour
    inside the silhouette stay foreground.
    """
    if rgba.shape[2] == 4:
        return rgba[..., 3] > 0.5
    rgb = rgba[..., :3]
    border = np.concatenate([rgb[0], rgb[-1], rgb[:, 0], rgb[:, -1]])
    like_background = np.abs(rgb - np.median(border, axis=0)).max(axis=2) <= background_tol
    labels, _ = ndimage.label(like_background)
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return ~np.isin(labels, edge[edge > 0])


def load_target_image(path: str | Path, size: int, margin: float, background_tol: float) -> np.ndarray:
    """A target picture (PNG/JPG) framed like :func:`physcomp.metrics.render.frame_camera` frames a shape.

    The picture's background becomes white (:func:`foreground_mask`), and it is
    cropped to the square centred on its foreground's bounding box whose side is
    (1 + margin) times the box's longer side (padding with white), then resized
    to (size, size, 3) in [0, 1].  So the object fills the frame the same way as
    in the renders of the target geometry, wherever it sits in the picture.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as img:
            mode = "RGBA" if ("A" in img.getbands() or "transparency" in img.info) else "RGB"
            pixels = np.asarray(img.convert(mode), dtype=np.float64) / 255.0
    except (OSError, UnidentifiedImageError) as exc:
        raise InputError(path, f"cannot read image ({exc})") from None
    mask = foreground_mask(pixels, background_tol)
    if not mask.any():
        raise InputError(path, "image has no foreground (it is all background colour)")
    white = np.where(mask[..., None], pixels[..., :3], 1.0)
    rows, cols = np.nonzero(mask)
    centre = np.array([rows.min() + rows.max() + 1, cols.min() + cols.max() + 1]) / 2.0
    side = (1.0 + margin) * max(rows.max() + 1 - rows.min(), cols.max() + 1 - cols.min())
    lo = np.round(centre - side / 2).astype(int)
    n = int(round(side))
    canvas = np.ones((n, n, 3))
    src_lo = np.maximum(lo, 0)
    src_hi = np.minimum(lo + n, white.shape[:2])
    canvas[src_lo[0] - lo[0]:src_hi[0] - lo[0], src_lo[1] - lo[1]:src_hi[1] - lo[1]] = \
        white[src_lo[0]:src_hi[0], src_lo[1]:src_hi[1]]
    resized = Image.fromarray(np.round(canvas * 255).astype(np.uint8)).resize(
        (size, size), Image.Resampling.LANCZOS)
    return np.asarray(resized, dtype=np.float64) / 255.0
