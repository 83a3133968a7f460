import math

import cv2
import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.depth.cleanup import CleanupConfig, otsu_threshold, remove_wrong_depth
from specdepth.scene.analytic import make_tabletop_scene

K = Intrinsics(80, 60, 70.0, 70.0, 39.5, 29.5)
FRONT = np.array([0.0, 0.0, -1.0])
ONLY_BOUNDARY = CleanupConfig(remove_normal_disagreement=False, opening=False)
ONLY_NORMALS = CleanupConfig(remove_boundaries=False, opening=False)
ONLY_OPENING = CleanupConfig(remove_boundaries=False, remove_normal_disagreement=False)


def flat(z=0.5):
    return np.full(K.shape, z, np.float32)


def facing(normal=FRONT):
    return np.broadcast_to(np.asarray(normal, np.float32), K.shape + (3,)).copy()


def test_boundary_step_uses_otsu_and_reports_a_probability():
    prob = np.full(K.shape, 0.1, np.float32)
    prob[20:22, :] = 0.9
    prob[40, 10:20] = 0.6
    depth = flat()
    depth[21, :5] = 0  # already missing: not counted as removed
    result = remove_wrong_depth(depth, None, prob, K, ONLY_BOUNDARY)
    level, _ = cv2.threshold(np.rint(prob * 255).astype(np.uint8), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    assert result.boundary_threshold == pytest.approx(level / 255)
    assert 0.1 < result.boundary_threshold < 0.6
    expected = (prob > 0.5) & (depth > 0)
    np.testing.assert_array_equal(result.removed["boundary"], expected)
    assert result.counts == {"boundary": int(expected.sum()), "normal_angle": 0, "opening": 0}
    assert (result.depth[expected] == 0).all() and (result.depth[~expected] == depth[~expected]).all()
    assert result.depth.dtype == np.float32 and depth[20, 30] == 0.5  # input untouched


def test_fixed_threshold_and_constant_map():
    prob = np.full(K.shape, 0.1, np.float32)
    prob[20:22, :] = 0.9
    prob[40, 10:20] = 0.6
    fixed = remove_wrong_depth(flat(), None, prob, K, CleanupConfig(boundary_threshold=0.7, remove_normal_disagreement=False, opening=False))
    assert fixed.boundary_threshold == 0.7 and fixed.counts["boundary"] == 2 * 80
    assert otsu_threshold(np.full(K.shape, 0.3)) == pytest.approx(np.rint(0.3 * 255) / 255)
    none = remove_wrong_depth(flat(), None, np.full(K.shape, 0.3, np.float32), K, ONLY_BOUNDARY)
    assert none.counts["boundary"] == 0


def plane(normal, offset=0.5):
    normal = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    return (-offset / (K.rays() @ normal)).astype(np.float32), normal


def test_normal_step_removes_patches_tilted_more_than_30_degrees():
    depth = flat()
    tilt = lambda deg: np.array([math.sin(math.radians(deg)), 0.0, -math.cos(math.radians(deg))])
    steep, _ = plane(tilt(40), 0.5 * math.cos(math.radians(40)))  # crosses z = 0.5 on the axis
    mild, _ = plane(tilt(20), 0.5 * math.cos(math.radians(20)))
    depth[5:25, 30:50] = steep[5:25, 30:50]  # wrong: 40 degrees from the predicted normals
    depth[35:55, 30:50] = mild[35:55, 30:50]  # within 30 degrees: stays
    pred = facing()
    pred[8:12, 33:47] = 0  # no prediction there: not removed by this step
    result = remove_wrong_depth(depth, pred, None, K, ONLY_NORMALS)
    removed = result.removed["normal_angle"]
    inner = np.zeros(K.shape, bool)
    inner[6:24, 31:49] = True
    inner[8:12, 33:47] = False
    assert removed[inner].all()
    assert not removed[8:12, 33:47].any()
    assert not removed[36:54, 31:49].any()
    # nothing else goes but the patches' 1-pixel rims, where a small depth step (< 5 %, so taken
    # as one surface) makes a steep normal
    near = np.zeros(K.shape, bool)
    near[4:26, 29:51] = near[34:56, 29:51] = True
    assert not (removed & ~near).any()
    assert result.counts["normal_angle"] == removed.sum() and result.boundary_threshold is None


def test_opening_uses_a_5x5_disc():
    depth = np.zeros(K.shape, np.float32)
    depth[10:15, 10:15] = 0.5  # a 5x5 square keeps only the disc: 8 corner pixels go
    depth[30:33, 10:13] = 0.5  # a 3x3 speck goes
    depth[55, 5:70] = 0.5  # a 1-pixel line goes
    depth[20:50, 40:75] = 0.5  # a large region stays, less its corners (3 pixels each)
    result = remove_wrong_depth(depth, None, None, K, ONLY_OPENING)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)).astype(bool)
    np.testing.assert_array_equal(result.depth[10:15, 10:15] > 0, disc)
    assert not (result.depth[30:33, 10:13] > 0).any()
    assert not (result.depth[55] > 0).any()
    region = result.depth[20:50, 40:75] > 0
    corner = np.array([[False, False], [True, True]])  # OpenCV's 5x5 "ellipse" is not square-symmetric
    for view in (region[:2, :2], region[:2, -2:][:, ::-1], region[-2:, :2][::-1], region[-2:, -2:][::-1, ::-1]):
        np.testing.assert_array_equal(view, corner)
    assert region[2:-2].all() and region[:, 2:-2].all()
    assert result.counts["opening"] == 8 + 9 + 65 + 4 * 2


def test_steps_run_in_order_and_switch_off():
    depth = flat()
    prob = np.zeros(K.shape, np.float32)
    prob[30, :] = 1.0
    prob[31, :] = 1.0
    all_on = remove_wrong_depth(depth, facing(), prob, K)
    assert set(all_on.removed) == {"boundary", "normal_angle", "opening"}
    assert all_on.counts["boundary"] == 160 and all_on.counts["normal_angle"] == 0
    # a 2-row cut leaves the image edge rows next to it intact: opening has nothing to do
    assert all_on.counts["opening"] == 0
    prob[5:58, 5:75] = 1.0  # leaves a thin frame that the opening removes
    framed = remove_wrong_depth(depth, facing(), prob, K)
    assert framed.counts["opening"] > 0
    assert not (framed.removed["boundary"] & framed.removed["opening"]).any()
    off = remove_wrong_depth(depth, None, None, K, CleanupConfig(remove_boundaries=False, remove_normal_disagreement=False, opening=False))
    assert off.counts == {"boundary": 0, "normal_angle": 0, "opening": 0} and (off.depth == depth).all()


def test_input_checks():
    with pytest.raises(ValueError, match="predicted_normals must have shape"):
        remove_wrong_depth(flat(), np.zeros((60, 80)), np.zeros(K.shape), K)
    with pytest.raises(ValueError, match="boundary_prob must have shape"):
        remove_wrong_depth(flat(), facing(), np.zeros((80, 60)), K)
    with pytest.raises(ValueError, match="depth must have shape"):
        remove_wrong_depth(np.zeros((10, 10)), facing(), np.zeros(K.shape), K)
    with pytest.raises(ValueError, match="needed"):
        remove_wrong_depth(flat(), None, np.zeros(K.shape), K)
    with pytest.raises(ValueError):
        CleanupConfig(boundary_threshold=1.5)
    nan = flat()
    nan[3, 3] = np.nan
    assert remove_wrong_depth(nan, facing(), np.zeros(K.shape), K).depth[3, 3] == 0


def test_on_the_analytic_scene_with_perfect_predictions():
    s = make_tabletop_scene(424, 240, seed=4)
    result = remove_wrong_depth(s.raw_depth, s.normals, s.boundary, s.intrinsics)
    kept = result.depth > 0
    assert kept[s.reflection_mask].mean() < 0.01  # the mirrored patch is gone (measured: 2 of 2176 px left)
    good = (s.raw_depth > 0) & ~s.wrong_mask
    # Step (b) also takes correct depth whose pixel-scale noise tilts its normals past 30 degrees,
    # and the opening takes the specks left (docs/evaluation/README.md): measured 38 % of the
    # correct depth survives, 1.5 % of the wrong depth.
    assert kept[good].mean() > 0.3 and kept[good].mean() > 10 * kept[s.wrong_mask].mean()
    assert kept[s.wrong_mask].mean() < 0.5
    # a 0/1 map: Otsu puts the threshold at 0, so every boundary pixel with depth goes
    assert result.boundary_threshold == 0.0
    np.testing.assert_array_equal(result.removed["boundary"], (s.boundary > 0) & (s.raw_depth > 0))
    assert result.counts["boundary"] > 0
