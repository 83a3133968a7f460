"""Tiny datasets and one tiny trained run for the network tests: sample folders like
`specdepth generate` writes (color.png, normals.exr, boundary.png), made from the analytic
tabletop scenes (no Blender), 64x64."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from specdepth.io import write_color, write_normals_exr
from specdepth.scene.analytic import make_tabletop_scene

TINY_DECODER = [16, 16, 8, 8, 8]  # a small U-Net decoder for fast tests
TINY_ENCODER = "tu-resnet10t"  # timm ResNet-10-T (5 M parameters): dense convolutions, quick here


def write_samples(root: Path, count: int, size: int = 64, first_seed: int = 0) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        scene = make_tabletop_scene(size, size, seed=first_seed + i)
        folder = root / f"{i:06d}"
        folder.mkdir()
        write_color(folder / "color.png", scene.color)
        write_normals_exr(folder / "normals.exr", scene.normals)
        cv2.imwrite(str(folder / "boundary.png"), (scene.boundary > 0.5).astype(np.uint8) * 255)
    return root


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("nets_data")
    return {"train": write_samples(base / "train", 8), "val": write_samples(base / "val", 4, first_seed=100)}


def tiny_config(data: dict[str, Path], output: Path, epochs: int = 2, **overrides):
    from specdepth.nets.config import TrainConfig

    settings = dict(task="joint", data=str(data["train"]), val=str(data["val"]), output=str(output), resolution=(32, 32),
                    encoder=TINY_ENCODER,
                    epochs=epochs, batch=4, workers=0, lr=1e-3, decoder_channels=list(TINY_DECODER), threads=1,
                    progress=False)
    settings.update(overrides)
    return TrainConfig(**settings)


@pytest.fixture(scope="session")
def trained_run(tiny_data, tmp_path_factory, one_torch_thread) -> dict:
    """A 2-epoch joint run at 32x32 on the tiny dataset (shared by the training, predictor and CLI tests)."""
    pytest.importorskip("torch")
    pytest.importorskip("segmentation_models_pytorch")
    from specdepth.nets.train import train

    run_dir = tmp_path_factory.mktemp("nets_run") / "run"
    result = train(tiny_config(tiny_data, run_dir))
    return result | {"config": tiny_config(tiny_data, run_dir)}
