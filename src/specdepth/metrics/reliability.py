"""Raw-depth reliability: where a depth sensor's raw output is missing or wrong (the labels), and
how well a predicted probability map P(raw depth is missing or wrong) finds those pixels.

Labels (:func:`reliability_labels`), only where the truth has depth: *missing* = raw is 0;
*wrong* = raw has depth and |raw - truth| > :data:`~specdepth.truth.WRONG_DEPTH_M` (10 mm) and
> :data:`~specdepth.truth.WRONG_DEPTH_REL` (2 %) of the truth; *unreliable* = missing or wrong.
Scores (:func:`reliability_metrics`, :class:`PooledReliability`): predicted = prob >= threshold;
precision, recall, F1 of "unreliable" and the ROC AUC (:func:`roc_auc`, exact, ties counted
half). :func:`missing_baseline` is the predictor "unreliable where raw is 0": precision 1 by
definition, recall = the missing share of the unreliable pixels — what a learned head must beat.
Depth maps are (H, W) metres, 0 = no depth; fractions are in [0, 1]; an empty set gives NaN.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from scipy.stats import rankdata

from specdepth.metrics.common import check_same_shape, region_mask
from specdepth.truth import WRONG_DEPTH_M, WRONG_DEPTH_REL, as_depth

#: Keys of :func:`label_stats` (counts of pixels, then fractions of ``count``).
LABEL_KEYS = ("count", "missing", "wrong", "unreliable", "missing_fraction", "wrong_fraction", "unreliable_fraction")
#: Keys of :func:`reliability_metrics`.
RELIABILITY_KEYS = ("precision", "recall", "f1", "auc", "threshold", "count", "positives", "predicted")


class ReliabilityLabels(NamedTuple):
    """bool (H, W) maps of :func:`reliability_labels`; ``counted`` = pixels where the truth has depth."""

    missing: np.ndarray
    wrong: np.ndarray
    counted: np.ndarray

    @property
    def unreliable(self) -> np.ndarray:
        """bool (H, W): missing or wrong."""
        return self.missing | self.wrong


def reliability_labels(raw: np.ndarray, truth: np.ndarray, wrong_m: float = WRONG_DEPTH_M,
                       wrong_rel: float = WRONG_DEPTH_REL) -> ReliabilityLabels:
    """Where ``raw`` depth is missing or wrong against ``truth`` (module docstring).

    Args:
        raw: (H, W) raw depth, metres, 0 = no depth.
        truth: (H, W) true depth, metres, 0 = no truth (such pixels are not counted).
        wrong_m, wrong_rel: raw is wrong when |raw - truth| > wrong_m and > wrong_rel · truth.

    >>> lab = reliability_labels(np.array([[0.0, 0.5, 0.515, 1.015]]), np.array([[0.5, 0.0, 0.5, 1.0]]))
    >>> lab.missing.tolist(), lab.wrong.tolist(), lab.counted.tolist()
    ([[True, False, False, False]], [[False, False, True, False]], [[True, False, True, True]])
    """
    raw = as_depth(raw, "raw")
    truth = as_depth(truth, "truth")
    check_same_shape(raw, truth, "raw and truth")
    counted = truth > 0
    err = np.abs(raw - truth)
    wrong = counted & (raw > 0) & (err > wrong_m) & (err > wrong_rel * truth)
    return ReliabilityLabels(counted & (raw == 0), wrong, counted)


def label_stats(labels: ReliabilityLabels, region: np.ndarray | None = None) -> dict[str, float]:
    """Counts and fractions of the labels inside ``region`` (bool (H, W); None = everywhere):
    {"count" (pixels with truth), "missing", "wrong", "unreliable" (pixels),
    "missing_fraction", "wrong_fraction", "unreliable_fraction" (of count; NaN when 0)}.
    Pool images with :func:`pool_label_stats`."""
    inside = labels.counted & region_mask(labels.counted.shape, region, "label map's")
    counts = {"count": int(inside.sum()), "missing": int((labels.missing & inside).sum()),
              "wrong": int((labels.wrong & inside).sum())}
    return _with_fractions(counts)


def pool_label_stats(rows: Iterable[dict]) -> dict[str, float]:
    """:func:`label_stats` of many images pooled over their pixels (counts summed)."""
    rows = list(rows)
    return _with_fractions({k: int(sum(r[k] for r in rows)) for k in ("count", "missing", "wrong")})


def _with_fractions(counts: dict[str, int]) -> dict[str, float]:
    n = counts["count"]
    out: dict[str, float] = dict(counts, unreliable=counts["missing"] + counts["wrong"])
    for key in ("missing", "wrong", "unreliable"):
        out[f"{key}_fraction"] = out[key] / n if n else math.nan
    return out


def missing_baseline(raw: np.ndarray) -> np.ndarray:
    """float32 (H, W): the baseline prediction P(unreliable) = 1 where raw is 0, else 0."""
    return (as_depth(raw, "raw") == 0).astype(np.float32)


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve: the probability that a random positive scores above a random
    negative, ties counting one half (Mann-Whitney U / (P · N), from average ranks; exact).
    NaN without a positive or without a negative.

    >>> roc_auc(np.array([0.1, 0.4, 0.35, 0.8]), np.array([False, False, True, True]))
    0.75
    """
    scores = np.asarray(scores, dtype=np.float64).ravel()
    labels = np.asarray(labels, dtype=bool).ravel()
    if scores.shape != labels.shape:
        raise ValueError(f"scores and labels must have one size, got {scores.size} and {labels.size}")
    pos = int(labels.sum())
    neg = labels.size - pos
    if pos == 0 or neg == 0:
        return math.nan
    ranks = rankdata(scores)  # average ranks for ties, 1-based
    return float((ranks[labels].sum() - pos * (pos + 1) / 2.0) / (pos * neg))


def reliability_metrics(prob: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None,
                        threshold: float = 0.5) -> dict[str, float]:
    """How well ``prob`` (H, W), P(unreliable) in [0, 1], finds ``target`` (bool (H, W), e.g.
    ``labels.unreliable``) over the pixels of ``mask`` (bool (H, W), e.g. ``labels.counted``).

    Returns:
        {"precision", "recall", "f1" of predicted = prob >= threshold, "auc" (:func:`roc_auc`),
        "threshold", "count" (pixels scored), "positives" (target pixels), "predicted"}.
        precision is NaN with nothing predicted, recall NaN with no positives; F1 =
        2 TP / (predicted + positives) (NaN when both are 0).
    """
    pooled = PooledReliability(threshold)
    pooled.add(prob, target, mask)
    return pooled.result()


class PooledReliability:
    """:func:`reliability_metrics` pooled over the pixels of many images. It keeps each scored
    pixel's probability (float32) and label, for the exact AUC: 5 bytes a pixel."""

    def __init__(self, threshold: float = 0.5) -> None:
        self.threshold = float(threshold)
        self._scores: list[np.ndarray] = []
        self._labels: list[np.ndarray] = []

    def add(self, prob: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Add one image: arguments as :func:`reliability_metrics`."""
        prob = np.asarray(prob, dtype=np.float32)
        target = np.asarray(target, dtype=bool)
        check_same_shape(prob, target, "prob and target")
        inside = region_mask(target.shape, mask, "target's")
        if not np.isfinite(prob[inside]).all():
            raise ValueError("prob has NaN or infinite values inside the mask")
        self._scores.append(prob[inside])
        self._labels.append(target[inside])

    def result(self) -> dict[str, float]:
        scores = np.concatenate(self._scores) if self._scores else np.zeros(0, np.float32)
        labels = np.concatenate(self._labels) if self._labels else np.zeros(0, bool)
        predicted = scores >= self.threshold
        tp = int((predicted & labels).sum())
        n_pred, n_pos = int(predicted.sum()), int(labels.sum())
        precision = tp / n_pred if n_pred else math.nan
        recall = tp / n_pos if n_pos else math.nan
        f1 = 2 * tp / (n_pred + n_pos) if n_pred + n_pos else math.nan  # = 2 P R / (P + R) where both exist
        return {"precision": precision, "recall": recall, "f1": f1, "auc": roc_auc(scores, labels),
                "threshold": self.threshold, "count": int(labels.size), "positives": n_pos, "predicted": n_pred}
