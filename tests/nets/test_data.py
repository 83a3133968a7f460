import numpy as np
import pytest

torch = pytest.importorskip("torch")

from specdepth.errors import InputError  # noqa: E402
from specdepth.nets.config import Augment  # noqa: E402
from specdepth.nets.data import SampleDataset, dataset_mean_std  # noqa: E402
from specdepth.nets.samples import find_samples, geometry  # noqa: E402


def test_items_shapes_and_normalisation(tiny_data):
    folders = find_samples(tiny_data["train"], "joint")
    assert len(folders) == 8
    ds = SampleDataset(folders, "joint", (32, 32), mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25))
    item = ds[0]
    assert item["image"].shape == (3, 32, 32) and item["image"].dtype == torch.float32
    assert item["normals"].shape == (3, 32, 32) and item["boundary"].shape == (1, 32, 32)
    assert torch.allclose(item["normals"].norm(dim=0), torch.ones(32, 32), atol=1e-3)
    assert set(torch.unique(item["boundary"]).tolist()) <= {0.0, 1.0} and item["boundary"].sum() > 0
    arrays = ds.arrays(0)
    assert np.allclose(item["image"].numpy().transpose(1, 2, 0), (arrays["color"] - 0.5) / 0.25, atol=1e-6)
    only = SampleDataset(folders, "normals", (64, 64), (0, 0, 0), (1, 1, 1))[0]
    assert "boundary" not in only and only["image"].shape == (3, 64, 64)


def test_augmentation_is_deterministic_per_seed_and_epoch(tiny_data):
    folders = find_samples(tiny_data["train"], "joint")
    args = dict(task="boundaries", size=(64, 64), mean=(0, 0, 0), std=(1, 1, 1), augment=Augment(), jitter=True)
    a, b = SampleDataset(folders, seed=1, **args), SampleDataset(folders, seed=1, **args)
    assert all(torch.equal(a[i]["image"], b[i]["image"]) for i in range(3))
    b.set_epoch(1)
    assert any(not torch.equal(a[i]["image"], b[i]["image"]) for i in range(3))
    plain = SampleDataset(folders, "boundaries", (64, 64), (0, 0, 0), (1, 1, 1))[0]["image"]
    assert plain.min() >= 0 and plain.max() <= 1


def test_mirroring_negates_normal_x_and_crop_keeps_aspect():
    normals = np.zeros((4, 6, 3), np.float32)
    normals[..., 0] = np.linspace(-0.6, 0.6, 6)[None]
    normals[..., 2] = -np.sqrt(1 - normals[..., 0] ** 2)
    boundary = np.zeros((4, 6), bool)
    boundary[:, 4] = True
    item = {"color": np.zeros((4, 6, 3), np.uint8), "normals": normals, "boundary": boundary}
    out = geometry(item, (6, 4), None, hflip=True)
    assert np.allclose(out["normals"][:, ::-1, 0], -normals[..., 0]) and np.allclose(out["normals"][..., 2], normals[..., 2])
    assert out["boundary"][:, 1].all() and out["boundary"].sum() == 4
    # centred 4x4 crop (columns 1-4), shrunk 2x: the 1-px line in the crop's last column survives
    square = geometry(item, (2, 2), None)
    assert square["color"].shape == (2, 2, 3) and square["boundary"][:, 1].all() and not square["boundary"][:, 0].any()


def test_mean_std_and_errors(tiny_data, tmp_path):
    folders = find_samples(tiny_data["train"], "joint")
    mean, std = dataset_mean_std(folders, (64, 64), max_images=4)
    assert len(mean) == 3 and all(0 < m < 1 for m in mean) and all(0 < s < 0.5 for s in std)
    with pytest.raises(InputError, match="folder not found"):
        find_samples(tmp_path / "nope")
    with pytest.raises(InputError, match="no sample folders"):
        find_samples(tmp_path)
    (tmp_path / "000000").mkdir()
    with pytest.raises(InputError, match="missing color.png"):
        find_samples(tmp_path, "normals")
