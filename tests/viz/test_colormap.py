"""colorize_depth and depth_range: an explicit, shared, outlier-robust depth colour scale."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colormaps

from specdepth.viz import colorize_depth, depth_range
from specdepth.viz.colormap import DEFAULT_CMAP


def cmap_rgb8(name: str, t: float) -> np.ndarray:
    return (np.asarray(colormaps[name](t)[:3]) * 255.0 + 0.5).astype(np.uint8)


@pytest.mark.parametrize("cmap", [DEFAULT_CMAP, "viridis"])
def test_near_is_first_colour_far_is_last_and_zero_is_black(cmap):
    depth = np.array([[0.0, 0.5, 1.0, 0.75], [0.2, 3.0, 0.5, 0.0]], np.float32)
    rgb = colorize_depth(depth, near=0.5, far=1.0, cmap=cmap)
    assert rgb.dtype == np.uint8 and rgb.shape == (2, 4, 3)
    first, last = cmap_rgb8(cmap, 0.0), cmap_rgb8(cmap, 1.0)
    np.testing.assert_array_equal(rgb[0, 1], first)  # == near
    np.testing.assert_array_equal(rgb[0, 2], last)  # == far
    np.testing.assert_array_equal(rgb[1, 0], first)  # nearer than near: clipped
    np.testing.assert_array_equal(rgb[1, 1], last)  # farther than far: clipped
    np.testing.assert_array_equal(rgb[0, 3], cmap_rgb8(cmap, 0.5))  # linear in between
    assert (rgb[0, 0] == 0).all() and (rgb[1, 3] == 0).all()  # no depth
    assert rgb[0, 1].any() and rgb[0, 2].any()  # the ends of the map are not black themselves


def test_non_finite_depth_is_black():
    rgb = colorize_depth(np.array([[np.nan, 0.7]], np.float32), 0.5, 1.0)
    assert (rgb[0, 0] == 0).all() and rgb[0, 1].any()


def test_depth_range_ignores_zeros_and_outliers():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.4, 0.9, (100, 100)).astype(np.float32)
    depth[:30] = 0.0  # no depth: must not pull near to 0
    depth[50, :5] = 60.0  # a few far outliers (0.07 % of the valid pixels)
    depth[51, :5] = 0.01
    near, far = depth_range(depth)
    assert 0.4 <= near < 0.42 and 0.88 < far <= 0.9
    assert isinstance(near, float) and isinstance(far, float)


def test_depth_range_is_shared_across_maps_and_skips_none():
    a = np.full((10, 10), 0.5, np.float32)
    b = np.full((10, 10), 2.0, np.float32)
    near, far = depth_range(a, None, b, percentiles=(0.0, 100.0))
    assert (near, far) == (0.5, 2.0)
    assert depth_range(a, b) == depth_range(b, a)


def test_depth_range_of_empty_and_constant_maps():
    assert depth_range(np.zeros((4, 4), np.float32)) == (0.0, 1.0)
    near, far = depth_range(np.full((4, 4), 0.8, np.float32))
    assert near < 0.8 < far and far - near == pytest.approx(0.02, abs=1e-6)
