"""The noise and the per-frame report that compare a depth sensor's raw output with the truth.

They calibrate the D435 simulation (:mod:`specdepth.sensor`) against real captures (issue 4):
noise on flat surfaces against the D435 model σZ = Z² · subpixel / (fx · B)
(:meth:`specdepth.sensor.D435Rig.depth_sigma_m`), and :func:`sensor_report`, which adds the
coverage, hole and error statistics of :mod:`specdepth.metrics.raw_depth`. Conventions as there
(DESIGN.md); a statistic over an empty set is NaN in the functions and None in
:func:`sensor_report` (strict JSON).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import replace

import numpy as np
from scipy import ndimage

from specdepth.camera import Intrinsics
from specdepth.io.jsonfile import json_safe
from specdepth.metrics.common import check_same_shape, region_mask
from specdepth.metrics.raw_depth import (EDGE_WIDTH_PX, error_stats, hole_rate_near_edges, invalid_left_band_px,
                                         valid_fraction)
from specdepth.sensor.d435 import D435Rig
from specdepth.truth import as_depth, discontinuities

#: Depth bins (metres) of :func:`noise_vs_distance`: [0.3, 0.5), [0.5, 0.7), ...
NOISE_BINS_M = (0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0)
_SUMMED_KEYS = ("count", "count_truth", "windows", "clipped")


def _window_sum(image: np.ndarray, kernel_x: np.ndarray, kernel_y: np.ndarray) -> np.ndarray:
    """Separable correlation with zero padding: sum_j sum_i kx[i] ky[j] image[v + j - r, u + i - r]."""
    rows = ndimage.correlate1d(image, kernel_x, axis=1, mode="constant", cval=0.0)
    return ndimage.correlate1d(rows, kernel_y, axis=0, mode="constant", cval=0.0)


def plane_fit_residuals(
    raw: np.ndarray, window_px: int = 9, rel_jump: float | None = None, min_valid: float = 0.9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane in every ``window_px`` x ``window_px`` window of a depth map.

    The fit is in inverse depth, 1/Z = a + b·du + c·dv (du, dv: pixel offsets from the window
    centre) over the window's pixels with depth, which is exact for a 3-D plane under any
    pinhole camera and is disparity up to the factor fx·B — the quantity a stereo camera's noise
    is added to. The residual RMS (residual sum of squares over n - 3 degrees of freedom, n =
    pixels with depth) is turned into depth as RMS_w · Z², Z = 1/a.

    Args:
        raw: (H, W) depth, metres, 0 = no depth.
        window_px: odd window size, pixels (>= 3).
        rel_jump: if given, windows holding a discontinuity between two valid neighbours
            (:func:`specdepth.truth.discontinuities` with ``empty_is_edge=False``) are not
            fitted. Off by default: where the noise is a sizeable part of rel_jump·Z (far, or a low-resolution
            camera) noise alone makes such "discontinuities", and dropping those windows keeps
            the quiet ones — the RMS came out about 10 % low at σ ≈ 0.7 % of Z.
        min_valid: fit only windows with at least this fraction of their pixels with depth
            (1.0 = complete windows only).

    Returns:
        (rms_mm, z_m, fitted): float64 (H, W) residual RMS in mm and depth of the fitted plane at
        the window centre in metres, and bool (H, W), True where the window lies inside the
        image, its centre pixel and enough of it have depth and (with ``rel_jump``) none of it
        sits on a discontinuity (rms_mm and z_m are NaN elsewhere).
    """
    if window_px < 3 or window_px % 2 == 0:
        raise ValueError(f"window_px must be odd and >= 3, got {window_px}")
    z = as_depth(raw, "raw")
    h, w_px = z.shape
    valid = z > 0
    r = window_px // 2
    n_full = window_px * window_px
    need = max(4.0, math.ceil(min_valid * n_full - 1e-9))
    d = np.arange(-r, r + 1, dtype=np.float64)
    one = np.ones(window_px)
    m = valid.astype(np.float64)
    inv = np.where(valid, 1.0 / np.where(valid, z, 1.0), 0.0)
    offset = float(np.median(inv[valid])) if valid.any() else 0.0
    w = np.where(valid, inv - offset, 0.0)  # centred: the sums below cancel less

    count = _window_sum(m, one, one)
    if rel_jump is None:
        edges = np.zeros(z.shape)
    else:
        edges = _window_sum(discontinuities(z, rel_jump, empty_is_edge=False).astype(np.float64), one, one)
    inside = np.zeros(z.shape, dtype=bool)
    inside[r : h - r, r : w_px - r] = True
    fitted = inside & valid & (count >= need - 0.5) & (edges < 0.5)
    idx = np.nonzero(fitted)
    rms_mm = np.full(z.shape, np.nan)
    z_c = np.full(z.shape, np.nan)
    if idx[0].size == 0:
        return rms_mm, z_c, fitted
    # Normal equations of the masked fit, per window: A = sums of m·[1, du, dv]^T [1, du, dv]
    # (symmetric: entries a b c / d e / f), right side sums of m·w·[1, du, dv]; solved in closed form.
    a_ = count[idx]
    b_ = _window_sum(m, d, one)[idx]
    c_ = _window_sum(m, one, d)[idx]
    d_ = _window_sum(m, d * d, one)[idx]
    f_ = _window_sum(m, one, d * d)[idx]
    e_ = _window_sum(m, d, d)[idx]
    r0 = _window_sum(w, one, one)[idx]
    r1 = _window_sum(w, d, one)[idx]
    r2 = _window_sum(w, one, d)[idx]
    sww = _window_sum(w * w, one, one)[idx]
    c00, c01, c02 = d_ * f_ - e_ * e_, c_ * e_ - b_ * f_, b_ * e_ - c_ * d_
    c11, c12, c22 = a_ * f_ - c_ * c_, b_ * c_ - a_ * e_, a_ * d_ - b_ * b_
    det = a_ * c00 + b_ * c01 + c_ * c02
    ok = det > 1e-9 * a_ ** 3
    det = np.where(ok, det, 1.0)
    t0 = (c00 * r0 + c01 * r1 + c02 * r2) / det
    t1 = (c01 * r0 + c11 * r1 + c12 * r2) / det
    t2 = (c02 * r0 + c12 * r1 + c22 * r2) / det
    rss = np.maximum(sww - (t0 * r0 + t1 * r1 + t2 * r2), 0.0)
    centre = t0 + offset
    ok &= centre > 0
    zc = 1.0 / np.where(ok, centre, 1.0)
    rms = np.sqrt(rss / (a_ - 3.0)) * zc * zc * 1000.0
    fitted[idx[0][~ok], idx[1][~ok]] = False
    sel = (idx[0][ok], idx[1][ok])
    rms_mm[sel] = rms[ok]
    z_c[sel] = zc[ok]
    return rms_mm, z_c, fitted


def noise_vs_distance(
    raw: np.ndarray,
    intrinsics: Intrinsics | None = None,
    *,
    fx_px: float | None = None,
    bins_m: Sequence[float] = NOISE_BINS_M,
    window_px: int = 9,
    clip: float = 3.0,
    region: np.ndarray | None = None,
    rig: D435Rig = D435Rig(),
    rel_jump: float | None = None,
    min_valid: float = 0.9,
) -> dict:
    """Depth noise on flat areas, per depth bin, against the D435 model.

    Every window of ``window_px`` x ``window_px`` pixels that has depth at ``min_valid`` of its
    pixels gets a plane fit (:func:`plane_fit_residuals`). In each depth bin (by the raw depth
    of the window's centre pixel), windows whose RMS exceeds ``clip`` x the bin's median
    window RMS are dropped as not planar (curved objects, small steps); for Gaussian noise that
    drops nothing (a 9x9 window's RMS varies by about ±8 %). The bin's RMS is the root of the
    mean squared window RMS of the kept windows, which estimates the noise σ without bias for
    uncorrelated noise. Noise that is correlated over more than a pixel or two (a stereo
    matcher's, or depth resampled onto another camera) partly follows the plane and is
    underestimated: on the real D435 captures in ../shared/realdata and on the analytic
    simulator (3 px correlation) the RMS of 21x21 windows is 2-6x that of 5x5 windows. Compare
    datasets at one window size (and similar resolution), and read the model column as a scale.

    The model is ``rig.depth_sigma_m(Z, fx)`` = Z² · subpixel / (fx · B), pooled over the same
    windows; fx must be the focal length of the IR imagers the disparity was measured in: for
    depth aligned to a colour camera pass the IR focal length as ``fx_px``, not the colour one.

    Args:
        raw: (H, W) raw depth, metres, 0 = no depth.
        intrinsics: camera of ``raw`` (only its fx is used, unless ``fx_px`` is given).
        fx_px: focal length (px) of the model; overrides ``intrinsics.fx``.
        bins_m: increasing bin edges, metres; bin k is [bins_m[k], bins_m[k + 1]).
        window_px: odd window size, pixels.
        clip: planarity limit, multiple of the bin's median window RMS (inf: keep all).
        region: optional bool (H, W): only windows centred inside it.
        rig: the D435 model (baseline, subpixel RMS).
        rel_jump: see :func:`specdepth.truth.discontinuities`.
        min_valid: see :func:`plane_fit_residuals`.

    Returns:
        {"fx_px", "baseline_m", "subpixel_rms_px" (the model's), "window_px", "bins": [one dict
        per bin: "z_lo_m", "z_hi_m", "z_mean_m" (mean centre depth), "rms_mm" (measured),
        "model_mm", "ratio" (rms / model), "subpixel_px" (the disparity noise implied by the
        measurement, rms · fx · B / Z²), "windows" (kept window centres = pixels), "clipped"
        (windows dropped as not planar)]}; statistics are NaN in a bin without windows.
    """
    z = as_depth(raw, "raw")
    if fx_px is None:
        if intrinsics is None:
            raise ValueError("noise_vs_distance needs intrinsics or fx_px for the model")
        ir = intrinsics
    else:  # the model reads the focal length from an Intrinsics: the IR imagers'
        fx_px = float(fx_px)
        ir = replace(intrinsics, fx=fx_px, fy=fx_px) if intrinsics is not None else Intrinsics(1, 1, fx_px, fx_px, 0.0, 0.0)
    fx_px = float(ir.fx)
    centres = region_mask(z.shape, region, "depth")
    rms_mm, z_c, fitted = plane_fit_residuals(z, window_px, rel_jump, min_valid)
    fitted &= centres
    # Binned by the centre pixel's own depth, not the fitted one: a window straddling a table
    # at 1 m and a floor at 3 m fits a plane at about 2 m, where it could outnumber the real
    # surfaces; by its centre pixel it joins one of the two, and the clip removes it there.
    rms_all, z_all = rms_mm[fitted], z[fitted]
    edges = [float(e) for e in bins_m]
    if any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"bins_m must increase, got {tuple(bins_m)}")
    fb = fx_px * rig.baseline_m
    out_bins = []
    for lo, hi in zip(edges, edges[1:]):
        sel = (z_all >= lo) & (z_all < hi)
        rms, zz = rms_all[sel], z_all[sel]
        row = {"z_lo_m": lo, "z_hi_m": hi, "z_mean_m": math.nan, "rms_mm": math.nan, "model_mm": math.nan,
               "ratio": math.nan, "subpixel_px": math.nan, "windows": 0, "clipped": 0}
        if rms.size:
            median = float(np.median(rms))
            keep = rms <= clip * median if median > 0 else np.ones(rms.shape, dtype=bool)
            rms, zz = rms[keep], zz[keep]
            measured = float(np.sqrt(np.mean(rms * rms)))
            model = float(np.sqrt(np.mean(rig.depth_sigma_m(zz, ir) ** 2))) * 1000.0
            row.update(
                z_mean_m=float(zz.mean()),
                rms_mm=measured,
                model_mm=model,
                ratio=measured / model if model > 0 else math.nan,
                subpixel_px=float(np.sqrt(np.mean((rms / 1000.0 * fb / (zz * zz)) ** 2))),
                windows=int(keep.sum()),
                clipped=int((~keep).sum()),
            )
        out_bins.append(row)
    return {
        "fx_px": fx_px,
        "baseline_m": rig.baseline_m,
        "subpixel_rms_px": rig.subpixel_rms_px,
        "window_px": int(window_px),
        "bins": out_bins,
    }


def sensor_report(
    raw: np.ndarray,
    intrinsics: Intrinsics,
    truth: np.ndarray | None = None,
    object_mask: np.ndarray | None = None,
    shiny_mask: np.ndarray | None = None,
    *,
    fx_px: float | None = None,
    truth_complete: bool = True,
    edge_width_px: int = EDGE_WIDTH_PX,
    bins_m: Sequence[float] = NOISE_BINS_M,
    window_px: int = 9,
) -> dict:
    """Every statistic of this module for one frame, as strict-JSON data (NaN → None).

    Args:
        raw: (H, W) raw depth, metres, 0 = no depth.
        intrinsics: camera of ``raw`` (pixel grid of raw, truth and masks).
        truth: optional (H, W) true depth, metres, 0 = no truth.
        object_mask: optional bool (H, W): the objects (e.g. the transparent or all objects).
        shiny_mask: optional bool (H, W): shiny objects (e.g. roughness <= 0.1, metallic >= 0.8).
        fx_px: IR focal length of the noise model (default ``intrinsics.fx``; see
            :func:`noise_vs_distance`).
        truth_complete: the truth's 0 means "no surface" (rendered); False for a truth captured
            with holes (see :func:`specdepth.metrics.raw_depth.hole_rate_near_edges`).
        edge_width_px: half-width of the edge band, pixels.
        bins_m, window_px: see :func:`noise_vs_distance`.

    Returns:
        {"size": [H, W], "valid_fraction" (whole image), "valid_fraction_objects",
        "valid_fraction_shiny" (None without the mask), "invalid_left_band_px",
        "holes_near_edges": {"reference": "truth" | "truth, filled" | "raw, filled",
        "width_px", "band_rate", "outside_rate"}, "errors": {"all", "objects",
        "outside_objects", "shiny": :func:`~specdepth.metrics.raw_depth.error_stats` dicts}
        (only with a truth; a region without its mask is absent), "noise":
        :func:`noise_vs_distance`}.
    """
    raw = as_depth(raw, "raw")
    masks = {}
    for name, mask in (("objects", object_mask), ("shiny", shiny_mask)):
        if mask is not None:
            masks[name] = region_mask(raw.shape, mask, "depth")
    report: dict = {
        "size": [int(raw.shape[0]), int(raw.shape[1])],
        "valid_fraction": valid_fraction(raw),
        "valid_fraction_objects": valid_fraction(raw, masks["objects"]) if "objects" in masks else None,
        "valid_fraction_shiny": valid_fraction(raw, masks["shiny"]) if "shiny" in masks else None,
        "invalid_left_band_px": invalid_left_band_px(raw),
    }
    if truth is None:
        reference = "raw, filled"
    else:
        truth = as_depth(truth, "truth")
        check_same_shape(raw, truth, "raw and truth")
        reference = "truth" if truth_complete else "truth, filled"
    band_rate, outside_rate = hole_rate_near_edges(raw, truth, edge_width_px, reference_complete=truth_complete)
    report["holes_near_edges"] = {
        "reference": reference, "width_px": int(edge_width_px), "band_rate": band_rate, "outside_rate": outside_rate,
    }
    if truth is not None:
        errors = {"all": error_stats(raw, truth)}
        if "objects" in masks:
            errors["objects"] = error_stats(raw, truth, masks["objects"])
            errors["outside_objects"] = error_stats(raw, truth, ~masks["objects"])
        if "shiny" in masks:
            errors["shiny"] = error_stats(raw, truth, masks["shiny"])
        report["errors"] = errors
    report["noise"] = noise_vs_distance(raw, intrinsics, fx_px=fx_px, bins_m=bins_m, window_px=window_px)
    return json_safe(report)


def aggregate_reports(reports: Iterable[dict]) -> dict:
    """Combine per-frame :func:`sensor_report` dicts into one of the same layout.

    - Every statistic is the **mean over frames** that have it (None and absent entries are
      skipped), e.g. valid_fraction is the mean of the per-frame fractions, not pooled pixels.
    - Counts ("count", "count_truth", "windows", "clipped") are summed.
    - Noise bins are the exception: they are **pooled over frames, weighted by window count**
      (rms = sqrt(Σ windows·rms² / Σ windows), likewise model and subpixel; z_mean weighted
      mean), because a bin with a dozen windows in one frame would otherwise weigh as much as
      one with 100,000.
    - Text and list entries (reference, size) are kept when all frames agree, else "mixed".
    - "frames" is the number of frames combined.
    """
    reports = list(reports)
    out = _aggregate(reports) if reports else {}
    out["frames"] = len(reports)
    return json_safe(out)


def _aggregate(values: list, key: str = "") -> object:
    present = [v for v in values if v is not None]
    if not present:
        return None
    if all(isinstance(v, dict) for v in present):
        keys: list[str] = []
        for v in present:
            keys += [k for k in v if k not in keys]
        out = {}
        for k in keys:
            out[k] = _pool_bins([v.get(k) for v in present]) if k == "bins" else _aggregate([v.get(k) for v in present], k)
        return out
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        if key in _SUMMED_KEYS:
            return int(sum(present))
        return float(np.mean(present))
    first = present[0]
    return first if all(v == first for v in present) else "mixed"


def _pool_bins(per_frame: list) -> list:
    rows: dict[tuple[float, float], list[dict]] = {}
    for bins in per_frame:
        for row in bins or []:
            rows.setdefault((row["z_lo_m"], row["z_hi_m"]), []).append(row)
    out = []
    for (lo, hi), group in rows.items():
        used = [r for r in group if r.get("windows") and r.get("rms_mm") is not None]
        n = sum(r["windows"] for r in used)
        row = {"z_lo_m": lo, "z_hi_m": hi, "z_mean_m": None, "rms_mm": None, "model_mm": None, "ratio": None,
               "subpixel_px": None, "windows": int(n), "clipped": int(sum(r.get("clipped", 0) for r in group))}
        if n:
            def pooled(name: str) -> float:
                return math.sqrt(sum(r["windows"] * r[name] ** 2 for r in used) / n)

            row.update(z_mean_m=sum(r["windows"] * r["z_mean_m"] for r in used) / n,
                       rms_mm=pooled("rms_mm"), model_mm=pooled("model_mm"), subpixel_px=pooled("subpixel_px"))
            row["ratio"] = row["rms_mm"] / row["model_mm"] if row["model_mm"] else None
        out.append(row)
    return out
