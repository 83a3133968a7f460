"""Image statistics that compare colour photos with a real camera's, one definition each.

They calibrate the colour-stream model (:mod:`specdepth.sensor.color_stream`) against real D435
colour frames (issue 13, item 6): noise in flat regions (and how it grows with brightness and how
correlated it is), sharpness of strong edges, JPEG blocking, white balance, exposure, saturation.

Conventions: images are uint8 (H, W, 3) RGB (as :func:`specdepth.io.read_color` returns them);
levels are 8-bit code values (0..255) of the encoded (sRGB-like) image; lengths are pixels of the
image measured; fractions are in [0, 1] (keys ``*_fraction``). A statistic over an empty set is
NaN. Statistics of the image content (white balance, exposure, saturation) compare datasets only
when their scenes are alike. Noise and sharpness depend on it less, not nothing: the flattest
patches of a textured scene still hold fine texture (it reads as noise, more so at coarse
scales), and most edges of a scene are soft by themselves (its sharpest ones show the camera).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from specdepth.colorspace import REC601_LUMA

LUMA_WEIGHTS = REC601_LUMA  # JPEG's Y', applied to the encoded R', G', B'
#: Brightness bins (luma levels) of :func:`noise_by_brightness`: [0, 64), [64, 128), ...
BRIGHTNESS_BINS = (0.0, 64.0, 128.0, 192.0, 256.0)
#: Immerkaer's noise kernel: zero response to constant, linear and bilinear ramps; for white
#: noise of std σ its response has std 6σ (the kernel's L2 norm).
_IMMERKAER = np.array([[1.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 1.0]]) / 6.0
_ABS_TO_SIGMA = math.sqrt(math.pi / 2)  # std of a zero-mean Gaussian / its mean absolute value


def _rgb(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be uint8 (H, W, 3) RGB, got {image.dtype} {image.shape}")
    return image


def _levels(image: np.ndarray) -> np.ndarray:
    """uint8 or float (H, W, 3) RGB in levels -> float64 (H, W, 3) levels."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or not (image.dtype == np.uint8 or image.dtype.kind == "f"):
        raise ValueError(f"image must be uint8 or float (H, W, 3) RGB levels, got {image.dtype} {image.shape}")
    return image.astype(np.float64)


def luma(image: np.ndarray) -> np.ndarray:
    """Rec. 601 luma of an RGB image.

    Args:
        image: uint8 (H, W, 3) RGB.

    Returns:
        float64 (H, W), levels 0..255.

    >>> float(luma(np.full((1, 1, 3), 100, np.uint8))[0, 0])
    100.0
    """
    return _rgb(image).astype(np.float64) @ np.array(LUMA_WEIGHTS)


def noise_residual(channel: np.ndarray) -> np.ndarray:
    """High-pass residual whose std equals the std of white noise in ``channel``.

    Immerkaer's 3x3 kernel (``_IMMERKAER``) removes constant and linearly varying signal, so in
    flat or smoothly shaded regions only noise remains.

    Args:
        channel: (H, W) levels.

    Returns:
        float64 (H - 2, W - 2) levels (the valid part of the convolution).
    """
    channel = np.asarray(channel, dtype=np.float64)
    if channel.ndim != 2 or min(channel.shape) < 3:
        raise ValueError(f"channel must be (H, W) with H, W >= 3, got shape {channel.shape}")
    out = cv2.filter2D(channel, cv2.CV_64F, _IMMERKAER, borderType=cv2.BORDER_REFLECT)
    return out[1:-1, 1:-1]


def flat_patches(image: np.ndarray, patch_px: int = 16, flat_quantile: float = 0.2) -> dict[str, np.ndarray]:
    """The least textured square patches of an image and the noise measured in each.

    A patch's texture is the mean gradient magnitude of its Gaussian-smoothed (σ = 2 px) luma,
    which noise hardly raises; the ``flat_quantile`` least textured patches of the image are
    kept, less those with a clipped pixel (0 or 255 in any channel: clipping hides noise).

    Args:
        image: uint8 (H, W, 3) RGB, or float (H, W, 3) in levels (values within 0.5 of 0 or
            255 count as clipped).
        patch_px: side of the square patches, pixels (tiled from the top-left corner, no overlap).
        flat_quantile: fraction in (0, 1] of the patches kept, least textured first.

    Returns:
        ``sigma``: float64 (N, 3) per kept patch and channel, std of :func:`noise_residual`
        estimated as √(π/2) · mean |residual|, levels; ``brightness``: float64 (N,) mean luma, levels;
        ``texture``: float64 (N,) mean smoothed-gradient magnitude, levels per pixel.
    """
    image = _levels(image)
    h, w = image.shape[:2]
    ny, nx = h // patch_px, w // patch_px
    if ny == 0 or nx == 0:
        raise ValueError(f"image {w}x{h} is smaller than one {patch_px}-px patch")
    y = image @ np.array(LUMA_WEIGHTS)
    smooth = cv2.GaussianBlur(y, (0, 0), 2.0)
    texture = np.hypot(cv2.Sobel(smooth, cv2.CV_64F, 1, 0, ksize=3), cv2.Sobel(smooth, cv2.CV_64F, 0, 1, ksize=3)) / 8.0
    residual = np.pad(np.stack([noise_residual(image[:, :, c]) for c in range(3)], axis=-1),
                      ((1, 1), (1, 1), (0, 0)), constant_values=np.nan)
    clipped = ((image <= 0.5) | (image >= 254.5)).any(axis=2)

    def tiles(a: np.ndarray) -> np.ndarray:  # (ny, nx, patch_px², ...) from (H, W, ...)
        a = a[: ny * patch_px, : nx * patch_px]
        a = a.reshape(ny, patch_px, nx, patch_px, *a.shape[2:]).swapaxes(1, 2)
        return a.reshape(ny * nx, patch_px * patch_px, *a.shape[4:])

    tex = tiles(texture).mean(axis=1)
    keep = np.argsort(tex, kind="stable")[: max(1, int(round(flat_quantile * tex.size)))]
    keep = keep[~tiles(clipped)[keep].any(axis=1)]
    res = tiles(residual)[keep]  # (N, patch_px², 3)
    # Immerkaer's mean-absolute estimator: unlike a median it is not stuck on the 1/6-level
    # grid of the residual of integer images (flat patches have no outliers to fear)
    sigma = _ABS_TO_SIGMA * np.nanmean(np.abs(res), axis=1)
    return {"sigma": sigma, "brightness": tiles(y)[keep].mean(axis=1), "texture": tex[keep]}


def noise_sigma(image: np.ndarray, patch_px: int = 16, flat_quantile: float = 0.2) -> np.ndarray:
    """Noise level of an image: median over its flat patches of the per-channel noise std.

    Args:
        image: uint8 (H, W, 3) RGB (or float levels, as :func:`flat_patches`).
        patch_px, flat_quantile: as :func:`flat_patches`.

    Returns:
        float64 (3,) R, G, B noise std, levels (NaN where no patch qualifies). For white
        Gaussian noise of std σ added to a flat image it returns ≈ σ (until quantisation to
        integers dominates, below about 0.5 levels).
    """
    sigma = flat_patches(image, patch_px, flat_quantile)["sigma"]
    return np.median(sigma, axis=0) if len(sigma) else np.full(3, math.nan)


def noise_by_brightness(
    patches: list[dict[str, np.ndarray]], bins: tuple[float, ...] = BRIGHTNESS_BINS
) -> np.ndarray:
    """Noise level as a function of brightness, pooled over the flat patches of many images.

    Args:
        patches: :func:`flat_patches` results (one per image).
        bins: luma bin edges, levels; len(bins) - 1 bins.

    Returns:
        float64 (len(bins) - 1,): per bin, the median over patches of the luma-weighted
        channel noise std (levels); NaN for a bin with fewer than 3 patches.
    """
    sigma = np.concatenate([p["sigma"] for p in patches]) if patches else np.zeros((0, 3))
    bright = np.concatenate([p["brightness"] for p in patches]) if patches else np.zeros(0)
    s = sigma @ np.array(LUMA_WEIGHTS)
    out = np.full(len(bins) - 1, math.nan)
    for i, (lo, hi) in enumerate(zip(bins[:-1], bins[1:])):
        sel = (bright >= lo) & (bright < hi)
        if sel.sum() >= 3:
            out[i] = float(np.median(s[sel]))
    return out


def block_mean(image: np.ndarray, scale: int) -> np.ndarray:
    """Average of ``scale`` x ``scale`` pixel blocks (the image cropped to whole blocks).

    Args:
        image: uint8 or float (H, W, 3) levels.
        scale: block side, pixels (1: unchanged, as float).

    Returns:
        float64 (H // scale, W // scale, 3) levels, unrounded (rounding would add noise).
    """
    a = _levels(image)
    h, w = a.shape[0] // scale * scale, a.shape[1] // scale * scale
    return a[:h, :w].reshape(h // scale, scale, w // scale, scale, 3).mean(axis=(1, 3))


def noise_at_scale(image: np.ndarray, scale: int, patch_px: int = 16, flat_quantile: float = 0.2) -> float:
    """Luma-weighted noise level after averaging ``scale`` x ``scale`` blocks.

    A camera's noise is rarely white: demosaicking and in-camera denoising spread it over
    neighbouring pixels, and 8-bit rounding adds a white floor of about 0.29 levels. White
    noise halves with each doubling of ``scale``; correlated noise shrinks less. So the levels
    at scales 1, 2, 4 describe both the amplitude and the grain. Patches are ``patch_px //
    scale`` (at least 4) blocks wide, so every scale looks at the same regions.

    Args:
        image: uint8 (H, W, 3) RGB.
        scale: block side, pixels (1, 2, 4, ...).

    Returns:
        float, levels: :func:`noise_sigma` of :func:`block_mean` weighted by
        :data:`LUMA_WEIGHTS`; NaN where no patch qualifies.
    """
    small = block_mean(_rgb(image), scale) if scale > 1 else _rgb(image)
    return float(noise_sigma(small, max(4, patch_px // scale), flat_quantile) @ np.array(LUMA_WEIGHTS))


def noise_correlation(image: np.ndarray, patch_px: int = 16, flat_quantile: float = 0.2) -> float:
    """How spatially correlated the noise is: :func:`noise_at_scale` 2 over scale 1.

    Args:
        image: uint8 (H, W, 3) RGB, at least 4 · patch_px on each side.

    Returns:
        float, dimensionless: ≈ 0.5 for white noise, more for noise spread over neighbouring
        pixels, above 1 for noise whose power lies mostly at low spatial frequencies (blotchy
        noise left by denoising); NaN for a noiseless image.
    """
    full = noise_at_scale(image, 1, patch_px, flat_quantile)
    return noise_at_scale(image, 2, patch_px, flat_quantile) / full if full > 0 else math.nan


def edge_profiles(image: np.ndarray, radius_px: int = 6, min_contrast: float = 40.0) -> np.ndarray:
    """Normalised luma profiles across strong, straight, isolated edges.

    Candidates are pixels where the horizontal (for vertical edges; the image is transposed for
    horizontal ones) Sobel gradient of the σ = 1 px smoothed luma is a local maximum, at least
    three times the other gradient, and the same holds one row above and below (a straight edge,
    not a corner). The raw luma profile across the edge, ``2 · radius_px + 1`` samples, is kept
    when its two ends (2 samples each) differ by at least ``min_contrast`` levels and are flat
    (each end's range under 25 % of the contrast); it is scaled to run from 0 (dark end) to
    1 (bright end), dark end first.

    Args:
        image: uint8 (H, W, 3) RGB.
        radius_px: half-length of a profile, pixels.
        min_contrast: smallest step between the profile's ends, luma levels.

    Returns:
        float64 (N, 2 · radius_px + 1) profiles, dimensionless (overshoot > 1, undershoot < 0).
    """
    y = luma(image)
    out = [_profiles_across_columns(a, radius_px, min_contrast) for a in (y, y.T)]
    return np.concatenate(out)


def _profiles_across_columns(y: np.ndarray, radius: int, min_contrast: float) -> np.ndarray:
    smooth = cv2.GaussianBlur(y, (0, 0), 1.0)
    gx = cv2.Sobel(smooth, cv2.CV_64F, 1, 0, ksize=3)
    gy = cv2.Sobel(smooth, cv2.CV_64F, 0, 1, ksize=3)
    ax = np.abs(gx)
    peak = (ax > 3 * np.abs(gy)) & (ax >= np.roll(ax, 1, axis=1)) & (ax > np.roll(ax, -1, axis=1))
    peak &= np.roll(peak, 1, axis=0) | np.roll(peak, (1, 1), axis=(0, 1)) | np.roll(peak, (1, -1), axis=(0, 1))
    peak &= np.roll(peak, -1, axis=0) | np.roll(peak, (-1, 1), axis=(0, 1)) | np.roll(peak, (-1, -1), axis=(0, 1))
    peak[:2], peak[-2:], peak[:, : radius + 1], peak[:, -radius - 1:] = False, False, False, False
    rows, cols = np.nonzero(peak)
    prof = y[rows[:, None], cols[:, None] + np.arange(-radius, radius + 1)]  # (N, 2r + 1)
    flip = prof[:, 0] > prof[:, -1]
    prof[flip] = prof[flip, ::-1]  # dark end first
    lo, hi = prof[:, :2], prof[:, -2:]
    contrast = hi.mean(axis=1) - lo.mean(axis=1)
    flat = (np.ptp(lo, axis=1) < 0.25 * contrast) & (np.ptp(hi, axis=1) < 0.25 * contrast)
    keep = (contrast >= min_contrast) & flat
    return (prof[keep] - lo[keep].mean(axis=1, keepdims=True)) / contrast[keep, None]


def edge_width_px(profiles: np.ndarray) -> np.ndarray:
    """10-90 % rise distance of each normalised edge profile (:func:`edge_profiles`).

    The crossings are linearly interpolated on the running maximum of the profile, so noise on
    the plateaus cannot cross twice. A Gaussian blur of std σ px widens an ideal step to
    2.563 σ; an ideal step sampled by pixels measures 0.8 px.

    Args:
        profiles: float64 (N, L) profiles running from 0 to 1.

    Returns:
        float64 (N,) widths, pixels.
    """
    p = np.maximum.accumulate(np.asarray(profiles, dtype=np.float64), axis=1)
    return _crossing(p, 0.9) - _crossing(p, 0.1)


def _crossing(p: np.ndarray, level: float) -> np.ndarray:
    """First fractional index where each non-decreasing row of p reaches ``level``."""
    i = np.argmax(p >= level, axis=1).clip(1, p.shape[1] - 1)
    a, b = p[np.arange(len(p)), i - 1], p[np.arange(len(p)), i]
    return i - 1 + np.clip((level - a) / np.maximum(b - a, 1e-12), 0.0, 1.0)


def edge_overshoot(profiles: np.ndarray) -> np.ndarray:
    """Sharpening halo of each normalised edge profile: how far it rises above its bright end.

    Args:
        profiles: float64 (N, L) profiles running from 0 to 1 (:func:`edge_profiles`).

    Returns:
        float64 (N,) overshoot, fraction of the edge's contrast (≥ 0; plateau noise adds a
        little even without sharpening).
    """
    p = np.asarray(profiles, dtype=np.float64)
    return np.maximum(p.max(axis=1) - 1.0, 0.0)


def blockiness(image: np.ndarray, block_px: int = 8) -> float:
    """JPEG blocking: the luma step across the 8x8 block grid over the step elsewhere.

    Mean |difference| of horizontally (and vertically) adjacent luma pixels that straddle a
    block boundary (columns 8k - 1 | 8k, the grid anchored at the top-left corner as in JPEG),
    divided by the mean over the other column offsets; the two directions are averaged. Only the
    flatter half of the pixel pairs (by their neighbourhood's gradient) is counted: on texture
    the image's own edges drown the blocking.

    Args:
        image: uint8 (H, W, 3) RGB, at least 2 blocks on each side.
        block_px: block size, pixels.

    Returns:
        float, dimensionless: ≈ 1 for an image never block-coded (or resampled since), > 1 for
        a JPEG (more for lower quality).
    """
    y = luma(image)
    smooth = cv2.GaussianBlur(y, (0, 0), 2.0)
    ratios = []
    for a, s in ((y, smooth), (y.T, smooth.T)):
        d = np.abs(np.diff(a, axis=1))
        act = np.abs(np.diff(s, axis=1))
        flat = act <= np.median(act)
        offset = np.arange(d.shape[1]) % block_px
        at = flat & (offset == block_px - 1)[None, :]
        off = flat & (offset != block_px - 1)[None, :]
        if not at.any() or not off.any():
            raise ValueError(f"image {image.shape[1]}x{image.shape[0]} is too small for {block_px}-px blocks")
        ratios.append(d[at].mean() / max(d[off].mean(), 1e-12))
    return float(np.mean(ratios))


def grey_world(image: np.ndarray) -> np.ndarray:
    """White balance by the grey-world assumption: channel means over the green mean.

    Args:
        image: uint8 (H, W, 3) RGB.

    Returns:
        float64 (2,): mean(R) / mean(G), mean(B) / mean(G) over pixels with no channel clipped
        (0 or 255); 1, 1 for a neutral image. NaN if every pixel is clipped.

    >>> grey_world(np.full((2, 2, 3), (100, 80, 40), np.uint8)).tolist()
    [1.25, 0.5]
    """
    image = _rgb(image)
    ok = ((image > 0) & (image < 255)).all(axis=2)
    if not ok.any():
        return np.full(2, math.nan)
    m = image[ok].astype(np.float64).mean(axis=0)
    return np.array([m[0] / m[1], m[2] / m[1]])


def exposure(image: np.ndarray) -> dict[str, float]:
    """Brightness and clipping.

    Args:
        image: uint8 (H, W, 3) RGB.

    Returns:
        ``mean_luma`` (levels), ``luma_std`` (levels, the global contrast),
        ``clipped_high_fraction`` (pixels with any channel at 255), ``clipped_low_fraction``
        (pixels with any channel at 0).
    """
    image = _rgb(image)
    y = luma(image)
    return {"mean_luma": float(y.mean()), "luma_std": float(y.std()),
            "clipped_high_fraction": float((image == 255).any(axis=2).mean()),
            "clipped_low_fraction": float((image == 0).any(axis=2).mean())}


def saturation(image: np.ndarray) -> float:
    """Mean HSV saturation, (max - min) / max of the channels, over pixels with max > 0.

    Args:
        image: uint8 (H, W, 3) RGB.

    Returns:
        float in [0, 1] (0 for grey images); NaN for an all-black image.

    >>> saturation(np.full((1, 1, 3), (200, 100, 100), np.uint8))
    0.5
    """
    image = _rgb(image).astype(np.float64)
    hi, lo = image.max(axis=2), image.min(axis=2)
    ok = hi > 0
    return float(((hi[ok] - lo[ok]) / hi[ok]).mean()) if ok.any() else math.nan


#: Keys of :func:`color_report`.
REPORT_KEYS = (
    "noise_r", "noise_g", "noise_b", "noise_2x", "noise_4x",
    "edge_width_px", "sharpest_edge_width_px", "edge_overshoot", "edges",
    "blockiness", "wb_r_over_g", "wb_b_over_g", "mean_luma", "luma_std", "clipped_high_fraction",
    "clipped_low_fraction", "saturation",
)


def color_report(image: np.ndarray) -> dict[str, float]:
    """Every statistic of this module for one image (keys :data:`REPORT_KEYS`).

    Noise: :func:`noise_sigma` per channel and :func:`noise_at_scale` 2 and 4; sharpness: median
    :func:`edge_width_px` and :func:`edge_overshoot` over the image's :func:`edge_profiles`
    (``edges``: how many), NaN with none, and ``sharpest_edge_width_px``, the 10th percentile of
    the widths: most edges of a scene are soft by themselves (shadows, shading, magnified
    textures), its sharpest ones (silhouettes, print) show the camera's own blur; then
    :func:`blockiness`, :func:`grey_world`, :func:`exposure` and :func:`saturation`.
    """
    image = _rgb(image)
    noise = noise_sigma(image)
    prof = edge_profiles(image)
    widths = edge_width_px(prof)
    wb = grey_world(image)
    report = {"noise_r": noise[0], "noise_g": noise[1], "noise_b": noise[2],
              "noise_2x": noise_at_scale(image, 2), "noise_4x": noise_at_scale(image, 4),
              "edge_width_px": float(np.median(widths)) if len(prof) else math.nan,
              "sharpest_edge_width_px": float(np.percentile(widths, 10)) if len(prof) else math.nan,
              "edge_overshoot": float(np.median(edge_overshoot(prof))) if len(prof) else math.nan,
              "edges": float(len(prof)), "blockiness": blockiness(image),
              "wb_r_over_g": wb[0], "wb_b_over_g": wb[1], **exposure(image), "saturation": saturation(image)}
    return {k: float(report[k]) for k in REPORT_KEYS}
