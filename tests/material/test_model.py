"""The material network: shapes, value range, spec round trip, the loss (thesis IV.3)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("timm")

from specdepth.nets.material import (  # noqa: E402
    MATERIAL_OUTPUTS,
    build_material_model,
    material_from_spec,
    material_loss,
)
from specdepth.nets.models import model_from_spec, model_spec  # noqa: E402


@pytest.mark.parametrize("channels", [3, 6])
@pytest.mark.parametrize("outputs", [4, 5])
def test_output_shape_and_range(channels, outputs, one_torch_thread):
    model = build_material_model("resnet10t", channels, outputs, seed=0).eval()
    x = torch.randn(2, channels, 64, 64) * 3
    with torch.no_grad():
        y = model(x)
    assert y.shape == (2, outputs) and y.dtype == torch.float32
    assert float(y.min()) >= 0.0 and float(y.max()) <= 1.0
    assert model.outputs == MATERIAL_OUTPUTS[outputs]
    assert model.outputs[-3:] == ("r", "g", "b") and ("metallic" in model.outputs) == (outputs == 5)


def test_wrong_input_channels_raise(one_torch_thread):
    model = build_material_model("resnet10t", 6, 4, seed=0).eval()
    with pytest.raises(ValueError, match=r"\(B, 6, H, W\)"):
        model(torch.zeros(1, 3, 64, 64))


@pytest.mark.parametrize("kwargs", [dict(in_channels=4), dict(n_outputs=3), dict(encoder="no_such_net")])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        build_material_model(**({"encoder": "resnet10t"} | kwargs))


def test_spec_round_trip_through_models(one_torch_thread):
    model = build_material_model("resnet10t", 3, 5, seed=1)
    spec = model_spec(model)
    assert spec == {"task": "material", "arch": "regression", "encoder": "resnet10t", "in_channels": 3,
                    "outputs": ["metallic", "roughness", "r", "g", "b"], "stride": 1}
    again = model_from_spec(spec)
    assert type(again) is type(model) and again.outputs == model.outputs
    assert material_from_spec(spec).in_channels == 3


def test_seed_gives_same_weights():
    a, b = (build_material_model("resnet10t", 6, 4, seed=3) for _ in range(2))
    assert all(torch.equal(p, q) for p, q in zip(a.state_dict().values(), b.state_dict().values()))


def test_loss_is_mse_over_outputs_and_samples():
    pred = torch.tensor([[0.5, 0.0, 1.0, 0.2], [0.1, 0.1, 0.1, 0.1]])
    target = torch.tensor([[0.3, 0.0, 0.5, 0.2], [0.1, 0.4, 0.1, 0.1]])
    expected = ((0.2**2) + 0.5**2 + 0.3**2) / 8
    assert float(material_loss(pred, target)) == pytest.approx(expected, rel=1e-6)
    assert float(material_loss(target, target)) == 0.0
    with pytest.raises(ValueError):
        material_loss(pred, target[:, :3])


def test_loss_gradient_points_to_target():
    pred = torch.tensor([[0.8, 0.2]], requires_grad=True)
    material_loss(pred, torch.tensor([[0.5, 0.5]])).backward()
    assert np.allclose(pred.grad.numpy(), [[0.3, -0.3]])  # d/dp mean((p-t)^2) = 2(p-t)/2
