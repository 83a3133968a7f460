"""Never worse where the camera was right: how much of the raw depth that was right a
correction keeps.

A raw pixel is *right* when it has depth, the truth has depth too, and they differ by at most
:data:`specdepth.truth.WRONG_DEPTH_M` (10 mm; the complement of the removal metrics' "wrong",
:mod:`specdepth.metrics.removal`). It is *kept* when the corrected depth there is within
:data:`RAW_KEPT_TOLERANCE_M` (5 mm) of the raw depth; a corrected pixel without depth (0 or
non-finite) is not kept. preserved = kept / right. Dataset figures pool the counts over frames
before dividing.
"""

from __future__ import annotations

import math

import numpy as np

from specdepth.metrics.common import check_same_shape, region_mask
from specdepth.truth import WRONG_DEPTH_M, as_depth

#: A corrected pixel keeps the raw depth when it is at most this far from it (metres).
RAW_KEPT_TOLERANCE_M = 0.005
PRESERVATION_KEYS = ("raw_right", "raw_kept")


def preservation_maps(pred: np.ndarray, raw: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(right, kept), bool (H, W) each: the raw pixels within 10 mm of the truth, and those of
    them where ``pred`` is within 5 mm of the raw depth (all (H, W) metres, 0 or non-finite =
    no depth). For counting several regions of one map; :func:`preservation_counts` counts."""
    pred, raw, truth = as_depth(pred, "pred"), as_depth(raw, "raw"), as_depth(truth, "truth")
    check_same_shape(pred, truth, "pred and truth")
    check_same_shape(raw, truth, "raw and truth")
    right = (truth > 0) & (raw > 0) & (np.abs(raw - truth) <= WRONG_DEPTH_M)
    kept = right & (pred > 0) & (np.abs(pred - raw) <= RAW_KEPT_TOLERANCE_M)
    return right, kept


def preservation_counts(pred: np.ndarray, raw: np.ndarray, truth: np.ndarray,
                        mask: np.ndarray | None = None) -> dict[str, int]:
    """Counts of one frame: {"raw_right" (pixels whose raw depth is within 10 mm of the truth),
    "raw_kept" (of them, pixels whose corrected depth is within 5 mm of the raw depth)}, inside
    ``mask`` when given.

    Args:
        pred: (H, W) corrected depth, metres; 0 or non-finite = no depth (not kept).
        raw, truth: (H, W) metres, 0 = no depth.
        mask: optional bool (H, W).
    """
    right, kept = preservation_maps(pred, raw, truth)
    region = region_mask(right.shape, mask, "depth")
    return {"raw_right": int((right & region).sum()), "raw_kept": int((kept & region).sum())}


def preserved_fraction(counts: dict[str, int]) -> float:
    """raw_kept / raw_right of (summed) :func:`preservation_counts` (a fraction; NaN when no raw
    pixel was right)."""
    right = counts["raw_right"]
    return counts["raw_kept"] / right if right else math.nan
