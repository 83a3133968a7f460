import pytest

torch = pytest.importorskip("torch")
smp = pytest.importorskip("segmentation_models_pytorch")

from specdepth.nets import ENCODERS  # noqa: E402
from specdepth.nets.models import InferenceNet, build_model, padded_size  # noqa: E402


def test_every_candidate_encoder_is_an_smp_name():
    names = set(smp.encoders.get_encoder_names())
    assert set(ENCODERS) <= names


@pytest.mark.parametrize("task,arch,encoder", [
    ("normals", "unet", "resnet18"),
    ("boundaries", "unet", "mobilenet_v2"),
    ("joint", "unet", "efficientnet-b0"),
    ("joint", "deeplabv3", "resnet18"),
])
def test_output_shapes_and_unit_normals(task, arch, encoder):
    model = build_model(task, arch, encoder, seed=0).eval()
    x = torch.randn(2, 3, 64, 96)
    with torch.no_grad():
        out = model(x)
    expected = {"normals": 3, "boundary": 1}
    keys = {"normals": ["normals"], "boundaries": ["boundary"], "joint": ["normals", "boundary"]}[task]
    assert sorted(out) == sorted(keys)
    for key in keys:
        assert out[key].shape == (2, expected[key], 64, 96)
    if "normals" in out:
        assert torch.allclose(out["normals"].norm(dim=1), torch.ones(2, 64, 96), atol=1e-5)


def test_joint_shares_the_encoder_and_can_have_two_decoders():
    shared = build_model("joint", "unet", "resnet18", decoder_channels=(16, 16, 8, 8, 8), seed=0)
    separate = build_model("joint", "unet", "resnet18", joint_decoder="separate", decoder_channels=(16, 16, 8, 8, 8), seed=0)
    assert list(shared.decoders) == ["shared"] and sorted(separate.decoders) == ["boundary", "normals"]
    assert sum(p.numel() for p in separate.parameters()) > sum(p.numel() for p in shared.parameters())
    with torch.no_grad():
        probs = InferenceNet(separate).eval()(torch.randn(1, 3, 32, 32))
    assert len(probs) == 2 and float(probs[1].min()) >= 0 and float(probs[1].max()) <= 1


def test_same_seed_same_weights():
    a = build_model("normals", "unet", "resnet18", decoder_channels=(16, 16, 8, 8, 8), seed=3).state_dict()
    b = build_model("normals", "unet", "resnet18", decoder_channels=(16, 16, 8, 8, 8), seed=3).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_shape_error_says_what_to_pad_to():
    model = build_model("normals", "unet", "resnet18", decoder_channels=(16, 16, 8, 8, 8))
    with pytest.raises(ValueError, match=r"multiples of 32: pad to 448x256"):
        model(torch.zeros(1, 3, 240, 424))
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        model(torch.zeros(3, 64, 64))
    assert padded_size(240, 424, 32) == (256, 448)
    deeplab = build_model("normals", "deeplabv3", "resnet18")
    assert deeplab.stride == 8
    with pytest.raises(ValueError, match="multiples of 8: pad to 72x72"):
        deeplab(torch.zeros(2, 3, 66, 70))


def test_unknown_names_are_value_errors():
    with pytest.raises(ValueError, match="unknown encoder 'resnet7'"):
        build_model("normals", "unet", "resnet7")
    with pytest.raises(ValueError, match="task must be"):
        build_model("depth")
    with pytest.raises(ValueError, match="arch must be"):
        build_model("normals", "fpn")
