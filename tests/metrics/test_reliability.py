"""Raw-depth reliability labels and the precision / recall / F1 / ROC AUC of a map predicting
them, on hand-made arrays whose answers are worked out in the comments."""

import itertools
import math

import numpy as np
import pytest

from specdepth.metrics.reliability import (PooledReliability, label_stats, missing_baseline, pool_label_stats,
                                           reliability_labels, reliability_metrics, roc_auc)
from specdepth.truth import WRONG_DEPTH_M, WRONG_DEPTH_REL


def test_rule_constants():
    assert WRONG_DEPTH_M == 0.010 and WRONG_DEPTH_REL == 0.02


def test_labels_by_hand():
    truth = np.array([[0.5, 0.5, 0.5, 1.0, 1.0, 0.3, 0.0, 0.5]])
    raw = np.array([[0.0, 0.509, 0.511, 1.015, 1.025, 0.312, 0.7, np.nan]])
    # 0: missing; 1: 9 mm off, right; 2: 11 mm > 10 mm and > 2 % (10 mm), wrong;
    # 3: 15 mm > 10 mm but < 2 % of 1 m (20 mm), right; 4: 25 mm > 20 mm, wrong;
    # 5: 12 mm > 10 mm and > 2 % of 0.3 m (6 mm), wrong; 6: no truth, not counted; 7: NaN raw = missing
    lab = reliability_labels(raw, truth)
    assert lab.counted.tolist() == [[True] * 6 + [False, True]]
    assert lab.missing.tolist() == [[True, False, False, False, False, False, False, True]]
    assert lab.wrong.tolist() == [[False, False, True, False, True, True, False, False]]
    assert lab.unreliable.tolist() == [[True, False, True, False, True, True, False, True]]
    # too far and too near count alike
    near = reliability_labels(np.array([[0.489]]), np.array([[0.5]]))
    assert near.wrong.all()
    with pytest.raises(ValueError, match="one shape"):
        reliability_labels(raw, truth.T)


def test_label_stats_and_pooling():
    truth = np.array([[0.5, 0.5, 0.5, 0.5], [0.5, 0.0, 0.5, 0.5]])
    raw = np.array([[0.0, 0.6, 0.5, 0.5], [0.0, 0.0, 0.5, 0.5]])
    lab = reliability_labels(raw, truth)
    s = label_stats(lab)  # 7 pixels with truth: 2 missing, 1 wrong (0.6 vs 0.5)
    assert (s["count"], s["missing"], s["wrong"], s["unreliable"]) == (7, 2, 1, 3)
    assert s["missing_fraction"] == pytest.approx(2 / 7) and s["unreliable_fraction"] == pytest.approx(3 / 7)
    left = np.zeros(truth.shape, bool)
    left[:, :2] = True  # (0,0) missing, (0,1) wrong, (1,0) missing; (1,1) has no truth
    r = label_stats(lab, left)
    assert (r["count"], r["missing"], r["wrong"]) == (3, 2, 1) and r["wrong_fraction"] == pytest.approx(1 / 3)
    empty = label_stats(lab, np.zeros(truth.shape, bool))
    assert empty["count"] == 0 and math.isnan(empty["missing_fraction"])
    pooled = pool_label_stats([s, r, empty])  # counts summed, fractions of the sum
    assert (pooled["count"], pooled["missing"], pooled["wrong"]) == (10, 4, 2)
    assert pooled["unreliable_fraction"] == pytest.approx(0.6)


def _auc_by_pairs(scores, labels):
    pos = [s for s, t in zip(scores, labels) if t]
    neg = [s for s, t in zip(scores, labels) if not t]
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p, n in itertools.product(pos, neg))
    return wins / (len(pos) * len(neg))


def test_roc_auc_by_hand():
    labels = np.array([False, False, True, True])
    # positives 0.35, 0.8 against negatives 0.1, 0.4: 3 of the 4 pairs ordered right
    assert roc_auc(np.array([0.1, 0.4, 0.35, 0.8]), labels) == pytest.approx(0.75)
    assert roc_auc(np.array([0.0, 0.1, 0.2, 0.3]), labels) == 1.0
    assert roc_auc(np.array([0.3, 0.2, 0.1, 0.0]), labels) == 0.0
    assert roc_auc(np.full(4, 0.5), labels) == 0.5  # all ties: one half each
    # positives 0.4, 0.05 vs negatives 0.1, 0.4: (1 + 0.5 + 0 + 0) / 4, the tie counting half
    assert roc_auc(np.array([0.1, 0.4, 0.4, 0.05]), np.array([False, False, True, True])) == pytest.approx(0.375)
    assert math.isnan(roc_auc(np.array([0.1, 0.2]), np.array([True, True])))
    assert math.isnan(roc_auc(np.array([0.1, 0.2]), np.array([False, False])))
    rng = np.random.default_rng(0)
    scores = rng.integers(0, 5, 60) / 4.0  # many ties
    truth = rng.random(60) < 0.3
    assert roc_auc(scores, truth) == pytest.approx(_auc_by_pairs(scores, truth), abs=1e-12)
    with pytest.raises(ValueError, match="one size"):
        roc_auc(scores, truth[:-1])


def test_reliability_metrics_by_hand():
    prob = np.array([[0.9, 0.6, 0.2, 0.7], [0.1, 0.5, 0.4, 0.0]])
    target = np.array([[True, False, True, True], [False, True, False, True]])
    mask = np.array([[True, True, True, True], [True, True, True, False]])  # (1,3) not scored
    m = reliability_metrics(prob, target, mask)
    # scored: predicted (>= 0.5) 0.9 T, 0.6 F, 0.7 T, 0.5 T -> TP 3 of 4; positives 0.9, 0.2, 0.7, 0.5 -> 3 of 4
    assert (m["count"], m["positives"], m["predicted"]) == (7, 4, 4)
    assert m["precision"] == pytest.approx(0.75) and m["recall"] == pytest.approx(0.75)
    assert m["f1"] == pytest.approx(0.75) and m["threshold"] == 0.5
    # AUC: positives 0.9, 0.2, 0.7, 0.5 vs negatives 0.6, 0.1, 0.4: 3 + 1 + 3 + 2 = 9 of 12
    assert m["auc"] == pytest.approx(0.75)
    strict = reliability_metrics(prob, target, mask, threshold=0.8)  # only 0.9: P 1, R 1/4
    assert strict["precision"] == 1.0 and strict["recall"] == 0.25 and strict["f1"] == pytest.approx(0.4)
    none = reliability_metrics(np.zeros((1, 2)), np.array([[True, False]]))
    assert none["predicted"] == 0 and math.isnan(none["precision"]) and none["recall"] == 0.0
    assert none["f1"] == 0.0  # 2 TP / (predicted + positives)
    nothing = reliability_metrics(np.zeros((1, 2)), np.zeros((1, 2), bool))
    assert math.isnan(nothing["precision"]) and math.isnan(nothing["recall"]) and math.isnan(nothing["f1"])
    missed = reliability_metrics(np.array([[1.0, 0.0]]), np.array([[False, True]]))
    assert missed["precision"] == 0.0 and missed["recall"] == 0.0 and missed["f1"] == 0.0
    with pytest.raises(ValueError, match="NaN"):
        reliability_metrics(np.array([[np.nan]]), np.array([[True]]))


def test_pooled_equals_one_call_on_all_pixels():
    rng = np.random.default_rng(1)
    probs = [rng.random((3, 4)) for _ in range(3)]
    targets = [rng.random((3, 4)) < 0.4 for _ in range(3)]
    pooled = PooledReliability(0.3)
    for p, t in zip(probs, targets):
        pooled.add(p, t)
    assert pooled.result() == pytest.approx(reliability_metrics(np.hstack(probs), np.hstack(targets), threshold=0.3))


def test_missing_baseline_precision_one_recall_missing_share():
    truth = np.full((1, 6), 0.5)
    raw = np.array([[0.0, 0.0, 0.6, 0.5, 0.5, 0.5]])  # 2 missing, 1 wrong, 3 right
    lab = reliability_labels(raw, truth)
    assert missing_baseline(raw).tolist() == [[1, 1, 0, 0, 0, 0]]
    m = reliability_metrics(missing_baseline(raw), lab.unreliable, lab.counted)
    # finds both missing pixels and never a right one: P = 1, R = 2/3; AUC = (1 + R - FPR) / 2 = 5/6
    assert m["precision"] == 1.0 and m["recall"] == pytest.approx(2 / 3) and m["f1"] == pytest.approx(0.8)
    assert m["auc"] == pytest.approx(5 / 6)
