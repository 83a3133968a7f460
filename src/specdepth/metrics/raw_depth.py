"""A depth sensor's raw output against the truth: how much of the image has depth, where the
holes are (near depth edges or not), and how wrong the depth is where there is some.

They calibrate the D435 simulation (:mod:`specdepth.sensor`) against real captures, with the
noise statistics of :mod:`specdepth.eval.sensor_stats`. Conventions (DESIGN.md): depth maps are
(H, W) planar depth in metres, 0 = no depth (for a ground truth, 0 = no surface: background);
regions and masks are bool (H, W). Fractions are in [0, 1] (keys ``*_fraction``, ``*_rate``),
percentages in [0, 100] (keys ``pct_*``), errors in millimetres (keys ``*_mm``). A statistic over
an empty set is NaN. Depth discontinuities and the nearest fill are :mod:`specdepth.truth`'s.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from specdepth.metrics.common import check_same_shape, region_mask
from specdepth.metrics.depth import depth_metrics
from specdepth.truth import BOUNDARY_REL_JUMP, WRONG_DEPTH_M, as_depth, discontinuities, fill_nearest

#: Default half-width of the edge band, pixels on each side of a discontinuity.
EDGE_WIDTH_PX = 4
#: Keys of :func:`error_stats`.
ERROR_KEYS = (
    "median_abs_mm", "p90_abs_mm", "mae_mm", "rmse_mm", "pct_wrong", "pct_wrong_too_far", "pct_missing",
    "count", "count_truth",
)


def valid_fraction(raw: np.ndarray, region: np.ndarray | None = None) -> float:
    """Fraction of the pixels of ``region`` where the sensor gave depth.

    Args:
        raw: (H, W) raw depth, metres, 0 = no depth.
        region: optional bool (H, W); None = the whole image.

    Returns:
        float in [0, 1]: mean(raw > 0) over the region; NaN for an empty region.

    >>> valid_fraction(np.array([[0.5, 0.0], [0.6, 0.7]]))
    0.75
    """
    raw = as_depth(raw, "raw")
    region = region_mask(raw.shape, region, "depth")
    n = int(region.sum())
    return float((raw[region] > 0).sum() / n) if n else math.nan


def invalid_left_band_px(raw: np.ndarray, max_valid_fraction: float = 0.1) -> int:
    """Width in pixels of the invalid band at the left of a raw depth map.

    The D435 computes depth in its left IR imager's frame; the leftmost columns see what the
    right imager cannot, so they have no depth (a band about fx·B/Z pixels wide). Alignment to
    the colour camera moves and blurs that band.

    Args:
        raw: (H, W) raw depth, metres, 0 = no depth.
        max_valid_fraction: a column belongs to the band while at most this fraction of it is valid.

    Returns:
        int: the number of leading columns (from column 0) whose valid fraction is <= the threshold.
    """
    raw = as_depth(raw, "raw")
    per_column = (raw > 0).mean(axis=0)
    above = np.flatnonzero(per_column > max_valid_fraction)
    return int(above[0]) if above.size else int(raw.shape[1])


def edge_band(depth: np.ndarray, width_px: int, rel_jump: float = BOUNDARY_REL_JUMP, empty_is_edge: bool = True) -> np.ndarray:
    """Band of ``width_px`` pixels on each side of the depth discontinuities: bool (H, W).

    The band holds the pixels within ``width_px - 1`` px (Euclidean, between pixel centres) of a
    pixel marked by :func:`discontinuities`: ``width_px`` pixels each side of the jump, so
    2·width_px across; width_px = 0 gives an empty band.

    Args:
        depth: (H, W) metres, 0 = no depth (see ``empty_is_edge`` in :func:`discontinuities`).
        width_px: band half-width, pixels (>= 0).
        rel_jump: relative depth step that is a discontinuity.
        empty_is_edge: depth next to no depth is a discontinuity (True for a complete reference).
    """
    if width_px < 0:
        raise ValueError(f"width_px must be >= 0, got {width_px}")
    edge = discontinuities(depth, rel_jump, empty_is_edge)
    if width_px == 0 or not edge.any():
        return np.zeros(edge.shape, dtype=bool)
    if width_px == 1:
        return edge
    return ndimage.distance_transform_edt(~edge) <= width_px - 1


def hole_rate_near_edges(
    raw: np.ndarray,
    reference_depth: np.ndarray | None = None,
    width_px: int = EDGE_WIDTH_PX,
    rel_jump: float = BOUNDARY_REL_JUMP,
    reference_complete: bool = True,
    region: np.ndarray | None = None,
) -> tuple[float, float]:
    """Hole rates of the raw depth inside and outside the band around depth edges.

    The edges come from a reference depth map:
    - the ground truth when there is one (``reference_depth``). With ``reference_complete``
      (a rendered truth: 0 = no surface) depth next to no depth is an edge too, and only pixels
      where the truth has a surface are counted. A truth that is itself a capture with holes
      (ClearGrasp's opaque scan) needs ``reference_complete=False``: its holes are filled by
      :func:`fill_nearest` first and every pixel counts;
    - else (``reference_depth`` None) the raw depth itself after :func:`fill_nearest`. Holes
      then help place the edges (a filled hole between a near and a far surface jumps where
      the two fills meet), so the band rate is biased upwards; use it to compare captures
      made the same way, not against a truth-based rate.

    Args:
        raw: (H, W) raw depth, metres, 0 = hole.
        reference_depth: optional (H, W) metres (see above).
        width_px: band half-width, pixels (see :func:`edge_band`).
        rel_jump: relative depth step that is an edge.
        reference_complete: see above; ignored without ``reference_depth``.
        region: optional bool (H, W): count only these pixels.

    Returns:
        (rate inside the band, rate outside it): fractions of the counted pixels with raw == 0;
        NaN where nothing is counted.
    """
    raw = as_depth(raw, "raw")
    counted = region_mask(raw.shape, region, "depth").copy()
    if reference_depth is None:
        band = edge_band(fill_nearest(raw), width_px, rel_jump, empty_is_edge=False)
    else:
        ref = as_depth(reference_depth, "reference_depth")
        check_same_shape(raw, ref, "raw and reference_depth")
        if reference_complete:
            band = edge_band(ref, width_px, rel_jump, empty_is_edge=True)
            counted &= ref > 0
        else:
            band = edge_band(fill_nearest(ref), width_px, rel_jump, empty_is_edge=False)
    hole = raw == 0
    inside, outside = counted & band, counted & ~band
    rate_in = float(hole[inside].mean()) if inside.any() else math.nan
    rate_out = float(hole[outside].mean()) if outside.any() else math.nan
    return rate_in, rate_out


def error_stats(
    raw: np.ndarray, truth: np.ndarray, region: np.ndarray | None = None, wrong_mm: float = 1000.0 * WRONG_DEPTH_M
) -> dict[str, float]:
    """How wrong and how incomplete raw depth is against the truth, inside a region.

    Args:
        raw: (H, W) raw depth, metres, 0 = no depth.
        truth: (H, W) true depth, metres, 0 = no truth (such pixels are ignored).
        region: optional bool (H, W), e.g. an object mask; None = whole image.
        wrong_mm: |raw - truth| above this (mm) is wrong.

    Returns:
        Over pixels valid in both (truth > 0 and raw > 0, inside the region), with
        e = raw - truth: "median_abs_mm", "p90_abs_mm" (90th percentile of |e|, linear
        interpolation), "mae_mm", "rmse_mm" (:func:`specdepth.metrics.depth.depth_metrics`, in
        mm), "pct_wrong" (% with |e| > wrong_mm), "pct_wrong_too_far" (% of the wrong pixels
        with raw > truth: the sensor saw something behind the surface, e.g. through glass or
        in a mirror); and over pixels with truth inside the region: "pct_missing" (% where
        raw == 0). "count" = pixels valid in both, "count_truth" = pixels with truth.
        Statistics of an empty set are NaN.
    """
    raw = as_depth(raw, "raw")
    truth = as_depth(truth, "truth")
    check_same_shape(raw, truth, "raw and truth")
    has_truth = region_mask(truth.shape, region, "depth") & (truth > 0)
    both = has_truth & (raw > 0)
    n_truth, n = int(has_truth.sum()), int(both.sum())
    out = {key: math.nan for key in ERROR_KEYS}
    out["count"], out["count_truth"] = n, n_truth
    if n_truth:
        out["pct_missing"] = 100.0 * (n_truth - n) / n_truth
    if not n:
        return out
    err_mm = (raw[both] - truth[both]) * 1000.0
    abs_mm = np.abs(err_mm)
    wrong = abs_mm > wrong_mm
    base = depth_metrics(raw, truth, both)
    out.update(
        median_abs_mm=float(np.median(abs_mm)),
        p90_abs_mm=float(np.percentile(abs_mm, 90)),
        mae_mm=1000.0 * base["mae"],
        rmse_mm=1000.0 * base["rmse"],
        pct_wrong=100.0 * float(wrong.mean()),
        pct_wrong_too_far=100.0 * float((err_mm[wrong] > 0).mean()) if wrong.any() else math.nan,
    )
    return out
