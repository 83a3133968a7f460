import math

import numpy as np
import pytest

from specdepth.metrics.common import mean_over_images
from specdepth.metrics.depth import depth_metrics
from specdepth.metrics.normals import normal_angle_errors, normal_metrics


def test_depth_metrics_by_hand():
    truth = np.array([[1.0, 2.0], [4.0, 0.0]])
    pred = np.array([[1.08, 2.0], [3.0, 5.0]])  # the last pixel has no truth: skipped
    m = depth_metrics(pred, truth)
    # errors 0.08, 0, -1 over 3 pixels; ratios 1.08, 1, 4/3
    assert m["count"] == 3
    assert m["mae"] == pytest.approx(1.08 / 3)
    assert m["rmse"] == pytest.approx(math.sqrt((0.0064 + 1.0) / 3))
    assert m["rel"] == pytest.approx((0.08 + 0 + 0.25) / 3)
    assert m["delta_1.05"] == pytest.approx(100 / 3)
    assert m["delta_1.10"] == pytest.approx(200 / 3)
    assert m["delta_1.25"] == pytest.approx(200 / 3)


def test_depth_metrics_prediction_holes_and_mask():
    truth = np.array([[1.0, 1.0, 2.0]])
    pred = np.array([[1.0, 0.0, 2.2]])
    m = depth_metrics(pred, truth)
    assert m["count"] == 2 and m["mae"] == pytest.approx(0.1) and m["delta_1.05"] == pytest.approx(50.0)
    strict = depth_metrics(pred, truth, require_prediction=False)
    assert strict["count"] == 3 and strict["mae"] == pytest.approx(1.2 / 3)
    assert strict["delta_1.25"] == pytest.approx(200 / 3) and strict["rel"] == pytest.approx(1.1 / 3)
    masked = depth_metrics(pred, truth, mask=np.array([[False, True, True]]))
    assert masked["count"] == 1 and masked["rmse"] == pytest.approx(0.2) and masked["rel"] == pytest.approx(0.1)
    empty = depth_metrics(pred, truth, mask=np.zeros((1, 3), bool))
    assert empty["count"] == 0 and math.isnan(empty["rmse"])
    with pytest.raises(ValueError, match="mask"):
        depth_metrics(pred, truth, mask=np.ones((3, 1), bool))
    with pytest.raises(ValueError, match="one shape"):
        depth_metrics(pred, truth.T)


def test_normal_metrics_by_hand():
    z = np.array([0.0, 0.0, -1.0])
    tilt = lambda deg: np.array([math.sin(math.radians(deg)), 0.0, -math.cos(math.radians(deg))])
    truth = np.stack([z, z, z, z, z])[None]
    pred = np.stack([tilt(0), tilt(10), 2 * tilt(20), tilt(45), np.zeros(3)])[None]  # last: no prediction
    angles = normal_angle_errors(pred, truth)
    np.testing.assert_allclose(angles, [0, 10, 20, 45], atol=1e-6)
    m = normal_metrics(pred, truth)
    assert m["count"] == 4
    assert m["mean"] == pytest.approx(18.75) and m["median"] == pytest.approx(15.0)
    assert m["pct_11_25"] == pytest.approx(50.0) and m["pct_22_5"] == pytest.approx(75.0)
    assert m["pct_30"] == pytest.approx(75.0)
    opposite = normal_angle_errors(-truth[:, :1], truth[:, :1])
    np.testing.assert_allclose(opposite, [180.0])
    masked = normal_metrics(pred, truth, mask=np.array([[False, True, False, True, True]]))
    assert masked["count"] == 2 and masked["mean"] == pytest.approx(27.5)


def test_mean_over_images_averages_per_image():
    a = {"rmse": 1.0, "mae": 0.5, "count": 10}
    b = {"rmse": 3.0, "mae": 1.5, "count": 30}
    empty = {"rmse": math.nan, "mae": math.nan, "count": 0}
    m = mean_over_images([a, b, empty])
    assert m == {"rmse": 2.0, "mae": 1.0, "count": 40, "images": 2}
    assert mean_over_images([])["images"] == 0


def test_removal_counts_and_result():
    from specdepth.metrics.removal import removal_counts, removal_result

    truth = np.full((2, 4), 0.5)
    truth[1, 3] = 0.0  # no truth: never counted
    raw = truth.copy()
    raw[0, :2] = 0.6  # wrong by 100 mm
    raw[0, 2] = 0.505  # off by 5 mm: not wrong
    raw[1, 3] = 0.9
    removed = np.zeros((2, 4), bool)
    removed[0, 0] = removed[0, 2] = removed[1, 3] = True
    c = removal_counts(removed, raw, truth)
    assert c == {"removed": 2, "removed_wrong": 1, "wrong": 2}
    r = removal_result(c)
    assert r["precision"] == 0.5 and r["recall"] == 0.5
    only_left = np.zeros((2, 4), bool)
    only_left[:, :1] = True
    assert removal_counts(removed, raw, truth, only_left) == {"removed": 1, "removed_wrong": 1, "wrong": 1}
    assert math.isnan(removal_result({"removed": 0, "removed_wrong": 0, "wrong": 0})["precision"])
