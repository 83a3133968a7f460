"""RGB-D networks in the pipeline: the raw depth reaches the network, the extra heads come back
at the depth's size, and a missing depth is one clear error."""

from __future__ import annotations

import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.scene.analytic import make_tabletop_scene

pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")

HEADS = ("confidence", "reliability", "transparent")


@pytest.fixture(scope="module")
def rgbd_weights(tmp_path_factory):
    """A random tiny RGB-D joint network with every head, as a .safetensors file with its card."""
    from specdepth.nets.models import build_model, save_weights

    model = build_model("joint", encoder="tu-resnet10t", decoder_channels=(16, 16, 8, 8, 8), seed=0, heads=HEADS,
                        in_channels=5).eval()
    path = tmp_path_factory.mktemp("rgbd") / "joint-rgbd.safetensors"
    card = {"input": {"mean": [0.5, 0.5, 0.5], "std": [0.25, 0.25, 0.25], "layout": "rgbd"}}
    save_weights(model, path, card, half=False)
    return path


def test_raw_depth_reaches_the_network_and_extras_come_back(rgbd_weights):
    from specdepth.pipeline import GuidancePredictor, correct_frame

    predictor = GuidancePredictor(rgbd_weights, scale="full", threads=1)
    assert predictor.needs_depth and predictor.describe()["input_layout"] == "rgbd"
    scene = make_tabletop_scene(96, 64, 3)
    raw = scene.raw_depth.astype(np.float32)
    guidance = predictor.predict(scene.color, scene.intrinsics, raw)
    assert set(guidance.extras) == set(HEADS)
    for name, value in guidance.extras.items():
        assert value.shape == (64, 96) and value.dtype == np.float32, name
    # another raw depth gives other maps: the depth is an input, not ignored
    other = predictor.predict(scene.color, scene.intrinsics, np.zeros_like(raw))
    assert np.abs(other.extras["reliability"] - guidance.extras["reliability"]).max() > 1e-4
    # the pipeline hands the frame's own raw depth to the network
    result = correct_frame(scene.color, raw, scene.intrinsics, predictor=predictor)
    np.testing.assert_allclose(result.normals, guidance.normals, atol=1e-5)
    with pytest.raises(InputError, match="needs the raw depth"):
        predictor.predict(scene.color, scene.intrinsics)
