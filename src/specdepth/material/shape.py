"""The object's rough shape class from its mask silhouette, for the preview render.

A deliberately simple rule set over silhouette measures (thesis Fig. 44 renders "an arbitrary
primitive shape"; we pick the primitive whose silhouette is most like the object's):

- a hole inside the silhouette (>= 3 % of its area)               -> ``torus``
- convex hull nearly a disc (4 pi area / perimeter² >= 0.96)       -> ``uv_sphere``
- top fifth of the box much narrower than the bottom fifth (<= 0.45) -> ``cone``
- hull simplified to <= 5 corners (Douglas-Peucker, 3 % of its perimeter) -> ``cube``
- otherwise                                                        -> ``cylinder``

These are the training primitives of :mod:`specdepth.scene.catalog`. It is a guess for a
preview, not a measurement (how well it guesses: docs/material/notes.md); ``specdepth material
--shape`` overrides it.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

SHAPE_CLASSES = ("uv_sphere", "cube", "cylinder", "cone", "torus")


def silhouette_stats(mask: np.ndarray) -> dict[str, float]:
    """{"extent", "aspect" (height / width), "hole_fraction", "top_bottom" (width ratio),
    "circularity" (of the convex hull), "corners" (of the simplified hull)}."""
    import cv2

    mask = np.asarray(mask, bool)
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        raise ValueError("the mask is empty")
    box = mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    h, w = box.shape
    area = float(box.sum())
    filled = ndimage.binary_fill_holes(box)
    band = max(1, h // 5)
    top = box[:band].any(axis=0).sum()
    bottom = box[-band:].any(axis=0).sum()
    contours, _ = cv2.findContours(filled.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    hull = cv2.convexHull(max(contours, key=cv2.contourArea))
    perimeter = max(cv2.arcLength(hull, True), 1e-6)
    corners = len(cv2.approxPolyDP(hull, 0.03 * perimeter, True))
    return {"extent": area / (h * w), "aspect": h / w, "hole_fraction": float(filled.sum() - area) / max(area, 1.0),
            "top_bottom": float(top) / max(float(bottom), 1.0),
            "circularity": float(4 * np.pi * cv2.contourArea(hull) / perimeter**2), "corners": float(corners)}


def shape_class(mask: np.ndarray) -> str:
    """One of :data:`SHAPE_CLASSES` for the silhouette ``mask`` (see the module docstring).

    >>> m = np.zeros((50, 50), bool); m[10:40, 10:40] = True
    >>> shape_class(m)
    'cube'
    >>> yy, xx = np.mgrid[:50, :50]; shape_class((yy - 25) ** 2 + (xx - 25) ** 2 < 400)
    'uv_sphere'
    """
    s = silhouette_stats(mask)
    if s["hole_fraction"] >= 0.03:
        return "torus"
    if s["circularity"] >= 0.96:
        return "uv_sphere"
    if s["top_bottom"] <= 0.45:
        return "cone"
    if s["corners"] <= 5:
        return "cube"
    return "cylinder"
