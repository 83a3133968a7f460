"""The shipped material weights (specdepth/nets/weights/material-*.safetensors): card, hash check,
file size, and a prediction in range, so ``specdepth material`` works offline."""

import json

import numpy as np
import pytest

from specdepth.nets.card import WEIGHTS_DIR

SHIPPED = sorted(WEIGHTS_DIR.glob("material-*.safetensors"))


def test_material_weights_are_shipped():
    assert SHIPPED, f"no material-*.safetensors in {WEIGHTS_DIR}"


@pytest.mark.parametrize("weights", SHIPPED, ids=lambda p: p.stem)
def test_shipped_weights_load_and_predict(weights):
    pytest.importorskip("torch")
    pytest.importorskip("timm")
    from specdepth.nets.card import sha256_file
    from specdepth.nets.material_predict import MaterialPredictor

    card = json.loads(weights.with_suffix(".json").read_text())
    assert card["sha256"] == sha256_file(weights) and card["dtype"] == "float16"
    assert weights.stat().st_size < 50e6 and card["model"]["task"] == "material"
    assert card["training"]["data"]["samples"] >= 100 and "val_mse" in card["metrics"]
    p = MaterialPredictor(weights, threads=1)
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    mask = np.zeros((120, 160), bool)
    mask[30:90, 50:110] = True
    color[mask] = (180, 40, 30)  # a red object
    values = p.predict(color, mask)
    assert list(values) == card["model"]["outputs"] and all(0.0 <= v <= 1.0 for v in values.values())
    assert values["r"] > values["g"] and values["r"] > values["b"]  # it sees red


def test_default_weights_pick_by_outputs():
    from specdepth.material.estimate import default_weights
    from specdepth.nets.card import read_card

    for outputs in (4, 5):
        if any(len(read_card(w)["model"]["outputs"]) == outputs for w in SHIPPED):
            assert len(read_card(default_weights(outputs))["model"]["outputs"]) == outputs
    assert default_weights() in SHIPPED
