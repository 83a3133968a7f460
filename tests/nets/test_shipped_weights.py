"""The weights shipped in specdepth/nets/weights/ load offline, pass their hash check and
predict better than chance on a scene they never saw (the analytic tabletop renderer)."""

import importlib.util

import numpy as np
import pytest

from specdepth.nets.card import shipped_weights

pytestmark = pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch (specdepth[train])")


def test_shipped_joint_network_loads_and_predicts():
    from specdepth.metrics.normals import normal_metrics
    from specdepth.nets.predict import load_predictor
    from specdepth.scene.analytic import make_tabletop_scene

    weights = [p for p in shipped_weights() if p.suffix == ".safetensors"]
    assert weights, "no shipped weights in specdepth/nets/weights/"
    predictor = load_predictor(weights[0], threads=1)  # checks the SHA-256 against the card
    scene = make_tabletop_scene(width=160, height=120, seed=3)
    normals, boundary = predictor.predict(scene.color, scene.raw_depth)  # an RGB network ignores the depth
    assert normals.shape == (120, 160, 3) and boundary.shape == (120, 160)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-3)
    assert 0.0 <= boundary.min() and boundary.max() <= 1.0
    # an analytic scene is out of the training distribution; random unit normals towards the
    # camera would give a mean error near 60-90 degrees
    m = normal_metrics(normals, scene.normals, scene.depth > 0)
    print(f"shipped joint network on an analytic scene: {m}")
    assert m["mean"] < 45.0  # measured: 36.7 deg mean, 21.1 median (160x120, seed 3)


def test_shipped_weights_are_under_60_mb_together_and_float16():
    """All shipped weights files together stay under 60 MB (the package's budget); the
    .safetensors hold float16 and the .onnx graphs float16 weights (export-onnx --fp16)."""
    import json

    from specdepth.nets.card import card_path, shipped_classifiers

    files = shipped_weights()
    assert files
    total = sum(path.stat().st_size for path in files + shipped_classifiers())
    assert total < 60e6, f"shipped weights: {total / 1e6:.1f} MB together"
    for path in files:
        card = json.loads(card_path(path).read_text())
        if path.suffix == ".safetensors":
            assert card["dtype"] == "float16", path.name
        else:
            assert card["onnx"]["precision"] == "fp16", path.name
