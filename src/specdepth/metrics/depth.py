"""Depth errors of one image (ClearGrasp, TransCG, DREDS conventions).

Over pixels with ground truth > 0 (and, unless told otherwise, prediction > 0), optionally
inside a mask: RMSE and MAE in metres, REL = mean(|d - d_hat| / d), delta_t = % of pixels with
max(d / d_hat, d_hat / d) < t for t = 1.05, 1.10, 1.25. Average per image, then over images
with :func:`specdepth.metrics.common.mean_over_images`.
"""

from __future__ import annotations

import math

import numpy as np

from specdepth.metrics.common import region_mask

DELTA_THRESHOLDS = (1.05, 1.10, 1.25)
DEPTH_KEYS = ("rmse", "mae", "rel") + tuple(f"delta_{t:.2f}" for t in DELTA_THRESHOLDS) + ("count",)


def depth_metrics(
    pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None, require_prediction: bool = True
) -> dict[str, float]:
    """Depth errors of one image.

    Args:
        pred, truth: (H, W) planar depth in metres; 0 = no depth (so is a negative or
            non-finite value: it is not a depth).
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
    pred = np.where(np.isfinite(pred) & (pred > 0), pred, 0.0)  # a negative "depth" would pass every delta
    valid = region_mask(truth.shape, mask, "depth") & np.isfinite(truth) & (truth > 0)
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
