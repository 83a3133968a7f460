import numpy as np
import pytest

from specdepth.camera import Intrinsics


def test_scaling_keeps_pixel_centres_consistent():
    k = Intrinsics(1280, 720, 921.0, 921.0, 642.0, 359.0)
    half = k.scaled(640, 360)
    assert half.fx == pytest.approx(460.5)
    # the image centre (edge-to-edge) stays the image centre
    assert (k.cx + 0.5) / k.width == pytest.approx((half.cx + 0.5) / half.width)
    back = half.scaled(1280, 720)
    assert back.cx == pytest.approx(k.cx) and back.cy == pytest.approx(k.cy)


def test_rays_backproject_the_principal_point_to_the_optical_axis():
    k = Intrinsics(5, 3, 10.0, 10.0, 2.0, 1.0)
    rays = k.rays()
    assert rays.shape == (3, 5, 3)
    np.testing.assert_allclose(rays[1, 2], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(rays[0, 4], [0.2, -0.1, 1.0])
