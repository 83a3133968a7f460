"""Wrong-depth removal as a classification: how much of what a step removed was wrong.

A raw pixel is wrong when it has depth and the truth too, and they differ by more than
:data:`specdepth.truth.WRONG_DEPTH_M` (10 mm). precision = wrong pixels removed / pixels removed
(with truth); recall = wrong pixels removed / wrong pixels. Dataset figures pool the counts over
frames before dividing.
"""

from __future__ import annotations

import math

import numpy as np

from specdepth.metrics.common import region_mask
from specdepth.truth import WRONG_DEPTH_M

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
    region = region_mask(truth.shape, mask, "depth") & (truth > 0) & np.isfinite(truth)
    wrong = region & (raw > 0) & (np.abs(raw - truth) > WRONG_DEPTH_M)
    removed = np.asarray(removed, dtype=bool) & region
    return {"removed": int(removed.sum()), "removed_wrong": int((removed & wrong).sum()), "wrong": int(wrong.sum())}


def removal_result(counts: dict[str, int]) -> dict[str, float]:
    """{"precision", "recall"} (fractions; NaN for an empty denominator) from (summed) counts of
    :func:`removal_counts`, with the counts."""
    p = counts["removed_wrong"] / counts["removed"] if counts["removed"] else math.nan
    r = counts["removed_wrong"] / counts["wrong"] if counts["wrong"] else math.nan
    return {"precision": p, "recall": r, **{k: int(counts[k]) for k in REMOVAL_KEYS}}
