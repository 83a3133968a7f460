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
:class:`PooledNormalMetrics` pools a whole dataset in constant memory.

Boundaries: precision, recall and F at a pixel tolerance (default 2 px; the matching rule is
written once, above :func:`boundary_counts`), at one threshold (:func:`boundary_metrics`) or at
every threshold, pooled over a dataset for ODS F (:func:`boundary_ods`) and per image for OIS F
(:func:`boundary_ois`).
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


def normal_angle_map(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Angles in degrees between predicted and true normals, per pixel.

    Args:
        pred, truth: (..., 3) normals (e.g. (H, W, 3)); each is normalised first.
        mask: optional bool (...): evaluate only inside it.

    Returns:
        float64 (...) degrees, arccos of the clamped dot product; NaN outside ``mask`` and where
        either normal is zero or non-finite.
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
    angles = np.full(pred.shape[:-1], np.nan)
    angles[valid] = np.degrees(np.arccos(np.clip(dot, -1.0, 1.0)))
    return angles


def normal_angle_errors(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Angles in degrees between predicted and true normals, 1-D over the evaluated pixels
    (those of :func:`normal_angle_map` that are not NaN, in row-major pixel order)."""
    angles = normal_angle_map(pred, truth, mask)
    return angles[~np.isnan(angles)]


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


# ---------------------------------------------------------------------------------------------
# Normals pooled over a whole dataset without keeping every angle in memory.

ANGLE_BIN_DEG = 0.01  # resolution of PooledNormalMetrics' median


class PooledNormalMetrics:
    """:func:`normal_metrics` pooled over the pixels of many images, in constant memory.

    ``add`` the angles of each image (from :func:`normal_angle_errors`); :meth:`result` gives the
    keys of :func:`normal_metrics`. Mean and percentages are exact; the median is read from a
    histogram of 0.01 degree bins (linear inside the bin), so it is within 0.01 degrees of
    ``np.median`` of all the angles.
    """

    def __init__(self) -> None:
        self._hist = np.zeros(int(round(180.0 / ANGLE_BIN_DEG)) + 1, dtype=np.int64)
        self._sum = 0.0
        self._count = 0
        self._below = np.zeros(len(ANGLE_THRESHOLDS), dtype=np.int64)

    def add(self, angles: np.ndarray) -> None:
        """Add a 1-D array of angles in degrees (one image's :func:`normal_angle_errors`)."""
        angles = np.asarray(angles, dtype=np.float64).ravel()
        if angles.size == 0:
            return
        self._hist += np.bincount(np.minimum((angles / ANGLE_BIN_DEG).astype(np.int64), self._hist.size - 1),
                                  minlength=self._hist.size)
        self._sum += float(angles.sum())
        self._count += int(angles.size)
        self._below += np.array([np.count_nonzero(angles < t) for t in ANGLE_THRESHOLDS], dtype=np.int64)

    def result(self) -> dict[str, float]:
        if self._count == 0:
            return {key: (0 if key == "count" else math.nan) for key in NORMAL_KEYS}
        cum = np.cumsum(self._hist)
        half = 0.5 * self._count
        b = int(np.searchsorted(cum, half))
        before = cum[b - 1] if b > 0 else 0
        median = (b + (half - before) / max(self._hist[b], 1)) * ANGLE_BIN_DEG
        out = {"mean": self._sum / self._count, "median": float(median)}
        for key, below in zip(NORMAL_KEYS[2:5], self._below):
            out[key] = float(100.0 * below / self._count)
        out["count"] = self._count
        return out


# ---------------------------------------------------------------------------------------------
# Boundaries: precision / recall / F at a pixel tolerance, and ODS F.
#
# Matching (one definition for the whole project): a predicted boundary pixel is correct when a
# true boundary pixel lies within ``tolerance_px`` (Euclidean distance between pixel centres,
# default 2 px); a true boundary pixel is found when a predicted one lies within the same
# distance. precision = correct predicted / predicted, recall = found true / true,
# F = 2 P R / (P + R). There is no one-to-one matching (unlike the BSDS benchmark) and no
# thinning: a thick predicted band is correct wherever it stays within the tolerance of the
# truth. Empty denominators give 0 (as the BSDS code's max(eps, n)), and F = 0 when P + R = 0.
# Dataset figures pool the counts over images before dividing; ODS ("optimal dataset scale") is
# the best pooled F over the thresholds, OIS the mean over images of each image's best F.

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
    valid = _mask(truth.shape, mask, "boundary map")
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
    """Matching counts of one image at each threshold (see the matching rule above).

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
    """Boundary precision, recall and F1 of one image at one threshold (see the matching rule).

    Args:
        pred: (H, W) probability (predicted = pred >= threshold) or bool map.
        truth, tolerance_px, mask: as :func:`boundary_counts`.

    Returns:
        {"precision", "recall", "f1" (fractions), "pred_correct", "pred_total", "true_found",
        "true_total", "count" (= true_total, so :func:`mean_over_images` skips images without
        a true boundary)}.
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


# ---------------------------------------------------------------------------------------------
# Wrong-depth removal as a classification: how much of what a step removed was wrong.
#
# A raw pixel is wrong when it has depth and the truth too, and they differ by more than
# WRONG_DEPTH_M (10 mm, as :data:`specdepth.eval.sensor_stats.WRONG_MM` and DESIGN.md's "wrong by
# > 10 mm"). precision = wrong pixels removed / pixels removed (with truth); recall = wrong pixels
# removed / wrong pixels. Dataset figures pool the counts over frames before dividing.

WRONG_DEPTH_M = 0.010
REMOVAL_KEYS = ("removed", "removed_wrong", "wrong")


def removal_counts(removed: np.ndarray, raw: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> dict[str, int]:
    """Counts of one frame: {"removed" (pixels with truth removed), "removed_wrong" (of them, wrong),
    "wrong" (wrong raw pixels)}, inside ``mask`` when given.

    Args:
        removed: bool (H, W), the pixels a removal step took depth from.
        raw, truth: (H, W) metres, 0 = no depth.
        mask: optional bool (H, W).
    """
    raw = np.asarray(raw, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    region = _mask(truth.shape, mask, "depth") & (truth > 0) & np.isfinite(truth)
    wrong = region & (raw > 0) & (np.abs(raw - truth) > WRONG_DEPTH_M)
    removed = np.asarray(removed, dtype=bool) & region
    return {"removed": int(removed.sum()), "removed_wrong": int((removed & wrong).sum()), "wrong": int(wrong.sum())}


def removal_result(counts: dict[str, int]) -> dict[str, float]:
    """{"precision", "recall"} (fractions; NaN for an empty denominator) from (summed) counts of
    :func:`removal_counts`, with the counts."""
    p = counts["removed_wrong"] / counts["removed"] if counts["removed"] else math.nan
    r = counts["removed_wrong"] / counts["wrong"] if counts["wrong"] else math.nan
    return {"precision": p, "recall": r, **{k: int(counts[k]) for k in REMOVAL_KEYS}}
