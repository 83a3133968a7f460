"""The one definition of each evaluation metric (DESIGN.md "Metrics").

Depth (ClearGrasp, TransCG, DREDS conventions), per image, over pixels with ground truth > 0
(and, unless told otherwise, prediction > 0), optionally inside a mask:
RMSE and MAE in metres, REL = mean(|d - d_hat| / d), delta_t = % of pixels with
max(d / d_hat, d_hat / d) < t for t = 1.05, 1.10, 1.25. Average per image, then over images
with :func:`mean_over_images`.

Normals (thesis Tables 1-2, DSINE, ClearGrasp): angle = arccos(clamp(n . n_hat)) in degrees
over pixels where both normals exist; mean, median and % of pixels below 11.25, 22.5 and 30
degrees. :func:`normal_metrics` pools the pixels it is given (one image, or several stacked);
:func:`mean_over_images` of per-image results averages per image. Report which one you used.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

DELTA_THRESHOLDS = (1.05, 1.10, 1.25)
ANGLE_THRESHOLDS = (11.25, 22.5, 30.0)
DEPTH_KEYS = ("rmse", "mae", "rel") + tuple(f"delta_{t:.2f}" for t in DELTA_THRESHOLDS) + ("count",)
NORMAL_KEYS = ("mean", "median", "pct_11_25", "pct_22_5", "pct_30", "count")


def _mask(shape: tuple[int, ...], mask: np.ndarray | None, what: str) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    mask = np.asarray(mask)
    if mask.shape != shape:
        raise ValueError(f"mask must have the {what} shape {shape}, got {mask.shape}")
    return mask.astype(bool, copy=False)


def depth_metrics(
    pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None, require_prediction: bool = True
) -> dict[str, float]:
    """Depth errors of one image.

    Args:
        pred, truth: (H, W) planar depth in metres; 0 = no depth.
        mask: optional bool (H, W): evaluate only inside it (e.g. an object mask).
        require_prediction: True (default) evaluates only where ``pred`` > 0; False also
            counts pixels the prediction left empty (they fail every delta and add their full
            depth to the errors, as a prediction of 0).

    Returns:
        {"rmse", "mae" (metres), "rel" (fraction), "delta_1.05", "delta_1.10", "delta_1.25"
        (percent), "count" (pixels evaluated)}; errors are NaN when count is 0.
    """
    pred = np.asarray(pred, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if pred.shape != truth.shape or pred.ndim != 2:
        raise ValueError(f"pred and truth must be (H, W) of one shape, got {pred.shape} and {truth.shape}")
    pred = np.where(np.isfinite(pred), pred, 0.0)
    valid = _mask(truth.shape, mask, "depth") & np.isfinite(truth) & (truth > 0)
    if require_prediction:
        valid &= pred > 0
    p, t = pred[valid], truth[valid]
    count = int(p.size)
    if count == 0:
        return {key: (0 if key == "count" else math.nan) for key in DEPTH_KEYS}
    err = p - t
    with np.errstate(divide="ignore"):
        ratio = np.maximum(t / p, p / t)  # inf where p == 0: fails every threshold
    out = {
        "rmse": float(np.sqrt(np.mean(err * err))),
        "mae": float(np.mean(np.abs(err))),
        "rel": float(np.mean(np.abs(err) / t)),
    }
    for thr in DELTA_THRESHOLDS:
        out[f"delta_{thr:.2f}"] = float(100.0 * np.mean(ratio < thr))
    out["count"] = count
    return out


def normal_angle_errors(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Angles in degrees between predicted and true normals, 1-D over the evaluated pixels.

    Args:
        pred, truth: (..., 3) normals (e.g. (H, W, 3)); each is normalised first, and pixels
            where either is zero or non-finite are skipped.
        mask: optional bool (...): evaluate only inside it.

    Returns:
        float64 (N,) degrees, arccos of the clamped dot product, in row-major pixel order.
    """
    pred = np.asarray(pred, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if pred.shape != truth.shape or pred.shape[-1:] != (3,):
        raise ValueError(f"pred and truth must be (..., 3) of one shape, got {pred.shape} and {truth.shape}")
    len_p = np.linalg.norm(pred, axis=-1)
    len_t = np.linalg.norm(truth, axis=-1)
    valid = _mask(pred.shape[:-1], mask, "normal map's pixel") & (len_p > 1e-12) & (len_t > 1e-12)
    valid &= np.isfinite(len_p) & np.isfinite(len_t)
    # Normalised in float64: arccos turns a float32 |n| = 1 - 1e-7 into a 0.03 degree error.
    dot = np.sum(pred[valid] * truth[valid], axis=-1) / (len_p[valid] * len_t[valid])
    return np.degrees(np.arccos(np.clip(dot, -1.0, 1.0)))


def normal_metrics(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """Normal errors pooled over the pixels given: {"mean", "median" (degrees), "pct_11_25",
    "pct_22_5", "pct_30" (% of pixels with an angle below 11.25, 22.5, 30 degrees), "count"};
    NaN errors when count is 0. Arguments as :func:`normal_angle_errors`."""
    angles = normal_angle_errors(pred, truth, mask)
    if angles.size == 0:
        return {key: (0 if key == "count" else math.nan) for key in NORMAL_KEYS}
    out = {"mean": float(angles.mean()), "median": float(np.median(angles))}
    for key, thr in zip(NORMAL_KEYS[2:5], ANGLE_THRESHOLDS):
        out[key] = float(100.0 * np.mean(angles < thr))
    out["count"] = int(angles.size)
    return out


def mean_over_images(per_image: Iterable[dict[str, float]]) -> dict[str, float]:
    """Average per-image metric dicts (from :func:`depth_metrics` or :func:`normal_metrics`).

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
