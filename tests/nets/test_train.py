import csv
import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")

from safetensors.torch import load_file  # noqa: E402

from specdepth.errors import InputError  # noqa: E402
from specdepth.nets.config import TrainConfig  # noqa: E402
from specdepth.nets.train import train  # noqa: E402

from .conftest import tiny_config  # noqa: E402


def _log(run_dir):
    with open(Path(run_dir) / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_short_run_lowers_the_loss_and_writes_its_files(trained_run):
    run_dir = Path(trained_run["run_dir"])
    rows = _log(run_dir)
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert float(rows[-1]["train_loss"]) < float(rows[0]["train_loss"])
    assert all(r["val_loss"] and r["val_normal_mean"] and r["val_boundary_ods_f"] for r in rows)
    config = TrainConfig.load(run_dir / "config.json")
    assert config.train_samples == 8 and config.val_samples == 4 and len(config.mean) == 3 and config.versions["torch"]
    card = json.loads((run_dir / "joint-unet-tu-resnet10t.json").read_text())
    assert card["model"]["task"] == "joint" and card["input"]["mean"] == config.mean
    assert card["training"]["data"]["samples"] == 8 and card["metrics"]["epoch"] == trained_run["best_epoch"]
    assert card["dtype"] == "float16" and len(card["sha256"]) == 64
    meta = json.loads((run_dir / "checkpoint.json").read_text())
    assert meta["epoch"] == 2 and meta["scheduler"]["num_bad_epochs"] >= 0


def test_resume_continues_and_matches_the_uninterrupted_run(trained_run, tiny_data, tmp_path):
    run_dir = tmp_path / "run"
    train(tiny_config(tiny_data, run_dir, epochs=1))
    assert [int(r["epoch"]) for r in _log(run_dir)] == [1]
    with pytest.raises(InputError, match="pass --resume"):
        train(tiny_config(tiny_data, run_dir, epochs=2))
    result = train(tiny_config(tiny_data, run_dir, epochs=2), resume=True)
    assert result["last"]["epoch"] == 2
    rows = _log(run_dir)
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    full = _log(trained_run["run_dir"])
    assert [r["train_loss"] for r in rows] == [r["train_loss"] for r in full]
    a = load_file(str(run_dir / "checkpoint.safetensors"))
    b = load_file(str(Path(trained_run["run_dir"]) / "checkpoint.safetensors"))
    assert a.keys() == b.keys()
    assert max(float((a[k].double() - b[k].double()).abs().max()) for k in a) < 1e-6


def test_second_stage_lowers_the_learning_rate(tiny_data, tmp_path):
    config = tiny_config(tiny_data, tmp_path / "run", epochs=1, task="normals", val=None, stage2_data=str(tiny_data["val"]),
                         stage2_epochs=1, stage2_lr=1e-5, normalization="imagenet")
    train(config)
    rows = _log(tmp_path / "run")
    assert [(r["stage"], float(r["lr"])) for r in rows] == [("1", 1e-3), ("2", 1e-5)]
    assert rows[0]["val_loss"] == ""  # no validation set: the plateau schedule follows the training loss


def test_bad_configs_are_input_errors(tiny_data, tmp_path):
    with pytest.raises(InputError, match="multiples of 32"):
        train(tiny_config(tiny_data, tmp_path / "a", resolution=(60, 64)))
    with pytest.raises(InputError, match="batch >= 2"):
        train(tiny_config(tiny_data, tmp_path / "b", arch="deeplabv3", batch=1))
    with pytest.raises(InputError, match="folder not found"):
        train(tiny_config({"train": tmp_path / "missing", "val": tiny_data["val"]}, tmp_path / "c"))
    with pytest.raises(InputError, match="no run to resume"):
        train(tiny_config(tiny_data, tmp_path / "d"), resume=True)
