"""Tiny material datasets (rendered by the generator's own Blender layer, 64x64, 4 samples per
pixel, no denoiser: about 0.3 s a sample) and one tiny trained material run, shared by the tests."""

from pathlib import Path

import pytest

TINY_ENCODER = "resnet10t"  # timm ResNet-10-T: quick here
TINY_SIZE = 64


def render_material_dataset(root: Path, count: int, seed: int, metallic: bool = True) -> Path:
    """``count`` samples like ``specdepth generate --mode material --resolution 64x64 --samples 4 --no-denoise``."""
    pytest.importorskip("bpy", reason="Blender (bpy) is not installed: specdepth[render]")
    from specdepth.scene import SamplingSettings, custom
    from specdepth.scene.blender import render_sample
    from specdepth.scene.dataset import sample_dir
    from specdepth.scene.sampling import sample_material_scene

    settings = SamplingSettings(camera=custom(TINY_SIZE, TINY_SIZE, 40.0), render_samples=4, denoise=False,
                                material_metallic=metallic, point_light_probability=0.0 if metallic else 1.0)
    root.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        render_sample(sample_material_scene(seed, i, settings), sample_dir(root, i))
    return root


@pytest.fixture(scope="session")
def material_data(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("material_data")
    return {"train": render_material_dataset(base / "train", 12, seed=11),
            "val": render_material_dataset(base / "val", 4, seed=12)}


def tiny_material_config(data: dict[str, Path], output: Path, **overrides):
    from specdepth.nets.config import MaterialTrainConfig

    settings = dict(data=str(data["train"]), val=str(data["val"]), output=str(output), encoder=TINY_ENCODER,
                    inputs=6, outputs=5, size=TINY_SIZE, epochs=4, batch=4, lr=1e-3, augment=False, threads=1,
                    progress=False)
    settings.update(overrides)
    return MaterialTrainConfig(**settings)


@pytest.fixture(scope="session")
def material_run(material_data, tmp_path_factory, one_torch_thread) -> dict:
    """A 4-epoch 6-channel, 5-output run at 64x64 on the tiny dataset."""
    pytest.importorskip("timm")
    from specdepth.nets.train import train as train_material

    run_dir = tmp_path_factory.mktemp("material_run") / "run"
    return train_material(tiny_material_config(material_data, run_dir))
