"""Boundary metrics of specdepth.metrics on cases whose answer is known by hand."""

import numpy as np
import pytest

from specdepth.metrics.boundaries import (
    BOUNDARY_THRESHOLDS,
    boundary_counts,
    boundary_metrics,
    boundary_ods,
    boundary_ois,
    tolerance_disc,
)
from specdepth.metrics.normals import PooledNormalMetrics, normal_angle_errors, normal_metrics


def _line(col, shape=(20, 20)):
    m = np.zeros(shape, bool)
    m[:, col] = True
    return m


def test_tolerance_disc_is_euclidean():
    disc = tolerance_disc(2.0)
    assert disc.shape == (5, 5) and disc.sum() == 13  # dx^2 + dy^2 <= 4
    assert disc[0, 2] and not disc[0, 1] and disc[1, 1]


def test_perfect_and_shifted_lines():
    truth = _line(10)
    assert boundary_metrics(truth, truth)["f1"] == 1.0
    within = boundary_metrics(_line(12), truth)  # 2 px off: still matched
    assert within["precision"] == 1.0 and within["recall"] == 1.0
    beyond = boundary_metrics(_line(13), truth)  # 3 px off: nothing matches
    assert beyond["precision"] == 0.0 and beyond["recall"] == 0.0 and beyond["f1"] == 0.0
    assert boundary_metrics(_line(13), truth, tolerance_px=3)["f1"] == 1.0


def test_precision_and_recall_by_hand():
    truth = _line(10)
    pred = _line(10) | _line(2)  # right line + a false one of the same length
    m = boundary_metrics(pred, truth)
    assert m["precision"] == 0.5 and m["recall"] == 1.0 and m["f1"] == pytest.approx(2 / 3)
    half = np.zeros((20, 20), bool)
    half[:10, 11] = True  # rows 0-9 one column off: finds truth rows 0-10 (1 + 1 <= 4; rows 11+ are >= sqrt(5) away)
    m = boundary_metrics(half, truth)
    assert m["precision"] == 1.0 and m["true_found"] == 11 and m["recall"] == pytest.approx(11 / 20)
    empty = boundary_metrics(np.zeros((20, 20)), truth)
    assert empty["precision"] == 0.0 and empty["recall"] == 0.0 and empty["f1"] == 0.0


def test_thresholds_and_ods():
    truth = _line(10)
    prob = np.zeros((20, 20), np.float32)
    prob[:, 10] = 0.8  # the true line, fairly sure
    prob[:, 3] = 0.4  # a false line, less sure
    counts = boundary_counts(prob, truth, (0.3, 0.5, 0.9))
    assert counts.tolist() == [[20, 40, 20, 20], [20, 20, 20, 20], [0, 0, 0, 20]]
    ods = boundary_ods(counts, (0.3, 0.5, 0.9))
    assert ods["ods_f"] == 1.0 and ods["ods_threshold"] == 0.5
    # pooled over two images: the second image's best threshold differs
    other = np.zeros((20, 20), np.float32)
    other[:, 10] = 0.3
    c2 = boundary_counts(other, truth, (0.3, 0.5, 0.9))
    ods = boundary_ods(counts + c2, (0.3, 0.5, 0.9))
    assert ods["ods_threshold"] == 0.3 and ods["ods_precision"] == pytest.approx(40 / 60) and ods["ods_recall"] == 1.0
    assert boundary_ois([counts, c2]) == pytest.approx(1.0)
    assert boundary_counts(prob, truth).shape == (len(BOUNDARY_THRESHOLDS), 4)
    with pytest.raises(ValueError, match=r"\(T, 4\)"):
        boundary_ods(counts)


def test_mask_excludes_pixels():
    truth = _line(10)
    pred = _line(10) | _line(2)
    mask = np.ones((20, 20), bool)
    mask[:, :5] = False
    assert boundary_metrics(pred, truth, mask=mask)["precision"] == 1.0


def test_pooled_normal_metrics_match_normal_metrics():
    rng = np.random.default_rng(0)
    pred = rng.normal(size=(2, 30, 40, 3))
    truth = rng.normal(size=(2, 30, 40, 3))
    pooled = PooledNormalMetrics()
    for i in range(2):
        pooled.add(normal_angle_errors(pred[i], truth[i]))
    exact = normal_metrics(pred, truth)
    got = pooled.result()
    assert got["count"] == exact["count"] == 2400
    for key in ("mean", "pct_11_25", "pct_22_5", "pct_30"):
        assert got[key] == pytest.approx(exact[key], rel=1e-9)
    assert abs(got["median"] - exact["median"]) <= 0.01
