"""Image L1 (SPEC section 4, metric 4) and reading target pictures.

Images are float arrays (H, W, 3) with values in [0, 1] on a white background.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from physcomp.errors import InputError, InvalidValue


def image_l1(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference over all pixels and channels of two (H, W, 3) images in [0, 1]."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise InvalidValue(f"image shapes differ: {a.shape} vs {b.shape}")
    return float(np.abs(a - b).mean())


def foreground_mask(rgba: np.ndarray, background_tol: float) -> np.ndarray:
    """Foreground (H, W) bool of a picture (H, W, 3 or 4) in [0, 1].

    With an alpha channel the foreground is alpha > 0.5.  Otherwise the
    background colour is the median of the border pixels, and the background is
    the pixels within background_tol of it (every channel) that are connected
    (4-neighbours) to the border; so object parts of the background's colour
    inside the silhouette stay foreground.
    """
    from scipy import ndimage  # heavy: scipy, imported where needed

    if rgba.shape[2] == 4:
        return rgba[..., 3] > 0.5
    rgb = rgba[..., :3]
    border = np.concatenate([rgb[0], rgb[-1], rgb[:, 0], rgb[:, -1]])
    like_background = np.abs(rgb - np.median(border, axis=0)).max(axis=2) <= background_tol
    labels, _ = ndimage.label(like_background)
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return ~np.isin(labels, edge[edge > 0])


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two silhouettes (H, W) bool, in [0, 1] (1 if both are empty)."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise InvalidValue(f"mask shapes differ: {a.shape} vs {b.shape}")
    union = int(np.count_nonzero(a | b))
    return float(np.count_nonzero(a & b)) / union if union else 1.0


def silhouette_l1(a: np.ndarray, b: np.ndarray) -> float:
    """Mean |a - b| of two silhouettes (H, W) bool: the fraction of pixels they disagree on."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise InvalidValue(f"mask shapes differ: {a.shape} vs {b.shape}")
    return float(np.count_nonzero(a != b)) / a.size


def silhouette(mask: np.ndarray) -> np.ndarray:
    """The mask (H, W) bool with its enclosed holes filled: what a picture's foreground can show
    (:func:`foreground_mask` keeps background seen through closed holes as foreground)."""
    from scipy import ndimage  # heavy: scipy, imported where needed

    return ndimage.binary_fill_holes(np.asarray(mask, dtype=bool))


def read_picture(path: str | Path, max_pixels: float = float("inf"),
                 min_side: int = 0) -> np.ndarray:
    """A PNG/JPG as (H, W, 3) or, with transparency, (H, W, 4) float in [0, 1].

    A picture of more than ``max_pixels`` pixels (width x height, from its header) is an
    InputError before its pixels are decoded, as is one PIL itself takes for a
    decompression bomb; a large one is reduced by the largest whole factor that keeps its
    longer side at least ``min_side`` pixels.
    """
    # heavy (Pillow): loaded when a picture is read or resized
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with warnings.catch_warnings():         # the limit below refuses such pictures
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(path)
        with img:
            width, height = img.size
            if width * height > max_pixels:
                raise InputError(path, f"picture of {width} x {height} pixels is beyond the "
                                 f"limit of {max_pixels:.3g} pixels "
                                 "(evaluate.max_picture_pixels); give a smaller picture")
            mode = "RGBA" if ("A" in img.getbands() or "transparency" in img.info) else "RGB"
            factor = max(1, max(width, height) // max(min_side, 1)) if min_side else 1
            picture = img.convert(mode)
            if factor > 1:
                picture = picture.reduce(factor)
            return np.asarray(picture, dtype=np.float64) / 255.0
    except Image.DecompressionBombError as exc:
        raise InputError(path, f"picture refused as a decompression bomb ({exc})") from None
    except (OSError, UnidentifiedImageError) as exc:
        raise InputError(path, f"cannot read image ({exc})") from None


def frame_picture(rgb: np.ndarray, mask: np.ndarray, size: int, margin: float):
    """Crop and resize a picture like :func:`physcomp.metrics.render.frame_camera` frames a shape.

    rgb (H, W, 3) in [0, 1], mask (H, W) bool its foreground (not empty).  The square centred on
    the foreground's bounding box, of side (1 + margin) times the box's longer side (padded with
    background), resized to size x size.  Returns ``(image, mask)``: image (size, size, 3) with a
    white background (Lanczos resampling), mask (size, size) bool (area average >= 1/2).
    """
    rows, cols = np.nonzero(mask)
    centre = np.array([rows.min() + rows.max() + 1, cols.min() + cols.max() + 1]) / 2.0
    side = (1.0 + margin) * max(rows.max() + 1 - rows.min(), cols.max() + 1 - cols.min())
    lo = np.round(centre - side / 2).astype(int)
    n = int(round(side))
    canvas = np.zeros((n, n, 4))
    canvas[..., :3] = 1.0
    src_lo = np.maximum(lo, 0)
    src_hi = np.minimum(lo + n, mask.shape)
    dst = (slice(src_lo[0] - lo[0], src_hi[0] - lo[0]), slice(src_lo[1] - lo[1], src_hi[1] - lo[1]))
    src = (slice(src_lo[0], src_hi[0]), slice(src_lo[1], src_hi[1]))
    canvas[dst] = np.concatenate([np.where(mask[..., None], rgb[..., :3], 1.0),
                                  mask[..., None].astype(float)], axis=2)[src]
    return _resized(canvas[..., :3], size, "LANCZOS"), _resized(canvas[..., 3], size, "BOX") >= 0.5


def _resized(array: np.ndarray, size: int, method: str) -> np.ndarray:
    # heavy (Pillow): loaded when a picture is read or resized
    from PIL import Image

    img = Image.fromarray(np.round(array * 255).astype(np.uint8))
    return np.asarray(img.resize((size, size), getattr(Image.Resampling, method)),
                      dtype=np.float64) / 255.0


def load_target_picture(path: str | Path, size: int, margin: float, background_tol: float,
                        max_pixels: float = float("inf"), oversample: int = 0):
    """A target picture framed like the renders: ``(image (size, size, 3), mask (size, size))``.

    The picture's foreground is :func:`foreground_mask`; its background becomes white, and it
    is framed by :func:`frame_picture`.  So the object fills the frame the same way as in the
    renders of the target geometry, wherever it sits in the picture.  ``max_pixels`` and
    ``oversample`` (times ``size``: the side it is reduced to at least; 0: not reduced) as in
    :func:`read_picture`.
    """
    return foreground_picture(read_picture(path, max_pixels, oversample * size), size, margin,
                              background_tol, path)


def foreground_picture(pixels: np.ndarray, size: int, margin: float, background_tol: float,
                       where: str | Path = "image"):
    """A picture (H, W, 3 or 4) in [0, 1] framed like the renders: ``(image (size, size, 3),
    mask (size, size))`` (:func:`load_target_picture`); a picture with no foreground is an
    InputError naming ``where``."""
    mask = foreground_mask(pixels, background_tol)
    if not mask.any():
        raise InputError(where, "image has no foreground (it is all background colour)")
    return frame_picture(pixels[..., :3], mask, size, margin)


def load_target_image(path: str | Path, size: int, margin: float, background_tol: float,
                      max_pixels: float = float("inf"), oversample: int = 0) -> np.ndarray:
    """The image (size, size, 3) in [0, 1] of :func:`load_target_picture`."""
    return load_target_picture(path, size, margin, background_tol, max_pixels, oversample)[0]
