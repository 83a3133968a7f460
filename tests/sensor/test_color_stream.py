import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import norm

from specdepth.colorspace import linear_to_srgb, srgb_to_linear
from specdepth.eval.color_stats import LUMA_WEIGHTS, blockiness, edge_overshoot, edge_profiles, edge_width_px, noise_sigma
from specdepth.sensor.color_stream import (
    IDENTITY,
    ColorStreamParams,
    apply_color_stream,
    auto_exposure_gain,
    color_stream_rng,
    noise_field,
    reference_height_for,
    ycbcr422_roundtrip,
)


def _scene(h=240, w=424, seed=0) -> np.ndarray:
    """A render-like image: smooth colour blobs and hard-edged rectangles."""
    rng = np.random.default_rng(seed)
    img = np.full((h, w, 3), 90.0) + 30 * np.sin(np.arange(w) / 37.0)[None, :, None]
    for _ in range(8):
        y, x = rng.integers(0, h - 40), rng.integers(0, w - 60)
        img[y : y + 40, x : x + 60] = rng.integers(20, 235, 3)
    return np.clip(img, 0, 255).astype(np.uint8)


def _slope(level: float) -> float:
    """d(sRGB level) / d(linear) at an 8-bit level."""
    x = srgb_to_linear(level / 255.0)
    return float((linear_to_srgb(x + 1e-6) - linear_to_srgb(x - 1e-6)) / 2e-6 * 255.0)


def test_same_seed_same_bytes_other_seed_other_bytes():
    img = _scene()
    a = apply_color_stream(img, color_stream_rng(3, 7))
    b = apply_color_stream(img, color_stream_rng(3, 7))
    c = apply_color_stream(img, color_stream_rng(3, 8))
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


@pytest.mark.parametrize("shape", [(240, 424, 3), (480, 848, 3), (37, 53, 3), (720, 128, 3)])
def test_shape_and_dtype(shape):
    img = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    params = ColorStreamParams(jpeg_quality=(80, 95))
    out = apply_color_stream(img, np.random.default_rng(1), params)
    assert out.shape == shape and out.dtype == np.uint8
    assert np.abs(out.astype(int) - img).mean() > 0


def test_identity_when_every_effect_is_off():
    img = _scene()
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert apply_color_stream(img, rng, IDENTITY) is img
    assert rng.bit_generator.state == state  # nothing drawn
    # only the exposure gain on, at gain 1: round trip through linear light is exact in 8 bits
    one = replace(IDENTITY, exposure_target_luma=None, exposure_jitter_stops=1e-300)
    assert np.array_equal(apply_color_stream(img, np.random.default_rng(0), one), img)


@pytest.mark.parametrize("level", [60, 128, 200])
def test_read_noise_on_flat_grey_matches_the_parameter(level):
    read = 0.01  # linear, fraction of white
    img = np.full((256, 320, 3), level, np.uint8)
    params = replace(IDENTITY, read_noise=read, reference_height_px=256)
    out = apply_color_stream(img, np.random.default_rng(2), params)
    expected = read * _slope(level)  # levels
    assert out.astype(float).std(axis=(0, 1)) == pytest.approx(np.full(3, math.sqrt(expected**2 + 1 / 12)), rel=0.05)
    # and the statistic that the defaults are fitted with sees the same
    assert noise_sigma(out) == pytest.approx(np.full(3, math.sqrt(expected**2 + 1 / 12)), rel=0.08)


def test_shot_noise_grows_with_the_square_root_of_the_signal():
    params = replace(IDENTITY, shot_noise=0.03, reference_height_px=200)
    sig = {}
    for level in (80, 200):
        out = apply_color_stream(np.full((200, 200, 3), level, np.uint8), np.random.default_rng(4), params)
        sig[level] = out.astype(float).std() / _slope(level)  # back to linear
    x = {lv: float(srgb_to_linear(lv / 255.0)) for lv in sig}
    assert sig[80] == pytest.approx(0.03 * math.sqrt(x[80]), rel=0.08)
    assert sig[200] == pytest.approx(0.03 * math.sqrt(x[200]), rel=0.08)


def test_noise_at_another_height_is_averaged_like_the_isp_does():
    # white noise made at 2x the height and area-averaged back: half the std
    params = replace(IDENTITY, read_noise=0.02, reference_height_px=400)
    out = apply_color_stream(np.full((200, 200, 3), 128, np.uint8), np.random.default_rng(5), params)
    expected = 0.02 * _slope(128) / 2
    assert out.astype(float).std() == pytest.approx(math.sqrt(expected**2 + 1 / 12), rel=0.08)


def test_noise_field_unit_std_and_channel_correlation():
    n = noise_field((300, 300, 3), np.random.default_rng(6), 1.5, 0.6)
    assert n.dtype == np.float32
    assert n.std(axis=(0, 1)) == pytest.approx(np.ones(3), rel=0.05)
    assert np.corrcoef(n[..., 0].ravel(), n[..., 2].ravel())[0, 1] == pytest.approx(0.6, abs=0.05)


def test_blur_widens_edges_as_stated():
    img = np.zeros((120, 240, 3), np.uint8)
    img[:, :] = np.where((np.arange(240) // 20) % 2 == 0, 50, 180)[None, :, None]
    params = replace(IDENTITY, blur_sigma_px=2.0, reference_height_px=120)
    out = apply_color_stream(img, np.random.default_rng(0), params)
    # the blur acts on linear light, so the encoded edge is a little asymmetric: within 10 %
    assert np.median(edge_width_px(edge_profiles(out))) == pytest.approx(2.563 * 2.0, rel=0.1)


def test_auto_exposure_reaches_its_target_within_the_gain_limit():
    dark = (_scene() * 0.5).astype(np.uint8)  # linear ≈ 0.2 x: gain ≈ 4.6 < 8
    params = replace(IDENTITY, exposure_target_luma=115.0)
    out = apply_color_stream(dark, np.random.default_rng(0), params)
    assert (out.astype(float) @ np.array(LUMA_WEIGHTS)).mean() == pytest.approx(115.0, abs=1.5)
    black = np.zeros((8, 8, 3), np.uint8)
    assert auto_exposure_gain(black, 115.0, 8.0) == 8.0
    assert auto_exposure_gain(np.full((8, 8, 3), 255, np.uint8), 115.0, 8.0) < 1.0
    assert auto_exposure_gain(black, None, 8.0) == 1.0


def test_jpeg_quality_gives_blocking():
    img = _scene()
    params = replace(IDENTITY, jpeg_quality=(30, 30), jpeg_probability=1.0, read_noise=0.004, reference_height_px=240)
    assert blockiness(apply_color_stream(img, np.random.default_rng(0), params)) > 1.2


@pytest.mark.parametrize("field,value", [("read_noise", -0.1), ("blur_sigma_px", -1.0), ("exposure_max_gain", 0.5),
                                         ("noise_channel_correlation", 1.5), ("jpeg_quality", (90, 80)),
                                         ("exposure_target_luma", 300.0), ("reference_height_px", 0)])
def test_bad_parameters_raise(field, value):
    with pytest.raises(ValueError, match=field):
        ColorStreamParams(**{field: value})


def test_bad_input_raises():
    with pytest.raises(ValueError, match="uint8"):
        apply_color_stream(np.zeros((4, 4, 3), np.float32), np.random.default_rng(0))


def test_sharpening_adds_the_overshoot_of_an_unsharp_mask():
    lo, hi = 50, 180
    img = np.zeros((120, 240, 3), np.uint8)
    img[:, :] = np.where((np.arange(240) // 20) % 2 == 0, lo, hi)[None, :, None]
    soft = replace(IDENTITY, blur_sigma_px=1.0, reference_height_px=120)
    sharp = replace(soft, sharpen_amount=1.0, sharpen_sigma_px=0.8)
    over = [np.median(edge_overshoot(edge_profiles(apply_color_stream(img, np.random.default_rng(0), p))))
            for p in (soft, sharp)]
    # the continuous model: a step in linear light blurred by N(0, 1), then x + (x - x * N(0, 0.8)),
    # encoded to sRGB; its peak over the bright plateau as a fraction of the encoded step
    t = np.linspace(-6, 6, 4001)
    a, b = srgb_to_linear(lo / 255), srgb_to_linear(hi / 255)
    blurred = a + (b - a) * norm.cdf(t / 1.0)
    sharpened = 2 * blurred - (a + (b - a) * norm.cdf(t / math.hypot(1.0, 0.8)))
    enc = linear_to_srgb(sharpened) * 255
    expected = (enc.max() - hi) / (hi - lo)
    assert over[0] < 0.01
    assert over[1] == pytest.approx(expected, rel=0.25)


def test_ycbcr422_keeps_flat_colour_and_shares_chroma_over_pixel_pairs():
    flat = np.full((6, 9, 3), (200, 100, 50), np.uint8)
    assert np.array_equal(ycbcr422_roundtrip(flat), flat)
    pairs = np.zeros((4, 8, 3), np.uint8)
    pairs[:, 0::2], pairs[:, 1::2] = (180, 120, 90), (90, 110, 140)
    out = ycbcr422_roundtrip(pairs).astype(int)
    # a pair shares Cb and Cr, so its two pixels differ by a grey step (Y' alone)
    diff = out[:, 0::2] - out[:, 1::2]
    assert np.ptp(diff, axis=-1).max() <= 2
    assert diff[..., 1].mean() == pytest.approx(np.dot(LUMA_WEIGHTS, (90, 10, -50)), abs=1.0)


def test_jpeg_probability_zero_never_compresses():
    img = _scene()
    never = replace(IDENTITY, jpeg_quality=(30, 30), jpeg_probability=0.0)
    assert np.array_equal(apply_color_stream(img, np.random.default_rng(0), never), img)


def test_defaults_on_a_render_sized_image_stay_close_to_the_input():
    # the defaults are a camera, not a filter: mean error a few levels, no colour cast
    img = _scene()
    out = apply_color_stream(img, color_stream_rng(0, 0))
    assert (out.astype(float) @ np.array(LUMA_WEIGHTS)).mean() == pytest.approx(115.0, abs=12.0)
    assert noise_sigma(out) == pytest.approx(np.full(3, noise_sigma(out).mean()), rel=0.2)


def test_reference_height_matches_pixel_angle_to_the_720p_stream():
    assert reference_height_for(307.5, 240) == 720  # d435_424x240
    assert reference_height_for(615.0, 480) == 720  # d435_848x480
    assert reference_height_for(613.2, 480) == 722  # the .bag's 640x480 colour calibration
    assert reference_height_for(355.6, 256) == 664  # square256: coarser pixels than the D435's
