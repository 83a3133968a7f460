"""Boundary precision, recall and F at a pixel tolerance (default 2 px), at one threshold
(:func:`boundary_metrics`) or at every threshold, pooled over a dataset for ODS F
(:func:`boundary_ods`) and per image for OIS F (:func:`boundary_ois`).

Matching (one definition for the whole project): a predicted boundary pixel is correct when a
true boundary pixel lies within ``tolerance_px`` (Euclidean distance between pixel centres,
default 2 px); a true boundary pixel is found when a predicted one lies within the same
distance. precision = correct predicted / predicted, recall = found true / true,
F = 2 P R / (P + R). There is no one-to-one matching (unlike the BSDS benchmark) and no
thinning: a thick predicted band is correct wherever it stays within the tolerance of the
truth. Empty denominators give 0 (as the BSDS code's max(eps, n)), and F = 0 when P + R = 0.
Dataset figures pool the counts over images before dividing; ODS ("optimal dataset scale") is
the best pooled F over the thresholds, OIS the mean over images of each image's best F.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from specdepth.metrics.common import region_mask

BOUNDARY_TOLERANCE_PX = 2.0
BOUNDARY_THRESHOLDS = tuple(round(0.01 * i, 2) for i in range(1, 100))  # 0.01 .. 0.99, as BSDS
BOUNDARY_KEYS = ("precision", "recall", "f1", "pred_correct", "pred_total", "true_found", "true_total", "count")


def tolerance_disc(tolerance_px: float = BOUNDARY_TOLERANCE_PX) -> np.ndarray:
    """uint8 (2r+1, 2r+1) structuring element of the offsets (dx, dy) with dx² + dy² <= t²."""
    if not tolerance_px >= 0:
        raise ValueError(f"tolerance_px must be >= 0, got {tolerance_px}")
    r = int(math.floor(tolerance_px))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    return (dx * dx + dy * dy <= tolerance_px * tolerance_px + 1e-9).astype(np.uint8)


def _dilate(image: np.ndarray, tolerance_px: float) -> np.ndarray:
    """Grey dilation (max over the tolerance disc); outside the image counts as 0."""
    import cv2

    kernel = tolerance_disc(tolerance_px)
    if kernel.shape == (1, 1):
        return image
    return cv2.dilate(image, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)


def _boundary_inputs(prob: np.ndarray, truth: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    prob = np.asarray(prob)
    truth = np.asarray(truth)
    if prob.shape != truth.shape or prob.ndim != 2:
        raise ValueError(f"prediction and truth must be (H, W) of one shape, got {prob.shape} and {truth.shape}")
    valid = region_mask(truth.shape, mask, "boundary map")
    prob = np.where(np.isfinite(prob), prob, 0.0).astype(np.float32)
    truth = truth.astype(np.float32) >= 0.5 if truth.dtype != bool else truth
    return prob, truth & valid, valid


def boundary_counts(
    prob: np.ndarray,
    truth: np.ndarray,
    thresholds: Iterable[float] = BOUNDARY_THRESHOLDS,
    tolerance_px: float = BOUNDARY_TOLERANCE_PX,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Matching counts of one image at each threshold (the matching rule of the module docstring).

    Args:
        prob: (H, W) boundary probability in [0, 1] (or a bool map); predicted = prob >= t.
        truth: (H, W) bool, or a probability/0-1 map read as truth >= 0.5.
        thresholds: T values in (0, 1].
        tolerance_px: matching distance in pixels.
        mask: optional bool (H, W): pixels outside are neither predicted nor true. Matches are
            still looked for across the mask edge only among pixels inside it.

    Returns:
        int64 (T, 4): [predicted correct, predicted, true found, true] per threshold. Sum them
        over images for dataset figures (:func:`boundary_prf`, :func:`boundary_ods`).
    """
    prob, truth, valid = _boundary_inputs(prob, truth, mask)
    thr = np.asarray(list(thresholds), dtype=np.float32)
    prob = np.where(valid, prob, 0.0).astype(np.float32)
    near_truth = _dilate(truth.astype(np.uint8), tolerance_px).astype(bool)
    near_pred = _dilate(prob, tolerance_px)  # max probability within the tolerance of each pixel
    p_valid = prob[valid]
    p_near = prob[valid & near_truth]
    q_true = near_pred[truth]
    out = np.empty((thr.size, 4), dtype=np.int64)
    for i, t in enumerate(thr):
        out[i] = (np.count_nonzero(p_near >= t), np.count_nonzero(p_valid >= t),
                  np.count_nonzero(q_true >= t), q_true.size)
    return out


def boundary_prf(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(precision, recall, F) from counts of :func:`boundary_counts` ((4,) or (T, 4)),
    as fractions in [0, 1]; empty denominators give 0, and F = 0 where P + R = 0."""
    c = np.asarray(counts, dtype=np.float64)
    p = c[..., 0] / np.maximum(c[..., 1], 1.0)
    r = c[..., 2] / np.maximum(c[..., 3], 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(p + r > 0, 2.0 * p * r / (p + r), 0.0)
    return p, r, f


def boundary_metrics(
    pred: np.ndarray, truth: np.ndarray, tolerance_px: float = BOUNDARY_TOLERANCE_PX,
    mask: np.ndarray | None = None, threshold: float = 0.5,
) -> dict[str, float]:
    """Boundary precision, recall and F1 of one image at one threshold (the matching rule of the
    module docstring).

    Args:
        pred: (H, W) probability (predicted = pred >= threshold) or bool map.
        truth, tolerance_px, mask: as :func:`boundary_counts`.

    Returns:
        {"precision", "recall", "f1" (fractions), "pred_correct", "pred_total", "true_found",
        "true_total", "count" (= true_total, so
        :func:`~specdepth.metrics.common.mean_over_images` skips images without a true boundary)}.
    """
    c = boundary_counts(pred, truth, (threshold,), tolerance_px, mask)[0]
    return boundary_result(c)


def boundary_result(counts: np.ndarray) -> dict[str, float]:
    """The dict of :func:`boundary_metrics` from one row of counts (e.g. summed over images)."""
    c = np.asarray(counts, dtype=np.int64)
    p, r, f = boundary_prf(c)
    return {"precision": float(p), "recall": float(r), "f1": float(f), "pred_correct": int(c[0]),
            "pred_total": int(c[1]), "true_found": int(c[2]), "true_total": int(c[3]), "count": int(c[3])}


def boundary_ods(counts: np.ndarray, thresholds: Iterable[float] = BOUNDARY_THRESHOLDS) -> dict[str, float]:
    """ODS: the threshold with the best F of counts pooled over a dataset.

    Args:
        counts: int (T, 4), the sum over images of :func:`boundary_counts` at ``thresholds``.

    Returns:
        {"ods_f", "ods_precision", "ods_recall" (fractions), "ods_threshold"}; the lowest
        threshold wins ties.
    """
    thr = np.asarray(list(thresholds), dtype=np.float64)
    c = np.asarray(counts)
    if c.shape != (thr.size, 4):
        raise ValueError(f"counts must be (T, 4) = ({thr.size}, 4) for the thresholds given, got {c.shape}")
    p, r, f = boundary_prf(c)
    i = int(np.argmax(f))
    return {"ods_f": float(f[i]), "ods_precision": float(p[i]), "ods_recall": float(r[i]), "ods_threshold": float(thr[i])}


def boundary_ois(per_image_counts: Iterable[np.ndarray]) -> float:
    """OIS: the mean over images (with a true boundary) of each image's best F over the thresholds
    of :func:`boundary_counts`; NaN when no image has a true boundary."""
    best = [float(boundary_prf(c)[2].max()) for c in per_image_counts if np.asarray(c)[0, 3] > 0]
    return float(np.mean(best)) if best else math.nan
