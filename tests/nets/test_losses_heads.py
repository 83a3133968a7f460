"""The losses of the extra heads and the object-weighted normal loss, against values computed by hand."""

import math

import pytest

torch = pytest.importorskip("torch")

from specdepth.nets.losses import angular_nll, mask_bce, normal_loss, task_loss  # noqa: E402


def _field(vec, h=1, w=2):
    return torch.tensor(vec, dtype=torch.float32).view(1, 3, 1, 1).expand(1, 3, h, w).clone()


def _nll(theta, kappa):
    return -math.log(kappa**2 + 1) + kappa * theta + math.log(1 + math.exp(-kappa * math.pi))


def test_angular_nll_is_bae_et_al():
    # -log(k^2 + 1) + k theta + log(1 + exp(-k pi)), by hand
    assert float(angular_nll(torch.tensor(0.5), torch.tensor(1.0))) == pytest.approx(-math.log(2) + 0.5 + math.log(
        1 + math.exp(-math.pi)), abs=1e-6)
    assert float(angular_nll(torch.tensor(0.0), torch.tensor(0.0))) == pytest.approx(math.log(2), abs=1e-7)
    assert float(angular_nll(torch.tensor(math.pi / 2), torch.tensor(3.0))) == pytest.approx(_nll(math.pi / 2, 3.0), abs=1e-5)
    # large kappa stays finite (softplus for log(1 + exp(-k pi)))
    assert math.isfinite(float(angular_nll(torch.tensor(0.01), torch.tensor(1e4))))
    # for a small error a larger kappa is better, for a large error a smaller one
    assert float(angular_nll(torch.tensor(0.05), torch.tensor(10.0))) < float(angular_nll(torch.tensor(0.05), torch.tensor(1.0)))
    assert float(angular_nll(torch.tensor(2.0), torch.tensor(0.5))) < float(angular_nll(torch.tensor(2.0), torch.tensor(5.0)))


def test_aleatoric_normal_loss_averages_the_nll():
    pred = _field([1, 0, 0])
    target = _field([1, 0, 0])
    target[0, :, 0, 1] = torch.tensor([0.0, 1.0, 0.0])  # pixel 2 is 90 degrees off
    kappa = torch.tensor([[[[2.0, 0.5]]]])
    expected = (_nll(0.0, 2.0) + _nll(math.pi / 2, 0.5)) / 2
    # the angle of pixel 1 is acos(1 - 1e-6) = 1.4e-3, not 0 (acos clamped as for kind="angle")
    expected += 2.0 * math.acos(1 - 1e-6) / 2
    assert float(normal_loss(pred, target, kind="aleatoric", kappa=kappa)) == pytest.approx(expected, abs=1e-5)
    with pytest.raises(ValueError, match="confidence"):
        normal_loss(pred, target, kind="aleatoric")


def test_weighted_normal_loss():
    pred = _field([1, 0, 0], w=4)
    target = _field([1, 0, 0], w=4)
    target[0, :, 0, 0] = torch.tensor([0.0, 1.0, 0.0])  # loss 1 on pixel 0, 0 elsewhere (cosine)
    assert float(normal_loss(pred, target)) == pytest.approx(0.25)
    w = torch.tensor([[[2.5, 0.5, 0.5, 0.5]]])  # object_weights(pixel 0 is the object, share 0.625)
    assert float(normal_loss(pred, target, weights=w)) == pytest.approx(2.5 / 4.0)
    # invalid pixels weigh nothing even with a weight
    valid = torch.tensor([[[False, True, True, True]]])
    assert float(normal_loss(pred, target, valid, weights=w)) == pytest.approx(0.0)


def test_mask_bce_hand_values():
    logits = torch.tensor([0.0, 2.0, -1.0]).view(1, 1, 1, 3)
    target = torch.tensor([1.0, 0.0, 0.0]).view(1, 1, 1, 3)
    per = [math.log(2), math.log(1 + math.exp(2)), math.log(1 + math.exp(-1))]
    assert float(mask_bce(logits, target)) == pytest.approx(sum(per) / 3, abs=1e-6)
    valid = torch.tensor([[[True, False, True]]])
    assert float(mask_bce(logits, target, valid)) == pytest.approx((per[0] + per[2]) / 2, abs=1e-6)
    assert float(mask_bce(logits, target, torch.zeros(1, 1, 3, dtype=torch.bool))) == 0.0


def test_task_loss_sums_the_heads_with_their_weights():
    h, w = 1, 4
    normals = _field([1, 0, 0], h, w)
    target = _field([1, 0, 0], h, w)
    target[0, :, 0, 0] = torch.tensor([0.0, 1.0, 0.0])
    zeros = torch.zeros(1, 1, h, w)
    batch = {"normals": target, "valid": torch.ones(1, h, w, dtype=torch.bool), "boundary": zeros.clone(),
             "object": torch.tensor([[[True, False, False, False]]]), "reliability": torch.ones(1, 1, h, w),
             "reliability_valid": torch.tensor([[[True, True, False, False]]]), "transparent": zeros.clone()}
    out = {"normals": normals, "boundary": zeros.clone(), "reliability": zeros.clone(), "transparent": zeros.clone()}
    total, parts = task_loss(out, batch, boundary_loss_weight=2.0, head_weights={"reliability": 3.0, "transparent": 0.5})
    ln2 = math.log(2)
    assert parts["normals"] == pytest.approx(0.25) and parts["boundary"] == pytest.approx(ln2)
    assert parts["reliability"] == pytest.approx(ln2) and parts["transparent"] == pytest.approx(ln2)
    assert float(total) == pytest.approx(0.25 + 2 * ln2 + 3 * ln2 + 0.5 * ln2, abs=1e-6)
    # objects weigh half the normal loss: the object pixel has weight 0.5 * 4 / 1 = 2 of a total of 4
    _, weighted = task_loss(out, batch, object_share=0.5)
    assert weighted["normals"] == pytest.approx(0.5)
    # the default (object_share 0) is today's plain mean, and the old two-head call is unchanged
    _, plain = task_loss({"normals": normals, "boundary": zeros.clone()}, batch)
    assert plain == {"normals": pytest.approx(0.25), "boundary": pytest.approx(ln2)}
