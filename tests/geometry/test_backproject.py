import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.geometry.backproject import backproject, point_cloud

K = Intrinsics(8, 6, 10.0, 12.0, 3.0, 2.0)


def test_backproject_matches_rays_and_principal_point_is_on_axis():
    depth = np.full(K.shape, 2.0, np.float32)
    points = backproject(depth, K)
    assert points.dtype == np.float32 and points.shape == (6, 8, 3)
    np.testing.assert_allclose(points[2, 3], [0.0, 0.0, 2.0])
    # pixel (u=7, v=0): x = 2 * (7 - 3) / 10, y = 2 * (0 - 2) / 12
    np.testing.assert_allclose(points[0, 7], [0.8, -1 / 3, 2.0], rtol=1e-6)
    np.testing.assert_allclose(points, 2.0 * K.rays(), rtol=1e-6)


def test_point_cloud_keeps_pixels_with_depth_and_their_colours():
    depth = np.zeros(K.shape, np.float32)
    depth[1, 2] = 1.0
    depth[4, 5] = 3.0
    depth[0, 0] = np.nan  # not a depth
    color = np.zeros(K.shape + (3,), np.uint8)
    color[1, 2] = (10, 20, 30)
    color[4, 5] = (40, 50, 60)
    points, colors = point_cloud(depth, K, color)
    assert points.shape == (2, 3) and points.dtype == np.float32
    np.testing.assert_allclose(points[1], [3.0 * 2 / 10, 3.0 * 2 / 12, 3.0], rtol=1e-6)
    np.testing.assert_array_equal(colors, [[10, 20, 30], [40, 50, 60]])
    assert colors.dtype == np.uint8
    assert point_cloud(depth, K)[1] is None


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="match the intrinsics"):
        backproject(np.ones((5, 8)), K)
    with pytest.raises(ValueError, match="color"):
        point_cloud(np.ones(K.shape), K, np.zeros((6, 8), np.uint8))
