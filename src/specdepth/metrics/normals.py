"""Normal errors (thesis Tables 1-2, DSINE, ClearGrasp).

angle = arccos(clamp(n . n_hat)) in degrees over pixels where both normals exist; mean, median
and % of pixels below 11.25, 22.5 and 30 degrees. :func:`normal_metrics` pools the pixels it is
given (one image, or several stacked); :func:`specdepth.metrics.common.mean_over_images` of
per-image results averages per image. Report which one you used. :class:`PooledNormalMetrics`
pools a whole dataset in constant memory.
"""

from __future__ import annotations

import math

import numpy as np

from specdepth.metrics.common import region_mask

ANGLE_THRESHOLDS = (11.25, 22.5, 30.0)
NORMAL_KEYS = ("mean", "median", "pct_11_25", "pct_22_5", "pct_30", "count")
ANGLE_BIN_DEG = 0.01  # resolution of PooledNormalMetrics' median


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
    valid = region_mask(pred.shape[:-1], mask, "normal map's pixel") & (len_p > 1e-12) & (len_t > 1e-12)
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
