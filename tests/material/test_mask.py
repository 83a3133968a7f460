"""Mask fallbacks (depth: RANSAC table plane; photo: GrabCut) and mask checks."""

import cv2
import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.material.mask import check_mask, mask_from_depth, mask_grabcut, read_mask, table_plane


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def _tabletop_depth(w=120, h=90, holes=False):
    """A camera 0.6 m above a table, tilted 40 degrees down, a box of 8 cm on it, and a farther
    smaller box; planar depth by ray casting. Returns depth, intrinsics, truth mask of the near box."""
    k = Intrinsics(w, h, 100.0, 100.0, (w - 1) / 2, (h - 1) / 2)
    v, u = np.mgrid[:h, :w].astype(np.float64)
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1)
    tilt = np.radians(40)
    # camera frame -> world (z up): camera looks along its z, tilted down
    R = np.array([[1, 0, 0], [0, -np.sin(tilt), np.cos(tilt)], [0, -np.cos(tilt), -np.sin(tilt)]])
    d = rays @ R.T
    origin = np.array([0.0, 0.0, 0.6])
    t_table = np.where(d[..., 2] < 0, -origin[2] / np.minimum(d[..., 2], -1e-9), np.inf)
    t = t_table.copy()
    near = np.zeros((h, w), bool)
    for centre, half, is_near in (((0.0, 0.62, 0.04), 0.04, True), ((0.25, 1.1, 0.03), 0.03, False)):
        c = np.array(centre)
        lo, hi = c - half, c + half
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - origin) / d, (hi - origin) / d
        tn, tf = np.nanmax(np.minimum(t1, t2), -1), np.nanmin(np.maximum(t1, t2), -1)
        hit = (tn <= tf) & (tn > 0) & (tn < t)
        t = np.where(hit, tn, t)
        near = np.where(hit, is_near, near & ~hit)
    depth = np.where(np.isfinite(t), t * rays[..., 2], 0).astype(np.float32)  # planar z = t (ray z = 1)
    if holes:  # shiny-object holes, as a D435 leaves them
        depth[near & (np.add.outer(np.arange(h), np.arange(w)) % 7 == 0)] = 0
    return depth, k, near


@pytest.mark.parametrize("holes", [False, True])
def test_mask_from_depth_finds_the_near_object(holes):
    depth, k, truth = _tabletop_depth(holes=holes)
    mask = mask_from_depth(depth, k)
    assert _iou(mask, truth) > 0.85


def test_table_plane_is_found():
    depth, k, truth = _tabletop_depth()
    from specdepth.geometry.backproject import backproject

    points = backproject(depth, k)[(depth > 0) & ~truth]
    n, d, inliers = table_plane(points, 0.003)
    assert inliers > 0.9 and np.median(np.abs(points @ n - d)) < 1e-3
    assert -d > 0.3  # the camera is 0.6 m above the table, looking 40 degrees down: on the positive side


def test_mask_from_depth_errors():
    k = Intrinsics(40, 30, 40.0, 40.0, 19.5, 14.5)
    with pytest.raises(InputError, match="fewer than 100"):
        mask_from_depth(np.zeros((30, 40), np.float32), k)
    flat = np.full((30, 40), 0.5, np.float32)  # a wall facing the camera: nothing stands out
    with pytest.raises(InputError, match="give --mask"):
        mask_from_depth(flat, k)


def test_grabcut_finds_a_centred_object():
    rng = np.random.default_rng(0)
    h, w = 120, 160
    color = np.clip(rng.normal(90, 25, (h, w, 3)), 0, 255).astype(np.uint8)  # noisy grey-brown table
    truth = np.zeros((h, w), np.uint8)
    cv2.ellipse(truth, (80, 62), (30, 24), 0, 0, 360, 1, -1)
    truth = truth.astype(bool)
    color[truth] = (200, 40, 30)
    mask = mask_grabcut(color)
    assert _iou(mask, truth) > 0.9
    assert np.array_equal(mask, mask_grabcut(color))  # deterministic


def test_check_mask_refuses_bad_masks():
    good = np.zeros((4, 5), bool)
    good[1, 1] = True
    assert check_mask(good, (4, 5)).sum() == 1
    with pytest.raises(InputError, match="empty"):
        check_mask(np.zeros((4, 5)), (4, 5))
    with pytest.raises(InputError, match="whole image"):
        check_mask(np.ones((4, 5)), (4, 5))
    with pytest.raises(InputError, match="5x4 but the image is 6x4"):
        check_mask(good, (4, 6))


def test_read_mask_from_rgb_and_grey(tmp_path):
    m = np.zeros((8, 10), np.uint8)
    m[2:5, 3:7] = 255
    cv2.imwrite(str(tmp_path / "grey.png"), m)
    cv2.imwrite(str(tmp_path / "rgb.png"), np.dstack([np.zeros_like(m), m, np.zeros_like(m)]))
    for name in ("grey.png", "rgb.png"):
        assert read_mask(tmp_path / name, (8, 10)).sum() == 12
    (tmp_path / "bad.png").write_text("not an image")
    with pytest.raises(InputError, match="not a readable image"):
        read_mask(tmp_path / "bad.png", (8, 10))
