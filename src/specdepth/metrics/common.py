"""What every metric shares: the optional region mask, and the average of per-image results."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def region_mask(shape: tuple[int, ...], mask: np.ndarray | None, what: str) -> np.ndarray:
    """bool ``shape``: ``mask`` (all True when None); ValueError when its shape is not ``shape``
    (``what`` names the array it must match, for the message)."""
    if mask is None:
        return np.ones(shape, dtype=bool)
    mask = np.asarray(mask)
    if mask.shape != shape:
        raise ValueError(f"mask must have the {what} shape {shape}, got {mask.shape}")
    return mask.astype(bool, copy=False)


def check_same_shape(a: np.ndarray, b: np.ndarray, names: str) -> None:
    """ValueError naming ``names`` (e.g. "raw and truth") when ``a`` and ``b`` differ in shape."""
    if a.shape != b.shape:
        raise ValueError(f"{names} must have one shape, got {a.shape} and {b.shape}")


def mean_over_images(per_image: Iterable[dict[str, float]]) -> dict[str, float]:
    """Average per-image metric dicts (from :func:`~specdepth.metrics.depth.depth_metrics`,
    :func:`~specdepth.metrics.normals.normal_metrics`, ...).

    Each metric is the mean over the images that evaluated at least one pixel (count > 0);
    "count" is the total number of pixels and "images" the number of images averaged.
    """
    rows = [dict(row) for row in per_image]
    used = [row for row in rows if row.get("count", 0) > 0]
    keys = [key for key in (rows[0] if rows else {}) if key != "count"]
    out: dict[str, float] = {}
    for key in keys:
        values = [row[key] for row in used if key in row]
        out[key] = float(np.mean(values)) if values else math.nan
    out["count"] = int(sum(row.get("count", 0) for row in rows))
    out["images"] = len(used)
    return out
