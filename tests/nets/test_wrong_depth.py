"""The wrong-depth classifier: its ONNX graph computes the perceptron it was given, training runs
end to end on generator-like folders, the shipped classifier ranks wrong raw depth above right
depth better than the reliability head it refines, and a stale file is one clear error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from specdepth.depth.wrong_depth import FEATURES
from specdepth.errors import InputError
from specdepth.metrics.reliability import roc_auc
from specdepth.nets.wrong_depth import WrongDepthClassifier, export_onnx
from specdepth.scene.analytic import make_tabletop_scene


def test_roc_auc_counts_the_ordered_pairs():
    # pairs (positive, negative) ordered right: 3 of 4
    score = np.array([0.1, 0.4, 0.35, 0.8])
    label = np.array([False, False, True, True])
    assert roc_auc(score, label) == pytest.approx(3 / 4)
    assert roc_auc(np.array([0.2, 0.9, 0.1]), np.array([False, True, False])) == 1.0


def test_onnx_graph_is_the_normalised_perceptron(tmp_path):
    pytest.importorskip("onnx")
    rng = np.random.default_rng(0)
    f, h = len(FEATURES), 8
    layers = [(rng.normal(size=(h, f)), rng.normal(size=h)), (rng.normal(size=(h, h)), rng.normal(size=h)),
              (rng.normal(size=(1, h)), rng.normal(size=1))]
    mean, std = rng.normal(size=f), rng.uniform(0.5, 2.0, f)
    path = tmp_path / "wd.onnx"
    export_onnx(layers, mean, std, {"note": "test"}, path)
    x = rng.normal(size=(f, 5, 7)).astype(np.float32)
    got = WrongDepthClassifier(path).predict(x)
    z = (x.reshape(f, -1).T - mean) / std
    for i, (w, b) in enumerate(layers):
        z = z @ w.T + b
        z = np.maximum(z, 0) if i < len(layers) - 1 else z
    np.testing.assert_allclose(got.ravel(), 1 / (1 + np.exp(-z[:, 0])), rtol=1e-4, atol=1e-6)
    mask = np.zeros((5, 7), bool)
    mask[1, 2:5] = True
    masked = WrongDepthClassifier(path).predict(x, mask)
    assert (masked[~mask] == 0).all() and np.allclose(masked[mask], got[mask], atol=1e-6)


def test_a_classifier_of_other_features_is_refused(tmp_path):
    pytest.importorskip("onnx")
    rng = np.random.default_rng(1)
    path = tmp_path / "old.onnx"
    export_onnx([(rng.normal(size=(1, len(FEATURES))), np.zeros(1))], np.zeros(len(FEATURES)),
                np.ones(len(FEATURES)), {}, path)
    meta = __import__("onnx").load(str(path))
    meta.metadata_props[0].value = json.dumps({"features": ["brightness"]})
    __import__("onnx").save(meta, str(path))
    with pytest.raises(InputError, match="retrain it"):
        WrongDepthClassifier(path)


def test_training_runs_end_to_end(tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("segmentation_models_pytorch")
    from specdepth.eval.datasets import write_analytic_sample
    from specdepth.nets.models import build_model, save_weights
    from specdepth.nets.wrong_depth import WrongDepthTrainConfig, train

    model = build_model("joint", encoder="tu-resnet10t", decoder_channels=(16, 16, 8, 8, 8), seed=0,
                        heads=("confidence", "reliability", "transparent")).eval()
    net = tmp_path / "joint.safetensors"
    save_weights(model, net, {"input": {"mean": [0.5] * 3, "std": [0.25] * 3}}, half=False)
    for split, seeds in (("train", (1, 2)), ("val", (3,))):
        for i, seed in enumerate(seeds):
            write_analytic_sample(tmp_path / split / f"{i:06d}", make_tabletop_scene(96, 64, seed))
    out = tmp_path / "joint.wrong-depth.onnx"
    card = train(WrongDepthTrainConfig(data=str(tmp_path / "train"), val=str(tmp_path / "val"), output=str(out),
                                       network=str(net), pixels_per_scene=400, hidden=8, epochs=2, threads=1))
    assert out.is_file() and card["epoch"] in (1, 2) and len(card["val_bce"]) == 2
    assert 400 < card["train_pixels"] <= 800 and 0 <= card["val_auc"] <= 1  # half of them object pixels, when there are
    assert WrongDepthClassifier(out).card["training"]["hidden"] == 8


def test_shipped_classifier_beats_the_reliability_head():
    """On analytic frames (another renderer than the training scenes'), p(wrong) from the shipped
    classifier ranks the wrong raw pixels (> 10 mm off: mirrored patches, edges) above the right
    ones better than the reliability head alone (measured at 424x240, seed 3: AUC 0.919 against
    0.841)."""
    from specdepth.pipeline import GuidancePredictor

    predictor = GuidancePredictor(threads=1)
    assert predictor.wrong_depth is not None
    scene = make_tabletop_scene(424, 240, 3)
    guidance = predictor.predict(scene.color, scene.intrinsics, scene.raw_depth)
    has = scene.raw_depth > 0
    classifier = roc_auc(guidance.extras["reliability"][has], scene.wrong_mask[has])
    head = roc_auc(guidance.extras["reliability_head"][has], scene.wrong_mask[has])
    assert classifier > 0.88 and classifier > head + 0.05
    assert (guidance.extras["reliability"][~has] == 1.0).all()


def test_train_classifier_command_refuses_a_missing_dataset(tmp_path, capfd):
    pytest.importorskip("torch")
    from specdepth.cli.main import main

    rc = main(["train-classifier", "--data", str(tmp_path / "nowhere"), "--val", str(tmp_path), "-o",
               str(tmp_path / "c.onnx")])
    err = capfd.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1 and "nowhere" in err
    assert not (tmp_path / "c.onnx").exists()
