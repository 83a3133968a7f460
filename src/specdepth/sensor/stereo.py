"""Stereo matching of the D435's IR pair into raw depth (the ``stereo`` level).

The pair comes from :func:`specdepth.scene.blender.ir.render_ir_pair` (or a real camera's
rectified IR streams): uint8 (H, W), left and right imagers with the same intrinsics ``ir_k``,
the right one ``rig.baseline_m`` to the right of the left one. A point at depth Z appears
d = fx · B / Z pixels further left in the right image.

- :func:`match_disparity`: OpenCV semi-global block matching with the D435's search
  (126 disparities) and its validity checks (left-right consistency, uniqueness, speckle
  removal); subpixel disparity from two half-pixel phases (OpenCV's own locks onto pixels).
- :func:`disparity_to_depth`: Z = fx · B / d.
- :func:`stereo_raw_depth`: the pair -> raw depth in the colour camera frame (the aligned
  depth stream a RealSense user reads), in 1 mm steps.

No Blender here: the matcher also runs on real IR frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from specdepth.camera import Intrinsics
from specdepth.sensor.d435 import D435Rig, ir_intrinsics
from specdepth.sensor.warp import warp_depth

#: OpenCV's fixed-point disparity: raw / 16 pixels (4 fractional bits).
DISP_SCALE = 16


@dataclass(frozen=True)
class SGBMParams:
    """StereoSGBM settings (OpenCV's names) and the subpixel scheme; see :func:`match_disparity`.

    The D435's own controls map onto these: its 126-disparity search (``num_disparities``,
    with > 125 dropped), "LR agreement" (``lr_check_px``, and OpenCV's cheaper
    ``disp12_max_diff``), "second peak threshold" (``uniqueness_ratio``), "remove threshold"
    (the speckle filter). Window and penalties: the most accurate on rendered dot patterns, a
    P1 below OpenCV's recommendation (which biases slanted surfaces towards fronto-parallel
    steps) and the smallest P2 (sharpest depth edges); the trials are in docs/sensor/notes.md."""

    #: Searched disparities, a multiple of 16: 128 >= the D435's 126 (0..125 are kept).
    num_disparities: int = 128
    #: Matching window (odd), pixels.
    block_size: int = 7
    #: Smoothness penalties for |Δd| = 1 and > 1 between neighbours, per window pixel
    #: (OpenCV's P1 = p1_per_px · block_size², P2 likewise).
    p1_per_px: int = 4
    p2_per_px: int = 32
    #: OpenCV's left-right check: the right-to-left disparity may differ by at most this (px).
    #: OpenCV derives that disparity from the left image's cost volume, so it misses many
    #: false matches (in the left invalid band, say): see ``lr_check_px``.
    disp12_max_diff: int = 1
    #: A full left-right check (the D435's "LR agreement"): the pair is also matched right to
    #: left (flipped images) and a left pixel is kept only if the right pixel it lands on
    #: matches back within this many pixels; 0 disables it (one SGBM run less).
    lr_check_px: float = 1.0
    #: The D435's "texture threshold": a left pixel whose block_size window has a standard
    #: deviation below this (8-bit levels) has no texture to match and is dropped (the D435's
    #: High Accuracy preset has one, its Default preset none). Without it SGBM's smoothness
    #: paths fill dark textureless patches (a mirror that reflects the dim IR surroundings)
    #: with their neighbours' depth. 0 = off. 3 DN trades the mirrors' wrong depth against
    #: holes on other surfaces, as many as a real D435's (docs/sensor/notes.md).
    texture_threshold_dn: float = 3.0
    #: The best matching cost must beat the second best (beyond ±1 px) by this percentage.
    uniqueness_ratio: int = 10
    #: Speckle filter: connected regions of similar disparity smaller than this fraction of
    #: the image area are removed (51 px at 424x240, 10 px at 160x120); 0 disables it.
    speckle_area_fraction: float = 0.0005
    #: ... "similar" = neighbours within this many pixels of disparity.
    speckle_range_px: int = 1
    #: Clip of OpenCV's x-derivative prefilter (63 is its default and maximum).
    pre_filter_cap: int = 63
    #: OpenCV's mode: 5-path SGBM (MODE_SGBM; the 8-path MODE_HH costs twice as much).
    mode: int = cv2.STEREO_SGBM_MODE_SGBM
    #: Subpixel phases: 1 = OpenCV's own subpixel (parabola on the aggregated cost, which locks
    #: onto whole pixels, worst at half-pixel disparities); 2 also matches the pair resampled
    #: by half a pixel and averages (the locking error, periodic in the disparity, mostly
    #: cancels: below the D435's own subpixel error; docs/sensor/notes.md).
    phases: int = 2


def _matcher(p: SGBMParams, area_px: int):
    bs = int(p.block_size)
    speckle = int(round(p.speckle_area_fraction * area_px)) if p.speckle_area_fraction > 0 else 0
    return cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=int(p.num_disparities), blockSize=bs,
        P1=int(p.p1_per_px * bs * bs), P2=int(p.p2_per_px * bs * bs),
        disp12MaxDiff=int(p.disp12_max_diff), preFilterCap=int(p.pre_filter_cap),
        uniquenessRatio=int(p.uniqueness_ratio), speckleWindowSize=speckle,
        speckleRange=int(p.speckle_range_px) if speckle else 0, mode=int(p.mode))


def _sgbm(left: np.ndarray, right: np.ndarray, p: SGBMParams) -> np.ndarray:
    """OpenCV SGBM over the whole width (left-padded, see match_disparity): float32 px, 0 = none."""
    pad = int(p.num_disparities)
    left_p = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
    right_p = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
    raw = _matcher(p, left.size).compute(left_p, right_p)[:, pad:]
    return np.where(raw > 0, raw.astype(np.float32) / DISP_SCALE, np.float32(0.0))


def _shift_x(img: np.ndarray, s: float) -> np.ndarray:
    """uint8 image resampled at u + s (bicubic, edges replicated)."""
    h, w = img.shape
    mx = np.broadcast_to(np.arange(w, dtype=np.float32) + np.float32(s), (h, w))
    my = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    out = cv2.remap(img.astype(np.float32), np.ascontiguousarray(mx), np.ascontiguousarray(my),
                    cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def match_disparity(ir_left: np.ndarray, ir_right: np.ndarray, rig: D435Rig = D435Rig(),
                    ir_k: Intrinsics | None = None, params: SGBMParams = SGBMParams()) -> np.ndarray:
    """Disparity of each left-image pixel, float32 (H, W) pixels, 0 = none.

    OpenCV's SGBM only scores disparities that stay inside the image, so it leaves the
    leftmost ``num_disparities`` columns empty. The D435 searches what it can instead, so
    both images are padded on the left with black: a left pixel whose match would lie outside
    the right image then finds no texture and fails the checks, which leaves the D435's
    "invalid band" (as wide as the scene's disparity there) rather than a fixed 128 columns.

    Subpixel (``params.phases`` = 2): the pair is matched as it is and resampled by ±1/4 px
    (left at u + 1/4, right at u - 1/4: disparity - 1/2, both images interpolated alike);
    where both matches exist and agree within 1 px, the result is their mean (multiples of
    1/32 px), elsewhere the first match (1/16 px, OpenCV's 4 fractional bits).

    Left-right check (``params.lr_check_px``): the flipped pair is matched right to left, and
    a left pixel whose right pixel does not match back within 1 px is dropped (occlusions,
    the invalid band, false matches).

    Disparities above ``rig.disparity_search_px - 1`` (125) are dropped: the D435 does not
    search them (nothing nearer than :meth:`D435Rig.min_range_m` is reported). ``ir_k`` is
    only checked against the image size.
    """
    left = np.ascontiguousarray(ir_left)
    right = np.ascontiguousarray(ir_right)
    if left.dtype != np.uint8 or right.dtype != np.uint8 or left.ndim != 2 or left.shape != right.shape:
        raise ValueError(f"need two uint8 (H, W) images of one shape, got {left.dtype} {left.shape} "
                         f"and {right.dtype} {right.shape}")
    h, w = left.shape
    if ir_k is not None and ir_k.shape != (h, w):
        raise ValueError(f"images are {w}x{h}, intrinsics {ir_k.width}x{ir_k.height}")
    disp = _sgbm(left, right, params)
    n = max(int(params.phases), 1)
    if n > 1:
        total = disp.copy()
        agree = disp > 0
        for k in range(1, n):
            off = k / n
            dk = _sgbm(_shift_x(left, off / 2), _shift_x(right, -off / 2), params)
            # dk at pixel u belongs to the left image's u + off/2: resample it at u - off/2
            prev = np.zeros_like(dk)
            prev[:, 1:] = dk[:, :-1]
            both = (dk > 0) & (prev > 0) & (np.abs(dk - prev) < 1.0)
            dk = np.where(both, (1 - off / 2) * dk + (off / 2) * prev, dk)
            agree &= (dk > 0) & (np.abs(dk + off - disp) < 1.0)
            total += dk + off
        disp = np.where(agree, total / n, disp).astype(np.float32)
    if params.lr_check_px > 0:
        back = _sgbm(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]), params)[:, ::-1]
        u = np.arange(w)[None, :]
        target = np.clip(np.round(u - disp).astype(np.int64), 0, w - 1)
        d_back = np.take_along_axis(back, target, axis=1)
        disp[(disp > 0) & ((d_back <= 0) | (np.abs(d_back - disp) > params.lr_check_px))] = 0.0
    if params.texture_threshold_dn > 0:
        f = left.astype(np.float32)
        size = (int(params.block_size), int(params.block_size))
        mean = cv2.boxFilter(f, -1, size, borderType=cv2.BORDER_REFLECT)
        var = cv2.boxFilter(f * f, -1, size, borderType=cv2.BORDER_REFLECT) - mean * mean
        disp[var < float(params.texture_threshold_dn) ** 2] = 0.0
    disp[disp > rig.disparity_search_px - 1] = 0.0
    return disp


def disparity_to_depth(disp: np.ndarray, rig: D435Rig, ir_k: Intrinsics) -> np.ndarray:
    """Planar depth Z = fx · B / d of a disparity map, float32 metres, 0 where d <= 0 or the
    depth lies beyond ``rig.max_range_m``."""
    d = np.asarray(disp, dtype=np.float64)
    with np.errstate(divide="ignore"):
        z = np.where(d > 0, ir_k.fx * rig.baseline_m / np.where(d > 0, d, 1.0), 0.0)
    z[z > rig.max_range_m] = 0.0
    return z.astype(np.float32)


def fill_pinholes(depth: np.ndarray, rel_tol: float = 0.02) -> np.ndarray:
    """Fill one-pixel gaps that a forward warp leaves on a continuous surface: an empty pixel
    whose two horizontal (else vertical) neighbours both have depth, within ``rel_tol`` of
    each other, takes their mean. (warp_depth splats a same-size pixel as a 1 px footprint,
    and where the disparity noise spreads two neighbours' targets by more than 1 px the pixel
    between them stays empty.) float32 copy."""
    z = np.asarray(depth, dtype=np.float32)
    out = z.copy()
    hole = np.zeros(z.shape, dtype=bool)
    hole[1:-1, 1:-1] = z[1:-1, 1:-1] <= 0
    for a, b, core in ((z[1:-1, :-2], z[1:-1, 2:], (slice(1, -1), slice(1, -1))),
                       (z[:-2, 1:-1], z[2:, 1:-1], (slice(1, -1), slice(1, -1)))):
        ok = hole[core] & (a > 0) & (b > 0) & (np.abs(a - b) <= rel_tol * np.minimum(a, b))
        target = out[core]
        target[ok] = 0.5 * (a[ok] + b[ok])
        hole[core] &= ~ok
    return out


def stereo_raw_depth(ir_left: np.ndarray, ir_right: np.ndarray, color_k: Intrinsics,
                     preset: str | None, rig: D435Rig = D435Rig(), params: SGBMParams = SGBMParams(),
                     disparity_noise_px: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """The D435's raw depth aligned to the colour camera, from its IR pair.

    Args:
        ir_left, ir_right: uint8 (H, W) IR images (intrinsics ``ir_intrinsics(color_k, preset)``).
        color_k: the colour camera's intrinsics; ``preset``: its preset name (the IR imagers of
            the D435 presets see wider than the colour camera).
        rig: stereo geometry; the left imager is at ``rig.left_ir_in_color_m`` in the colour frame.
        disparity_noise_px: extra Gaussian disparity noise (pixels RMS) before triangulation,
            drawn from ``rng`` (0: none). Not needed for rendered pairs, whose matching error
            is already about the D435's (docs/sensor/notes.md).

    Returns:
        float32 (color_k.height, color_k.width) planar depth in the colour camera frame, metres,
        multiples of ``rig.depth_unit_m``, 0 = no depth.
    """
    ir_k = ir_intrinsics(color_k, preset)
    disp = match_disparity(ir_left, ir_right, rig, ir_k, params)
    if disparity_noise_px > 0:
        if rng is None:
            raise ValueError("disparity_noise_px > 0 needs an rng")
        valid = disp > 0
        disp = np.where(valid, disp + rng.normal(0.0, disparity_noise_px, disp.shape), 0.0)
        disp[valid & (disp <= 0)] = 0.0
    depth_ir = disparity_to_depth(disp, rig, ir_k)
    # The colour camera's centre in the left imager's frame is -left_ir_in_color_m.
    depth = warp_depth(depth_ir, ir_k, color_k, -np.asarray(rig.left_ir_in_color_m, dtype=np.float64))
    depth = fill_pinholes(depth)
    unit = rig.depth_unit_m
    return (np.round(depth / unit) * unit).astype(np.float32)
