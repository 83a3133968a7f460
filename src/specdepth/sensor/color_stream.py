"""What a RealSense D435's colour stream does to a clean render: a seeded image model.

The generator's ``color.png`` is a clean Cycles render; a D435 photo (OV2740 sensor behind its
ISP) is auto-exposed, slightly blurred then sharpened, carries faint, blotchy, nearly grey noise
and arrives as YUYV. :func:`apply_color_stream` adds these in the camera's order: sRGB decoded to
linear light; exposure (auto-exposure to a target mean luma, then a random error in stops) and
white balance (random red and blue gains); lens blur; sensor noise in linear light (variance
``read_noise² + shot_noise² · x``, spatially correlated, per-pixel std kept) and the ISP's
unsharp mask; clip, sRGB, the stream's 8-bit YUYV (Y'CbCr 4:2:2), optionally JPEG.

Blur and noise are specified at a reference image height (the D435's 720 px stream): another
height is resized to it, blurred and noised there and resized back, so one parameter set fits
every D435 resolution (other cameras: :func:`reference_height_for`). Exposure, white balance and
JPEG act on the image as it is. Each step in full: ``docs/sensor/notes.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from specdepth.colorspace import REC601_LUMA, linear_to_srgb, srgb_to_linear
from specdepth.sensor.d435 import D435_COLOR_FX_848

#: Last entry of the colour stream's seed sequence (``[seed, index, COLOR_STREAM_STREAM]``):
#: keeps its draws apart from every other random stream of a sample.
COLOR_STREAM_STREAM = 0xC010


@dataclass(frozen=True)
class ColorStreamParams:
    """Every knob of :func:`apply_color_stream`. Signal levels are linear light as a fraction of
    white (1.0 = code 255); lengths ``*_px`` are pixels at ``reference_height_px``; gains are
    natural-log or log2 as named. Zero (or None) switches an effect off. The defaults are fitted
    so that ``benchmarks/color_stats.py`` measures simulated frames like the real D435 frames in
    ``../shared/realdata`` (noise at three scales, edge width and overshoot, clipping)."""

    #: Image height at which blur and noise are specified and applied (the D435's 1280x720
    #: colour stream). Other heights are resized to it and back.
    reference_height_px: int = 720

    # -- 2. exposure and white balance ------------------------------------------------------
    #: Auto-exposure target: the linear gain is chosen so the image's mean luma (encoded,
    #: levels 0..255) reaches this (real D435 frames average 110-140); None keeps the render's
    #: own exposure.
    exposure_target_luma: float | None = 115.0
    #: Auto-exposure gain limits: the gain stays within [1 / max, max] (a camera cannot expose
    #: without bound; a black render stays dark).
    exposure_max_gain: float = 8.0
    #: Std of the random exposure error, stops (log2 of the gain), after auto-exposure: the
    #: spread over the frames of one real tabletop scene.
    exposure_jitter_stops: float = 0.1
    #: Std of the natural log of the red and of the blue gain (independent; green fixed):
    #: auto-white-balance error (the same scene's spread of grey-world ratios bounds it).
    white_balance_jitter: float = 0.07

    # -- 3. optics --------------------------------------------------------------------------
    #: Gaussian blur std, pixels at the reference height (lens and demosaicking).
    blur_sigma_px: float = 0.5

    # -- 4. noise ---------------------------------------------------------------------------
    #: Signal-independent noise std, linear light (fraction of white).
    read_noise: float = 0.0005
    #: Photon noise std at white, linear light; at signal x it is ``shot_noise · √x``.
    shot_noise: float = 0.008
    #: Gaussian std, pixels at the reference height, over which the noise is spread (0: white
    #: noise). The per-pixel std is kept at the values above.
    noise_blur_sigma_px: float = 1.5
    #: Correlation between the R, G and B noise (demosaicking and the colour matrix mix the
    #: channels): 0 = independent channels, 1 = grey noise.
    noise_channel_correlation: float = 0.95

    #: ISP sharpening, an unsharp mask after the noise: x + amount · (x - blur(x)); 0: off.
    sharpen_amount: float = 0.8
    #: Gaussian std of the unsharp mask's blur, pixels at the reference height.
    sharpen_sigma_px: float = 1.5

    # -- 5. format and compression ----------------------------------------------------------
    #: Pass the image through the D435's YUYV stream format: 8-bit Y'CbCr (JPEG's full-range
    #: BT.601) with chroma shared by pixel pairs (4:2:2). Its rounding happens in Y', so, as in
    #: real frames, R, G and B carry nearly the same noise.
    chroma_422: bool = True
    #: JPEG quality (1..100, OpenCV, 4:2:0) drawn uniformly from this inclusive range; None:
    #: never compressed. ClearGrasp's D435 frames are 4:2:0 JPEGs with quality-95 tables.
    jpeg_quality: tuple[int, int] | None = (95, 95)
    #: Probability that a frame is JPEG-compressed (when ``jpeg_quality`` is set): real test
    #: frames come both ways (JPEG datasets, the raw stream).
    jpeg_probability: float = 0.5

    def __post_init__(self) -> None:
        if self.reference_height_px < 1:
            raise ValueError(f"reference_height_px must be >= 1, got {self.reference_height_px}")
        for name in ("exposure_jitter_stops", "white_balance_jitter", "blur_sigma_px", "read_noise", "shot_noise",
                     "noise_blur_sigma_px", "sharpen_amount", "sharpen_sigma_px"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.exposure_max_gain >= 1:
            raise ValueError(f"exposure_max_gain must be >= 1, got {self.exposure_max_gain}")
        if not 0 <= self.jpeg_probability <= 1:
            raise ValueError(f"jpeg_probability must be in [0, 1], got {self.jpeg_probability}")
        if not 0 <= self.noise_channel_correlation <= 1:
            raise ValueError(f"noise_channel_correlation must be in [0, 1], got {self.noise_channel_correlation}")
        if self.exposure_target_luma is not None and not 0 < self.exposure_target_luma < 255:
            raise ValueError(f"exposure_target_luma must be in (0, 255) or None, got {self.exposure_target_luma}")
        if self.jpeg_quality is not None:
            lo, hi = self.jpeg_quality
            if not 1 <= lo <= hi <= 100:
                raise ValueError(f"jpeg_quality must be (lo, hi) with 1 <= lo <= hi <= 100, got {self.jpeg_quality}")


#: Every effect off: :func:`apply_color_stream` returns its input unchanged.
IDENTITY = ColorStreamParams(exposure_target_luma=None, exposure_jitter_stops=0.0, white_balance_jitter=0.0,
                             blur_sigma_px=0.0, read_noise=0.0, shot_noise=0.0, noise_blur_sigma_px=0.0,
                             sharpen_amount=0.0, chroma_422=False, jpeg_quality=None)


def params_to_json(params: ColorStreamParams) -> dict:
    """The parameters as JSON-ready values (tuples as lists), as a scene description keeps them."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(params).items()}


def params_from_json(d: dict) -> ColorStreamParams:
    """The inverse of :func:`params_to_json`."""
    return ColorStreamParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def reference_height_for(fx_px: float, height_px: int) -> int:
    """``reference_height_px`` for a camera that is not one of the D435's modes.

    Blur and noise are fitted per pixel of the D435's 1280x720 colour stream (fx = 922.5 px);
    a camera whose pixels subtend another angle works at the height where its pixels match
    those: ``height_px · 922.5 / fx_px`` (615 px at 480 rows, scaled to 720). For the
    424x240 and 848x480 presets this is 720 (716 for 1280x720, whose fx the presets scale by
    width).

    Args:
        fx_px: the camera's focal length, pixels.
        height_px: its image height, pixels.

    Returns:
        int, pixels (at least 1).

    >>> reference_height_for(307.5, 240), reference_height_for(355.6, 256)
    (720, 664)
    >>> reference_height_for(615.0, 480)
    720
    """
    return max(1, int(round(height_px * D435_COLOR_FX_848 * 720 / 480 / fx_px)))


def color_stream_rng(seed: int, index: int) -> np.random.Generator:
    """The colour stream's random generator for sample ``index`` of a dataset with ``seed``."""
    return np.random.default_rng([int(seed), int(index), COLOR_STREAM_STREAM])


def apply_color_stream(
    color_srgb8: np.ndarray, rng: np.random.Generator, params: ColorStreamParams = ColorStreamParams()
) -> np.ndarray:
    """A clean render as the D435's colour stream would show it (the steps: module docstring).

    Args:
        color_srgb8: uint8 (H, W, 3) RGB, sRGB-encoded (the generator's ``color.png``).
        rng: the sample's generator (:func:`color_stream_rng`); the draws, in order: exposure
            error, white-balance gains, JPEG yes/no and quality, noise fields. The same
            generator state and input give the same bytes.
        params: the model.

    Returns:
        uint8 (H, W, 3) RGB, sRGB-encoded; ``color_srgb8`` itself (unchanged, not a copy) when
        every effect is off (:data:`IDENTITY`).
    """
    image = np.asarray(color_srgb8)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"color_srgb8 must be uint8 (H, W, 3) RGB, got {image.dtype} {image.shape}")
    p = params
    stops = rng.normal(0.0, p.exposure_jitter_stops) if p.exposure_jitter_stops > 0 else 0.0
    wb = np.exp(rng.normal(0.0, p.white_balance_jitter, 2)) if p.white_balance_jitter > 0 else np.ones(2)
    quality = None
    if p.jpeg_quality is not None:
        compress = rng.random() < p.jpeg_probability
        q = int(rng.integers(p.jpeg_quality[0], p.jpeg_quality[1] + 1))
        quality = q if compress else None
    spatial = p.blur_sigma_px > 0 or p.read_noise > 0 or p.shot_noise > 0 or p.sharpen_amount > 0
    if (not spatial and p.exposure_target_luma is None and stops == 0.0 and np.all(wb == 1.0) and quality is None
            and not p.chroma_422):
        return image

    linear = srgb_to_linear(image / 255.0)
    gain = auto_exposure_gain(image, p.exposure_target_luma, p.exposure_max_gain) * 2.0 ** stops
    linear = linear * (gain * np.array([wb[0], 1.0, wb[1]]))
    if spatial:
        linear = _at_reference_height(linear, p.reference_height_px, lambda x: _optics_and_noise(x, rng, p))
    encoded = linear_to_srgb(linear) * 255.0
    out = ycbcr422_roundtrip(encoded) if p.chroma_422 else np.rint(encoded).astype(np.uint8)
    if quality is not None:
        out = jpeg_roundtrip(out, quality)
    return out


def auto_exposure_gain(color_srgb8: np.ndarray, target_luma: float | None, max_gain: float) -> float:
    """Linear gain that brings an image's mean encoded luma (Rec. 601) to ``target_luma``.

    Args:
        color_srgb8: uint8 (H, W, 3) RGB, sRGB-encoded.
        target_luma: levels 0..255; None returns 1.
        max_gain: the gain stays within [1 / max_gain, max_gain].

    Returns:
        float gain, found by bisection on log2 gain: the mean luma of the gained, clipped and
        re-encoded image rises monotonically with the gain. Luma is linear in the encoded
        channels, so the mean is computed exactly from the three channel histograms.
    """
    if target_luma is None:
        return 1.0
    image = np.asarray(color_srgb8)
    counts = np.stack([np.bincount(image[..., c].ravel(), minlength=256) for c in range(3)])  # (3, 256)
    weights = np.array(REC601_LUMA)[:, None] * counts / max(counts[0].sum(), 1)
    levels = srgb_to_linear(np.arange(256) / 255.0)

    def mean_luma(log2_gain: float) -> float:
        return float((weights * (linear_to_srgb(levels * 2.0 ** log2_gain) * 255.0)).sum())

    lo, hi = -math.log2(max_gain), math.log2(max_gain)
    if mean_luma(hi) <= target_luma:
        return 2.0 ** hi
    if mean_luma(lo) >= target_luma:
        return 2.0 ** lo
    for _ in range(30):  # 2^-30 of the log range: far below one level
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mean_luma(mid) < target_luma else (lo, mid)
    return 2.0 ** (0.5 * (lo + hi))


def _at_reference_height(image: np.ndarray, ref_h: int, op) -> np.ndarray:
    """op applied to ``image`` resized to height ``ref_h`` (bicubic), area-resized back."""
    h, w = image.shape[:2]
    if h == ref_h:
        return op(image)
    ref_w = max(1, int(round(w * ref_h / h)))
    up = cv2.resize(image.astype(np.float32), (ref_w, ref_h), interpolation=cv2.INTER_CUBIC)
    down = cv2.resize(op(np.clip(up, 0.0, None)), (w, h), interpolation=cv2.INTER_AREA)
    return down.astype(np.float64)


def _optics_and_noise(linear: np.ndarray, rng: np.random.Generator, p: ColorStreamParams) -> np.ndarray:
    """Blur, signal-dependent noise, sharpening, on float (H, W, 3) linear light; float32 result."""
    x = linear.astype(np.float32)
    if p.blur_sigma_px > 0:
        x = cv2.GaussianBlur(x, (0, 0), p.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    if p.read_noise > 0 or p.shot_noise > 0:
        sigma = np.sqrt(p.read_noise**2 + p.shot_noise**2 * np.clip(x, 0.0, None))
        x = x + sigma * noise_field(x.shape, rng, p.noise_blur_sigma_px, p.noise_channel_correlation)
    if p.sharpen_amount > 0:
        x = x + p.sharpen_amount * (x - cv2.GaussianBlur(x, (0, 0), p.sharpen_sigma_px, borderType=cv2.BORDER_REFLECT))
    return np.clip(x, 0.0, 1.0)


def noise_field(shape: tuple[int, int, int], rng: np.random.Generator, blur_sigma_px: float,
                channel_correlation: float) -> np.ndarray:
    """Zero-mean, unit-std Gaussian noise, spatially correlated by a Gaussian blur.

    Args:
        shape: (H, W, 3).
        rng: generator; draws (H, W) for the shared field, then (H, W, 3).
        blur_sigma_px: Gaussian std of the spatial correlation, pixels (0: white).
        channel_correlation: c in [0, 1]: each channel is √c · shared + √(1 - c) · own, so the
            correlation between two channels is c.

    Returns:
        float32 (H, W, 3), per-pixel std 1 (the blur's variance loss is divided out).
    """
    h, w, _ = shape
    shared = rng.standard_normal((h, w, 1), dtype=np.float32)
    own = rng.standard_normal((h, w, 3), dtype=np.float32)
    n = math.sqrt(channel_correlation) * shared + math.sqrt(1.0 - channel_correlation) * own
    if blur_sigma_px > 0:
        n = cv2.GaussianBlur(n, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REFLECT)
        n /= _blurred_white_noise_std(blur_sigma_px)
    return n


def _blurred_white_noise_std(sigma_px: float) -> float:
    """Std of unit white noise after OpenCV's Gaussian blur of std ``sigma_px``: the L2 norm of
    the kernel, read off the blur of a centred impulse (so OpenCV's own kernel size applies)."""
    r = int(math.ceil(5 * sigma_px)) + 1
    impulse = np.zeros((2 * r + 1, 2 * r + 1), np.float32)
    impulse[r, r] = 1.0
    k = cv2.GaussianBlur(impulse, (0, 0), sigma_px, borderType=cv2.BORDER_CONSTANT)
    return float(np.sqrt(np.sum(k.astype(np.float64) ** 2)))


def ycbcr422_roundtrip(rgb_levels: np.ndarray) -> np.ndarray:
    """RGB through 8-bit full-range BT.601 Y'CbCr 4:2:2 (the YUYV format) and back.

    Args:
        rgb_levels: float or uint8 (H, W, 3) encoded RGB, levels 0..255.

    Returns:
        uint8 (H, W, 3) RGB: Y', Cb, Cr rounded to 8 bits, Cb and Cr averaged over horizontal
        pixel pairs (and rounded; a last odd column keeps its own), each pixel rebuilt from its
        Y' and its pair's chroma.
    """
    x = np.asarray(rgb_levels, dtype=np.float64)
    r, b = x[..., 0], x[..., 2]
    y = np.clip(np.rint(x @ np.array(REC601_LUMA)), 0, 255)
    cb = 128.0 + (b - y) * 0.564
    cr = 128.0 + (r - y) * 0.713
    w2 = x.shape[1] // 2 * 2
    for c in (cb, cr):
        c[:, :w2] = np.repeat(0.5 * (c[:, 0:w2:2] + c[:, 1:w2:2]), 2, axis=1)
    cb, cr = np.clip(np.rint(cb), 0, 255) - 128.0, np.clip(np.rint(cr), 0, 255) - 128.0
    out = np.stack([y + 1.402 * cr, y - 0.344136 * cb - 0.714136 * cr, y + 1.772 * cb], axis=-1)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def jpeg_roundtrip(rgb: np.ndarray, quality: int) -> np.ndarray:
    """uint8 (H, W, 3) RGB encoded as JPEG at ``quality`` (1..100) and decoded (OpenCV, 4:2:0)."""
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("OpenCV could not JPEG-encode the image")
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1])
