"""The Dataset's optional inputs and labels: RGB-D channels, object / reliability / transparent
labels, object-centred crops, and the object loss weights — on tiny hand-made sample folders."""

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from specdepth.errors import InputError  # noqa: E402
from specdepth.nets.config import Augment  # noqa: E402
from specdepth.nets.data import SampleDataset  # noqa: E402
from specdepth.nets.samples import DEPTH_SCALE_M, INPUT_CHANNELS, find_samples, object_crop_box  # noqa: E402
from specdepth.nets.weighting import object_weights  # noqa: E402
from specdepth.scene.sample import write_sample  # noqa: E402
from specdepth.truth import TRANSPARENT  # noqa: E402

NO_AUG = dict(mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0))
QUIET = Augment(blur_p=0.0, random_crop=False)  # flips only


def sample(h: int, w: int, seed: int = 0, raw: bool = True) -> dict:
    """A sample with a 'rect' object (id 2, transparent) and arrays that vary per pixel."""
    rng = np.random.default_rng(seed)
    depth = np.full((h, w), 0.8, np.float32) + np.arange(w, dtype=np.float32)[None] * 0.01
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = -1.0
    mask = np.zeros((h, w), np.uint8)
    mask[h // 4 : h // 2, w // 2 : w // 2 + w // 4] = 2
    classes = np.where(mask > 0, TRANSPARENT, 0).astype(np.uint8)
    boundary = np.zeros((h, w), bool)
    boundary[h // 4] = True
    out = {"color": rng.integers(0, 256, (h, w, 3), dtype=np.uint8), "depth": depth, "normals": normals,
           "mask": mask, "boundary": boundary, "material_class": classes}
    if raw:
        out["raw_depth"] = np.where(rng.random((h, w)) < 0.3, 0.0, rng.integers(300, 2000, (h, w)) / 1000.0)
    return out


def write(root, samples: list[dict]):
    for i, s in enumerate(samples):
        folder = root / f"{i:06d}"
        folder.mkdir(parents=True)
        write_sample(folder, s)
    return find_samples(root, "joint")


def test_rgbd_channels_are_depth_over_scale_and_validity(tmp_path):
    s = sample(8, 12)
    folders = write(tmp_path, [s])
    item = SampleDataset(folders, "joint", (12, 8), inputs="rgbd", **NO_AUG)[0]
    assert item["image"].shape == (INPUT_CHANNELS["rgbd"], 8, 12) and item["image"].dtype == torch.float32
    raw = np.round(s["raw_depth"] * 1000) * 0.001  # raw_depth.png holds millimetres
    assert np.allclose(item["image"][3].numpy(), raw / DEPTH_SCALE_M, atol=1e-6, rtol=0)
    assert np.array_equal(item["image"][4].numpy(), (raw > 0).astype(np.float32))
    assert np.array_equal(item["image"][3].numpy() == 0, item["image"][4].numpy() == 0)
    rgb = SampleDataset(folders, "joint", (12, 8), **NO_AUG)[0]
    assert torch.equal(item["image"][:3], rgb["image"])


def test_depth_and_labels_are_resized_by_nearest_neighbour(tmp_path):
    s = sample(16, 24)
    folders = write(tmp_path, [s])
    item = SampleDataset(folders, "joint", (12, 8), inputs="rgbd", labels=("object", "reliability", "transparent"),
                         **NO_AUG)[0]
    full = SampleDataset(folders, "joint", (24, 16), inputs="rgbd", labels=("object", "reliability", "transparent"),
                         **NO_AUG)[0]
    # a 2x shrink by nearest neighbour takes every second pixel: no value is blended
    assert torch.equal(item["image"][3:], full["image"][3:, ::2, ::2])
    assert set(np.unique(item["image"][3].numpy())) <= set(np.unique(full["image"][3].numpy()))
    for key in ("reliability", "transparent"):
        assert torch.equal(item[key], full[key][:, ::2, ::2])
    assert torch.equal(item["object"], full["object"][::2, ::2])
    assert torch.equal(item["reliability_valid"], full["reliability_valid"][::2, ::2])


def test_labels_follow_the_rules_on_hand_made_arrays(tmp_path):
    h, w = 2, 6
    truth = np.array([[0.5, 0.5, 0.5, 1.0, 1.0, 0.0], [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]], np.float32)
    # missing, wrong (15 mm > 10 mm and > 2 %), right (8 mm), 15 mm at 1 m (< 2 %), 25 mm at 1 m, no truth
    raw = np.array([[0.0, 0.515, 0.508, 1.015, 1.025, 0.7], [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]])
    mask = np.array([[0, 1, 1, 0, 3, 3], [0, 0, 0, 0, 0, 0]], np.uint8)
    classes = np.array([[0, 1, 2, 3, 3, 0], [0, 0, 0, 0, 0, 3]], np.uint8)
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = -1
    folders = write(tmp_path, [{"color": np.zeros((h, w, 3), np.uint8), "depth": truth, "normals": normals,
                                "mask": mask, "boundary": np.zeros((h, w), bool), "material_class": classes,
                                "raw_depth": raw}])
    item = SampleDataset(folders, "joint", (w, h), labels=("object", "reliability", "transparent"), **NO_AUG)[0]
    assert item["image"].shape == (3, h, w)
    assert item["object"].dtype == torch.bool and item["object"].tolist() == (mask > 0).tolist()
    assert item["reliability"].shape == (1, h, w) and item["reliability"].dtype == torch.float32
    assert item["reliability"][0].tolist() == [[1, 1, 0, 0, 1, 0], [0] * 6]
    assert item["reliability_valid"].tolist() == (truth > 0).tolist()
    assert item["transparent"][0].tolist() == (classes == TRANSPARENT).astype(float).tolist()
    assert set(SampleDataset(folders, "joint", (w, h), labels=("transparent",), **NO_AUG)[0]) == {
        "image", "normals", "valid", "boundary", "index", "transparent"}


def test_labels_and_depth_flip_with_the_image(tmp_path):
    s = sample(8, 12)
    folders = write(tmp_path, [s])
    plain = SampleDataset(folders, "joint", (12, 8), inputs="rgbd", labels=("object",), **NO_AUG)[0]
    flips = set()
    for seed in range(8):
        item = SampleDataset(folders, "joint", (12, 8), inputs="rgbd", labels=("object",), augment=QUIET, seed=seed,
                             **NO_AUG)[0]
        flipped = not torch.equal(item["image"], plain["image"])
        flips.add(flipped)
        expect = plain if not flipped else {k: plain[k].flip(-1) for k in ("image", "object", "boundary")}
        for key in ("image", "object", "boundary"):
            assert torch.equal(item[key], expect[key])
    assert flips == {True, False}


def test_object_crop_box_holds_the_object_and_is_deterministic():
    mask = np.zeros((240, 424), np.uint8)
    mask[150:170, 300:312] = 5  # 12 x 20 px
    mask[10:14, 10:60] = 7  # 50 x 4 px
    size = (128, 96)
    boxes = []
    for seed in range(60):
        top, left, ch, cw = box = object_crop_box(mask, size, np.random.default_rng(seed))
        assert box == object_crop_box(mask, size, np.random.default_rng(seed))
        assert 0 <= top and top + ch <= 240 and 0 <= left and left + cw <= 424
        assert abs(cw / ch - 128 / 96) < 0.05
        inside = mask[top : top + ch, left : left + cw]
        held = [i for i in (5, 7) if (inside == i).sum() == (mask == i).sum()]
        assert held  # the chosen object is inside the crop, whole
        boxes.append(box)
    assert len(set(boxes)) > 30
    assert object_crop_box(np.zeros((240, 424), np.uint8), size, np.random.default_rng(0)) is None


def test_object_crop_size_follows_the_scale_and_is_clamped():
    mask = np.zeros((240, 424), np.uint8)
    mask[60:108, 200:236] = 1  # 36 x 48 px: the crop of aspect 1 holding it is 48 x 48
    sides = set()
    for seed in range(20):
        top, left, ch, cw = object_crop_box(mask, (64, 64), np.random.default_rng(seed), scale=(2.0, 2.5))
        assert ch == cw and 96 <= cw <= 120 and top <= 60 and top + ch >= 108 and left <= 200 and left + cw >= 236
        sides.add(cw)
    assert len(sides) > 5
    big = np.ones((240, 424), np.uint8)  # an object filling the frame: the largest crop
    assert object_crop_box(big, (64, 64), np.random.default_rng(0))[2:] == (240, 240)
    dot = np.zeros((240, 424), np.uint8)
    dot[120, 200] = 1  # a 1-px object: at most 4x zoom over the whole-frame crop
    assert object_crop_box(dot, (64, 64), np.random.default_rng(0))[2:] == (60, 60)


def test_object_crops_in_the_dataset(tmp_path):
    samples = [sample(48, 64, seed=i, raw=False) for i in range(3)]
    samples.append(dict(samples[0], mask=np.zeros((48, 64), np.uint8)))  # no object: whole-frame crop
    folders = write(tmp_path, samples)
    args = dict(task="joint", size=(32, 24), labels=("object",), **NO_AUG)
    whole = SampleDataset(folders, **args)
    crops = SampleDataset(folders, object_crop_p=1.0, seed=3, **args)
    again = SampleDataset(folders, object_crop_p=1.0, seed=3, **args)
    for i in range(3):
        # the object's box is 1/16 of the frame; the crop is 1.5 to 3 times the box: share >= 1/9
        assert crops[i]["object"].float().mean() > 1.5 * whole[i]["object"].float().mean()
        assert all(torch.equal(crops[i][k], again[i][k]) for k in ("image", "object", "normals", "boundary"))
        assert crops[i]["image"].shape == (3, 24, 32)
    assert all(torch.equal(crops[3][k], whole[3][k]) for k in ("image", "object", "normals", "boundary"))
    again.set_epoch(1)
    assert any(not torch.equal(crops[i]["image"], again[i]["image"]) for i in range(3))
    assert "mask" not in SampleDataset(folders, object_crop_p=0.0, **args).extra


def test_defaults_and_extras_leave_the_task_tensors_unchanged(tiny_data, tmp_path):
    folders = find_samples(tiny_data["train"], "joint")
    for augment in (None, Augment()):
        base = dict(task="joint", size=(48, 32), mean=(0.5, 0.4, 0.3), std=(0.2, 0.25, 0.3), augment=augment,
                    jitter=augment is not None, seed=5)
        a = SampleDataset(folders, **base)
        b = SampleDataset(folders, inputs="rgb", labels=(), object_crop_p=0.0, **base)
        for i in range(3):
            assert set(a[i]) == {"image", "normals", "boundary", "valid", "index"}
            assert all(torch.equal(a[i][k], b[i][k]) for k in ("image", "normals", "boundary", "valid"))
    # validation items as documented: the centred 64 x 43 crop of the 64 x 64 colour, area-averaged (uint8)
    from specdepth.io import read_color

    color = cv2.resize(read_color(folders[0] / "color.png")[10:53], (48, 32), interpolation=cv2.INTER_AREA)
    expect = (color.astype(np.float32) / 255.0 - np.float32([0.5, 0.4, 0.3])) / np.float32([0.2, 0.25, 0.3])
    image = SampleDataset(folders, "joint", (48, 32), (0.5, 0.4, 0.3), (0.2, 0.25, 0.3))[0]["image"]
    assert np.array_equal(image.numpy().transpose(1, 2, 0), expect)
    s = [sample(32, 48, seed=i) for i in range(2)]
    own = write(tmp_path, s)
    base = dict(task="joint", size=(24, 16), mean=(0.5, 0.4, 0.3), std=(0.2, 0.25, 0.3), augment=Augment(), jitter=True,
                seed=2)
    plain = SampleDataset(own, **base)
    rich = SampleDataset(own, inputs="rgbd", labels=("object", "reliability", "transparent"), **base)
    for i in range(2):
        assert torch.equal(plain[i]["image"], rich[i]["image"][:3])
        assert all(torch.equal(plain[i][k], rich[i][k]) for k in ("normals", "boundary", "valid"))


def test_missing_raw_depth_and_unknown_names(tmp_path):
    folders = write(tmp_path, [sample(8, 8, raw=False)])
    with pytest.raises(InputError, match=r"000000.*raw_depth\.png.*--sensor rules"):
        find_samples(tmp_path, "joint", inputs="rgbd")
    with pytest.raises(InputError, match=r"000000.*--sensor rules"):
        SampleDataset(folders, "joint", (8, 8), inputs="rgbd", **NO_AUG)[0]
    with pytest.raises(InputError, match="--sensor rules"):
        SampleDataset(folders, "joint", (8, 8), labels=("reliability",), **NO_AUG)[0]
    assert find_samples(tmp_path, "joint", labels=("object", "transparent")) == folders
    with pytest.raises(ValueError, match="unknown inputs"):
        SampleDataset(folders, "joint", (8, 8), inputs="depth", **NO_AUG)
    with pytest.raises(ValueError, match="unknown labels"):
        SampleDataset(folders, "joint", (8, 8), labels=("glass",), **NO_AUG)
    with pytest.raises(ValueError, match="object_crop_p"):
        SampleDataset(folders, "joint", (8, 8), object_crop_p=1.5, **NO_AUG)


def test_object_weights_give_the_objects_their_share():
    mask = np.zeros((4, 5), bool)
    mask[1, 1:4] = True  # 3 of 20 pixels
    for share in (0.5, 0.8, 0.0):
        w = object_weights(mask, share)
        assert w.dtype == np.float32 and w.shape == (4, 5)
        assert np.isclose(w[mask].sum(), share * 20) and np.isclose(w[~mask].sum(), (1 - share) * 20)
        assert len(np.unique(w[mask])) == 1 and len(np.unique(w[~mask])) == 1
    assert np.array_equal(object_weights(np.zeros((4, 5), bool)), np.ones((4, 5), np.float32))
    assert np.array_equal(object_weights(np.ones((4, 5), bool)), np.ones((4, 5), np.float32))
    batch = torch.from_numpy(np.stack([mask, np.zeros_like(mask)]))
    valid = torch.ones(2, 4, 5, dtype=torch.bool)
    valid[0, 0] = False  # 15 counted pixels in image 0
    w = object_weights(batch, 0.5, valid)
    assert isinstance(w, torch.Tensor) and w.dtype == torch.float32 and w.shape == (2, 4, 5)
    assert torch.all(w[0, 0] == 0) and torch.isclose(w[0][batch[0]].sum(), torch.tensor(7.5))
    assert torch.isclose(w[0].sum(), torch.tensor(15.0)) and torch.equal(w[1], torch.ones(4, 5))
    with pytest.raises(ValueError, match="object_share"):
        object_weights(mask, 1.5)
