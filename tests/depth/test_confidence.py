"""The learned removal's confidences: the data weight's logistic step, the normal weight from the
confidence head's kappa, the transparent rule, and the config's checks."""

import math

import numpy as np
import pytest

from specdepth.depth.confidence import (LearnedRemovalConfig, data_weight, expected_angle, learned_confidences,
                                        missing_heads)


def test_data_weight_is_a_logistic_step_in_log_odds():
    p = np.array([0.0, 0.1, 0.3, 0.6, 0.9, 1.0])
    c = data_weight(p, 0.6, 8.0)
    assert c[0] == 1.0 and c[-1] == 0.0 and c[3] == pytest.approx(0.5)
    assert np.all(np.diff(c) <= 0) and np.all(np.diff(c[1:]) < 0)
    # odds(0.3) / odds(0.6) = (3/7) / 1.5 = 2/7: c = 1 / (1 + (2/7)^8)
    assert c[2] == pytest.approx(1.0 / (1.0 + (2 / 7) ** 8), rel=1e-6)
    assert data_weight(np.array([0.3]), 0.6, 2.0)[0] < c[2]  # less steep: a trusted pixel loses more


def test_expected_angle_is_where_the_aleatoric_loss_is_minimal():
    """For the angle theta = expected_angle(kappa), the loss of Bae et al.,
    -log(k^2 + 1) + k theta + log(1 + exp(-k pi)), is minimal at k = kappa."""
    assert expected_angle(np.array([0.0]))[0] == pytest.approx(math.pi / 2)
    ks = np.linspace(0.01, 200, 200001)
    for kappa in (0.5, 2.0, 10.0, 50.0):
        theta = float(expected_angle(np.array([kappa]))[0])
        loss = -np.log1p(ks * ks) + ks * theta + np.log1p(np.exp(-ks * math.pi))
        assert ks[np.argmin(loss)] == pytest.approx(kappa, rel=2e-3)
    assert expected_angle(np.array([100.0]))[0] == pytest.approx(0.02, rel=1e-3)  # ~ 2 / kappa


def test_confidences_of_hand_made_heads():
    raw = np.array([[1.0, 1.0, 0.0, 1.0]], np.float32)
    extras = {"reliability": np.array([[0.01, 0.95, 0.5, 0.1]], np.float32),
              "transparent": np.array([[0.0, 0.0, 0.0, 0.9]], np.float32),
              "confidence": np.array([[0.0, 5.7, 100.0, 1e6]], np.float32)}
    config = LearnedRemovalConfig(reliability_midpoint=0.6, reliability_steepness=8.0, confidence_angle_deg=20.0,
                                  transparent_trust=0.05)
    c = learned_confidences(raw, extras, config)
    assert c.data[0, 0] > 0.999
    assert c.data[0, 1] == 0.0  # p = 0.95: c = 5e-5, below MIN_DATA_WEIGHT
    assert c.data[0, 2] == 0.0 and c.data[0, 3] == 0.0  # no raw depth; transparent, not trusted (0.1 > 0.05)
    assert c.dropped.tolist() == [[False, True, False, True]] and c.transparent[0, 3]
    assert learned_confidences(raw, extras, LearnedRemovalConfig(reliability_midpoint=0.95)).data[0, 1] == pytest.approx(0.5, abs=1e-5)
    theta = expected_angle(extras["confidence"])
    np.testing.assert_allclose(c.normals, 1 / (1 + (theta / math.radians(20)) ** 2), rtol=1e-5)
    assert c.normals[0, 0] < 0.2 and c.normals[0, 3] > 0.999
    trusted = learned_confidences(raw, extras, LearnedRemovalConfig(transparent_trust=0.2))
    assert trusted.data[0, 3] > 0 and not trusted.dropped[0, 3]
    off = learned_confidences(raw, extras, LearnedRemovalConfig(use_reliability=False, use_transparent=False,
                                                                use_confidence=False))
    assert off.normals is None and off.data.tolist() == [[1.0, 1.0, 0.0, 1.0]]


def test_heads_config_checks():
    assert missing_heads(LearnedRemovalConfig(), ["reliability"]) == ["confidence", "transparent"]
    assert missing_heads(LearnedRemovalConfig(use_confidence=False, use_transparent=False), ["reliability"]) == []
    with pytest.raises(ValueError, match="reliability_midpoint"):
        LearnedRemovalConfig(reliability_midpoint=1.0)
    with pytest.raises(ValueError, match="the learned removal needs the network heads transparent"):
        learned_confidences(np.ones((2, 2), np.float32), {"reliability": np.zeros((2, 2), np.float32),
                                                          "confidence": np.zeros((2, 2), np.float32)})
