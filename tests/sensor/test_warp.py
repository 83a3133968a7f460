import numpy as np

from specdepth.camera import Intrinsics
from specdepth.sensor import D435Rig, visible_from, warp_depth

K = Intrinsics(80, 60, 70.0, 70.0, 39.5, 29.5)


def test_identity_warp_keeps_depth():
    depth = np.full(K.shape, 0.5, np.float32)
    np.testing.assert_allclose(warp_depth(depth, K, K, (0, 0, 0)), depth)


def test_plane_shifts_by_its_disparity_and_upsampling_leaves_no_holes():
    depth = np.full(K.shape, 0.5, np.float32)
    b = 0.05
    out = warp_depth(depth, K, K, (b, 0, 0))
    shift = K.fx * b / 0.5  # 7 px to the left
    assert np.all(out[:, : K.width - 8] == np.float32(0.5))
    assert np.all(out[:, K.width - 6:] == 0)
    assert abs((out[0] > 0).sum() - (K.width - shift)) <= 1
    big = K.scaled(160, 120)
    up = warp_depth(depth, K, big, (0, 0, 0))
    assert (up[2:-2, 2:-2] > 0).all()  # footprints cover the 2x grid


def test_visibility_finds_the_occluded_strip_behind_a_box():
    depth = np.full(K.shape, 1.0, np.float32)
    depth[20:40, 30:50] = 0.5  # a box 0.5 m in front of a wall 1 m away
    rig = D435Rig()
    seen = visible_from(depth, K, K, (rig.baseline_m, 0, 0))
    # a camera to the right misses the wall just left of the box: it shifts 7 px, the wall 3.5
    hidden = ~seen[25, 20:30]
    assert hidden[-3:].all() and not hidden[:5].any()
    assert seen[20:40, 30:50].all() and seen[25, 50:60].all()


def test_left_band_is_outside_the_right_view():
    depth = np.full(K.shape, 0.5, np.float32)
    seen = visible_from(depth, K, K, (0.05, 0, 0))
    # a pixel u is seen by the right camera at u - 7: the first 7 columns fall outside
    assert not seen[:, :6].any() and seen[:, 8:].all()
