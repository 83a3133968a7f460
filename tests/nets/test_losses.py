import math

import pytest

torch = pytest.importorskip("torch")

from specdepth.nets.losses import boundary_loss, normal_loss, task_loss  # noqa: E402


def _field(vec, h=2, w=3):
    return torch.tensor(vec, dtype=torch.float32).view(1, 3, 1, 1).expand(1, 3, h, w).clone()


def test_normal_loss_known_values():
    x, y, z = _field([1, 0, 0]), _field([0, 1, 0]), _field([0, 0, -1])
    assert float(normal_loss(x, x)) == pytest.approx(0.0, abs=1e-7)
    assert float(normal_loss(x, y)) == pytest.approx(1.0)  # perpendicular
    assert float(normal_loss(z, -z)) == pytest.approx(2.0)  # opposite
    assert float(normal_loss(x, y, kind="angle")) == pytest.approx(math.pi / 2, abs=1e-6)
    assert float(normal_loss(x, x, kind="angle")) == pytest.approx(0.0, abs=2e-3)  # acos clamped at 1 - 1e-6
    # an unnormalised prediction is normalised first
    assert float(normal_loss(3 * x, x)) == pytest.approx(0.0, abs=1e-7)


def test_normal_loss_averages_over_valid_pixels_only():
    pred = _field([1, 0, 0])
    target = _field([1, 0, 0])
    target[0, :, 0, 0] = torch.tensor([0.0, 1.0, 0.0])  # one perpendicular pixel of 6
    assert float(normal_loss(pred, target)) == pytest.approx(1 / 6)
    valid = torch.ones(1, 2, 3, dtype=torch.bool)
    valid[0, 0, 0] = False
    assert float(normal_loss(pred, target, valid)) == pytest.approx(0.0, abs=1e-7)
    target[0, :, 1, :] = 0.0  # zero target = no normal: skipped
    assert float(normal_loss(pred, target)) == pytest.approx(1 / 3)
    assert float(normal_loss(pred, torch.zeros_like(pred))) == 0.0
    with pytest.raises(ValueError, match="kind"):
        normal_loss(pred, target, kind="l2")


def test_weighted_bce_by_hand():
    logits = torch.tensor([0.0, 2.0, -1.0, 3.0]).view(1, 1, 2, 2)
    target = torch.tensor([1.0, 0.0, 1.0, 0.0]).view(1, 1, 2, 2)
    p = torch.sigmoid(logits).view(-1).tolist()
    t = target.view(-1).tolist()
    by_hand = [-(10 if ti else 1) * (math.log(pi) if ti else math.log(1 - pi)) for pi, ti in zip(p, t)]
    assert float(boundary_loss(logits, target)) == pytest.approx(sum(by_hand) / 4, rel=1e-6)
    assert float(boundary_loss(logits, target, boundary_weight=1.0)) == pytest.approx(
        float(torch.nn.functional.binary_cross_entropy_with_logits(logits, target)), rel=1e-6)
    valid = torch.tensor([[True, False], [True, False]]).view(1, 2, 2)
    assert float(boundary_loss(logits, target, valid)) == pytest.approx((by_hand[0] + by_hand[2]) / 2, rel=1e-6)


def test_joint_loss_is_the_weighted_sum():
    out = {"normals": _field([1, 0, 0]), "boundary": torch.zeros(1, 1, 2, 3)}
    batch = {"normals": _field([0, 1, 0]), "boundary": torch.zeros(1, 1, 2, 3)}
    total, parts = task_loss(out, batch, boundary_loss_weight=2.0)
    assert parts["normals"] == pytest.approx(1.0) and parts["boundary"] == pytest.approx(math.log(2))
    assert float(total) == pytest.approx(1.0 + 2.0 * math.log(2))
