"""The object mask of a photo: given, or found (thesis IV.3 used hand-made masks).

Three ways, in the order ``specdepth material`` tries them:

1. A mask file: a PNG/JPEG of the photo's size; object = pixels >= 128 (any channel of an RGB
   mask). :func:`read_mask`.
2. Depth and intrinsics: :func:`mask_from_depth` — the table plane is fitted to the back-projected
   depth by RANSAC (scikit-image's ``ransac``, seeded), points more than ``min_height_m`` above it
   (on the camera's side) are candidates, and the connected region nearest the camera (smallest
   median depth, at least 0.2 % of the image) is the object; gaps of missing depth (shiny
   surfaces) are closed (5x5) and interior holes filled.
3. Neither: :func:`mask_grabcut` — OpenCV's GrabCut from a centred rectangle covering
   ``rect_fraction`` of each side (the object sits mid-photo, clear of the borders), on a copy at
   most 320 px wide; the region at (or nearest) the centre is kept, holes filled; deterministic.
:func:`check_mask` refuses an empty or full mask and a mask of another size (InputError).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from specdepth.errors import InputError

MIN_REGION_FRACTION = 0.002
GRABCUT_MAX_SIDE = 320


def check_mask(mask: np.ndarray, image_shape: tuple[int, int], source: str = "mask") -> np.ndarray:
    """``mask`` as bool (H, W); InputError when its size differs from ``image_shape`` or it is
    empty or full (no background left to tell the object from)."""
    mask = np.asarray(mask).astype(bool)
    if mask.shape != tuple(image_shape):
        raise InputError(f"{source}: is {mask.shape[1]}x{mask.shape[0]} but the image is "
                         f"{image_shape[1]}x{image_shape[0]}; give a mask of the photo's size")
    if not mask.any():
        raise InputError(f"{source}: the mask is empty (no object pixel >= 128); mark the object white")
    if mask.all():
        raise InputError(f"{source}: the mask covers the whole image; mark only the object white (background black)")
    return mask


def read_mask(path: str | Path, image_shape: tuple[int, int]) -> np.ndarray:
    """bool (H, W) object mask from an image file (object = value >= half the range in any channel)."""
    from specdepth.io._readers import imread_unchanged

    path = Path(path)
    image = imread_unchanged(path, "a PNG or JPEG mask image")
    if image.dtype not in (np.uint8, np.uint16):
        raise InputError(f"{path}: mask has pixel type {image.dtype}; expected an 8- or 16-bit PNG/JPEG")
    top = 65535 if image.dtype == np.uint16 else 255
    if image.ndim == 3:
        image = image[..., :3].max(axis=2) if image.shape[2] >= 3 else image[..., 0]
    return check_mask(image >= (top + 1) // 2, image_shape, str(path))


def _largest_fill(mask: np.ndarray) -> np.ndarray:
    return ndimage.binary_fill_holes(mask)


class _Plane:
    """A plane n . p = d for scikit-image's ransac (unit n)."""

    def __init__(self, normal=None, offset=0.0) -> None:
        self.normal = normal
        self.offset = offset

    @classmethod
    def from_estimate(cls, data):
        centre = data.mean(axis=0)
        try:
            _, s, vt = np.linalg.svd(data - centre, full_matrices=False)
        except np.linalg.LinAlgError:
            return cls()
        if s.size < 3 or s[1] < 1e-9:  # degenerate (collinear) sample
            return cls()
        n = vt[-1]
        return cls(n, float(n @ centre))

    def __bool__(self) -> bool:
        return self.normal is not None

    def residuals(self, data):
        return np.abs(data @ self.normal - self.offset)


def table_plane(points: np.ndarray, threshold_m: float, seed: int = 0, max_points: int = 20000,
                trials: int = 300) -> tuple[np.ndarray, float, float]:
    """(unit normal towards the camera, offset, inlier fraction) of the dominant plane of
    ``points`` (N, 3) in the camera frame: signed height of p above it = n . p - offset."""
    try:
        from skimage.measure import ransac
    except ImportError:
        raise InputError("the mask from depth fits the table plane with scikit-image's RANSAC: pip install "
                         "scikit-image (in the [render] extra), or give --mask") from None

    rng = np.random.default_rng(seed)
    if len(points) > max_points:
        points = points[rng.choice(len(points), max_points, replace=False)]
    model, inliers = ransac(points, _Plane, min_samples=3, residual_threshold=threshold_m, max_trials=trials, rng=rng)
    if model is None or not model or inliers is None:
        raise InputError("no table plane found in the depth map; give --mask")
    refit = _Plane.from_estimate(points[inliers])  # least squares on the inliers
    n, d = (refit.normal, refit.offset) if refit else (model.normal, model.offset)
    if -d < 0:  # the camera (origin) must be on the positive side: n . 0 - d > 0
        n, d = -n, -d
    return n, float(d), float(inliers.mean())


def mask_from_depth(depth: np.ndarray, intrinsics, min_height_m: float = 0.01, seed: int = 0) -> np.ndarray:
    """bool (H, W): the object nearest the camera standing on the table plane (see the module
    docstring). ``depth``: planar metres, 0 = none; ``intrinsics``: its camera.

    InputError when there is too little depth, no plane, or nothing above it."""
    from specdepth.geometry.backproject import backproject

    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    if valid.sum() < 100:
        raise InputError("the depth map has fewer than 100 pixels with depth; give --mask")
    points = backproject(depth, intrinsics)
    z_med = float(np.median(depth[valid]))
    threshold = max(0.003, 0.01 * z_med)
    n, d, _ = table_plane(points[valid], threshold, seed)
    height = points @ n - d
    above = valid & (height > max(min_height_m, 2 * threshold))
    # close first (missing depth on shiny surfaces cuts objects into pieces), then remove speckle
    above = cv2.morphologyEx(above.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    above = cv2.morphologyEx(above, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).astype(bool)
    labels, count = ndimage.label(above, structure=np.ones((3, 3)))
    if count == 0:
        raise InputError(f"nothing stands more than {max(min_height_m, 2 * threshold) * 1000:.0f} mm above the table "
                         "plane in the depth map; give --mask")
    min_px = max(20, int(MIN_REGION_FRACTION * depth.size))
    sizes = ndimage.sum_labels(np.ones_like(depth), labels, np.arange(1, count + 1))
    candidates = [i + 1 for i in range(count) if sizes[i] >= min_px]
    if not candidates:
        raise InputError("the regions above the table plane are too small to be an object; give --mask")
    medians = ndimage.median(depth, labels, candidates)
    best = candidates[int(np.argmin(np.atleast_1d(medians)))]
    return _largest_fill(labels == best)


def mask_grabcut(color: np.ndarray, rect_fraction: float = 0.8, iterations: int = 5, seed: int = 0) -> np.ndarray:
    """bool (H, W): GrabCut from a centred rectangle (see the module docstring).

    InputError when GrabCut finds no foreground."""
    color = np.asarray(color)
    h, w = color.shape[:2]
    scale = min(1.0, GRABCUT_MAX_SIDE / max(h, w))
    small = cv2.resize(color, (max(8, round(w * scale)), max(8, round(h * scale))), interpolation=cv2.INTER_AREA) \
        if scale < 1 else color
    sh, sw = small.shape[:2]
    mw, mh = max(1, round(sw * (1 - rect_fraction) / 2)), max(1, round(sh * (1 - rect_fraction) / 2))
    rect = (mw, mh, sw - 2 * mw, sh - 2 * mh)
    gc = np.zeros((sh, sw), np.uint8)
    cv2.setRNGSeed(int(seed))
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    try:
        cv2.grabCut(np.ascontiguousarray(small[..., ::-1]), gc, rect, bgd, fgd, iterations, cv2.GC_INIT_WITH_RECT)
    except cv2.error as err:
        raise InputError(f"GrabCut failed on this image ({str(err).splitlines()[-1]}); give --mask") from None
    fg = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
    labels, count = ndimage.label(fg)
    if count == 0:
        raise InputError("GrabCut found no object in the middle of the photo; give --mask")
    cy, cx = sh // 2, sw // 2
    if labels[cy, cx]:
        keep = labels[cy, cx]
    else:  # the region nearest the centre
        dist = ndimage.distance_transform_edt(labels == 0, return_distances=False, return_indices=True)
        keep = labels[dist[0][cy, cx], dist[1][cy, cx]]
    region = _largest_fill(labels == keep).astype(np.float32)
    if scale < 1:
        region = cv2.resize(region, (w, h), interpolation=cv2.INTER_LINEAR)
    return region >= 0.5
