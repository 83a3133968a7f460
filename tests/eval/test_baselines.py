"""The classic hole fillers the pipeline is compared with."""

from __future__ import annotations

import numpy as np
import pytest

from specdepth.eval.baselines import joint_bilateral_fill, nearest_fill, telea_fill


def two_surfaces(width: int = 60, height: int = 20, edge: int = 30):
    """Left half colour A at 0.5 m, right half colour B at 0.8 m."""
    depth = np.where(np.arange(width)[None, :] < edge, 0.5, 0.8) * np.ones((height, 1))
    color = np.zeros((height, width, 3), np.uint8)
    color[:, :edge] = (200, 40, 40)
    color[:, edge:] = (40, 40, 200)
    return depth.astype(np.float32), color


@pytest.mark.parametrize("fill", [telea_fill, nearest_fill, lambda d: joint_bilateral_fill(d, two_surfaces()[1])])
def test_fillers_keep_raw_depth_and_fill_every_hole(fill):
    depth, _ = two_surfaces()
    raw = depth.copy()
    raw[5:15, 10:20] = 0.0
    raw[0, :] = 0.0
    out = fill(raw)
    assert out.dtype == np.float32 and out.shape == raw.shape
    assert np.all(out > 0)
    np.testing.assert_array_equal(out[raw > 0], raw[raw > 0])
    # a hole inside one flat surface gets that surface's depth (Telea: within 2 mm; its gradient
    # term on the millimetre grid wobbles)
    np.testing.assert_allclose(out[5:15, 10:20], 0.5, atol=0.0025)


def test_telea_interpolates_a_ramp():
    ramp = np.tile(np.linspace(0.4, 0.6, 80, dtype=np.float32), (30, 1))
    raw = ramp.copy()
    raw[10:20, 35:45] = 0.0
    out = telea_fill(raw)
    err = np.abs(out[10:20, 35:45] - ramp[10:20, 35:45])
    nearest_err = np.abs(nearest_fill(raw)[10:20, 35:45] - ramp[10:20, 35:45])
    assert err.max() < 0.008  # a 2.5 mm per pixel slope
    assert err.max() < 0.7 * nearest_err.max()  # nearest fill makes a 12 mm step in the middle


def test_joint_bilateral_follows_colour_where_nearest_does_not():
    depth, color = two_surfaces()
    raw = depth.copy()
    raw[:, 10:32] = 0.0  # a hole over the colour edge: left part A, two columns of B
    jbf = joint_bilateral_fill(raw, color)
    nearest = nearest_fill(raw)
    # column 29 is colour A (0.5 m) but nearest to the known B pixels at column 32
    assert np.allclose(nearest[:, 29], 0.8)
    np.testing.assert_allclose(jbf[:, 10:30], 0.5, atol=1e-6)
    np.testing.assert_allclose(jbf[:, 30:32], 0.8, atol=1e-6)


def test_fillers_on_empty_and_full_maps():
    depth, color = two_surfaces()
    for fill in (telea_fill, nearest_fill, lambda d: joint_bilateral_fill(d, color)):
        np.testing.assert_array_equal(fill(depth), depth)
        assert not fill(np.zeros_like(depth)).any()
    with pytest.raises(ValueError, match="uint8"):
        joint_bilateral_fill(depth, color.astype(np.float32))
