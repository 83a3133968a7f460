import math

import cv2
import numpy as np
import pytest

from specdepth.eval.color_stats import (
    REPORT_KEYS,
    block_mean,
    blockiness,
    color_report,
    edge_overshoot,
    edge_profiles,
    edge_width_px,
    exposure,
    flat_patches,
    grey_world,
    luma,
    noise_at_scale,
    noise_by_brightness,
    noise_correlation,
    noise_sigma,
    saturation,
)


def _u8(a: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(a), 0, 255).astype(np.uint8)


def _grey(h=240, w=320, level=128.0) -> np.ndarray:
    return np.full((h, w, 3), level)


def _steps(sigma_px: float, h=120, w=240, period=40) -> np.ndarray:
    """Vertical bars (60 / 190 levels, 40 px period) blurred by a Gaussian of std sigma_px."""
    x = np.arange(w)
    row = np.where((x // (period // 2)) % 2 == 0, 60.0, 190.0)
    img = np.repeat(np.repeat(row[None, :, None], h, 0), 3, 2)
    return cv2.GaussianBlur(img, (0, 0), sigma_px) if sigma_px > 0 else img


@pytest.mark.parametrize("sigma", [1.0, 3.0, 6.0])
def test_noise_sigma_of_white_noise_on_flat_grey(sigma):
    rng = np.random.default_rng(1)
    img = _u8(_grey() + rng.normal(0, sigma, (240, 320, 3)))
    est = noise_sigma(img)
    # integer rounding adds 1/12 level² of variance
    assert est == pytest.approx(np.full(3, math.sqrt(sigma**2 + 1 / 12)), rel=0.06)


def test_noise_sigma_ignores_smooth_shading():
    rng = np.random.default_rng(2)
    v, u = np.mgrid[0:240, 0:320]
    ramp = (40 + 0.5 * u + 0.2 * v)[:, :, None] * np.ones(3)
    est = noise_sigma(_u8(ramp + rng.normal(0, 2.0, ramp.shape)))
    assert est == pytest.approx(np.full(3, math.sqrt(4 + 1 / 12)), rel=0.06)


def test_noise_sigma_skips_clipped_patches_and_measures_only_flat_ones():
    rng = np.random.default_rng(3)
    img = _grey() + rng.normal(0, 2.0, (240, 320, 3))
    img[:, :160] = 255.0  # clipped half: no noise visible, must not count
    p = flat_patches(_u8(img), 16, 1.0)
    assert len(p["sigma"]) == 150  # 15 x 10 patches on the right half only
    assert np.median(p["sigma"]) == pytest.approx(2.02, rel=0.06)
    assert np.all(p["brightness"] > 120)


def test_noise_by_brightness_follows_shot_noise():
    rng = np.random.default_rng(4)
    patches = []
    for level in (40.0, 100.0, 160.0, 220.0):
        sigma = 0.2 * math.sqrt(level)  # variance proportional to the signal
        patches.append(flat_patches(_u8(_grey(level=level) + rng.normal(0, sigma, (240, 320, 3)))))
    curve = noise_by_brightness(patches)
    expected = [math.sqrt(0.04 * lv + 1 / 12) for lv in (40, 100, 160, 220)]
    assert curve == pytest.approx(expected, rel=0.08)
    assert math.isnan(noise_by_brightness([])[0])


def test_noise_correlation_white_vs_blurred_noise():
    rng = np.random.default_rng(5)
    white = rng.normal(0, 4.0, (256, 320, 3))
    assert noise_correlation(_u8(_grey(256) + white)) == pytest.approx(0.5, abs=0.04)
    blurred = cv2.GaussianBlur(white, (0, 0), 1.5) * 6.0
    assert noise_correlation(_u8(_grey(256) + blurred)) > 1.0


@pytest.mark.parametrize("sigma", [1.0, 2.0])
def test_edge_width_of_gaussian_blurred_steps(sigma):
    img = _u8(_steps(sigma))
    prof = edge_profiles(img)
    assert len(prof) > 500  # 11 interior edges x ~116 rows
    assert np.median(edge_width_px(prof)) == pytest.approx(2.563 * sigma, rel=0.06)
    assert np.median(edge_overshoot(prof)) < 0.01


def test_edge_width_of_a_sharp_step_and_overshoot_of_a_sharpened_one():
    assert np.median(edge_width_px(edge_profiles(_u8(_steps(0.0))))) == pytest.approx(0.8, abs=0.01)
    soft = _steps(1.0)
    sharpened = soft + 1.0 * (soft - cv2.GaussianBlur(soft, (0, 0), 1.5))
    over = np.median(edge_overshoot(edge_profiles(_u8(sharpened))))
    assert 0.08 < over < 0.3


def test_edge_profiles_horizontal_edges_and_no_edges():
    img = _u8(_steps(1.0)).transpose(1, 0, 2).copy()  # horizontal bars
    assert np.median(edge_width_px(edge_profiles(img))) == pytest.approx(2.563, rel=0.06)
    assert len(edge_profiles(_u8(_grey()))) == 0


def test_blockiness_of_jpeg_and_of_a_clean_image():
    rng = np.random.default_rng(6)
    smooth = cv2.GaussianBlur(rng.normal(128, 40, (240, 320, 3)), (0, 0), 6.0)
    img = _u8(smooth + rng.normal(0, 1.0, smooth.shape))
    assert blockiness(img) == pytest.approx(1.0, abs=0.05)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 30])
    assert blockiness(cv2.imdecode(buf, cv2.IMREAD_COLOR)) > 1.3


def test_grey_world_exposure_saturation():
    img = np.zeros((10, 10, 3), np.uint8)
    img[:] = (120, 100, 50)
    img[0] = 255  # clipped row: left out of the white balance
    img[1, :5] = 0
    assert grey_world(img) == pytest.approx([1.2, 0.5])
    e = exposure(img)
    assert e["clipped_high_fraction"] == pytest.approx(0.1)
    assert e["clipped_low_fraction"] == pytest.approx(0.05)
    assert e["mean_luma"] == pytest.approx(float(luma(img).mean()))
    assert saturation(img[2:]) == pytest.approx(70 / 120)
    assert saturation(np.full((2, 2, 3), 90, np.uint8)) == 0.0


def test_color_report_keys_and_types():
    rng = np.random.default_rng(7)
    img = _u8(_steps(1.0, 128, 240) + rng.normal(0, 1.0, (128, 240, 3)))
    r = color_report(img)
    assert tuple(r) == REPORT_KEYS
    assert r["edge_width_px"] == pytest.approx(2.563 * math.sqrt(1.0), rel=0.1)
    with pytest.raises(ValueError, match="uint8"):
        color_report(img.astype(np.float32))


def test_noise_at_scale_halves_white_noise_per_doubling_and_block_mean():
    rng = np.random.default_rng(8)
    img = _u8(_grey(256, 320) + rng.normal(0, 4.0, (256, 320, 3)))
    s1, s2, s4 = (noise_at_scale(img, k) for k in (1, 2, 4))
    assert s2 / s1 == pytest.approx(0.5, abs=0.04)
    assert s4 / s1 == pytest.approx(0.25, abs=0.03)
    assert noise_correlation(img) == pytest.approx(s2 / s1)
    blocks = block_mean(np.arange(2 * 4 * 3, dtype=np.uint8).reshape(2, 4, 3), 2)
    assert blocks.shape == (1, 2, 3)
    assert blocks[0, 0].tolist() == [7.5, 8.5, 9.5]
