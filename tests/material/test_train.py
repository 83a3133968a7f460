"""A short real training run on a tiny rendered dataset: the loss goes down, the run resumes,
the weights load with their hash check, and evaluation reports MSE / MAE."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("timm")

from specdepth.errors import InputError  # noqa: E402


def _log(run_dir):
    with open(Path(run_dir) / "log.csv") as f:
        return list(csv.DictReader(f))


def test_training_lowers_the_loss(material_run):
    rows = _log(material_run["run_dir"])
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3, 4]
    losses = [float(r["train_loss"]) for r in rows]
    assert losses[-1] < 0.8 * losses[0], losses
    assert all(r["val_mse"] and r["val_mae_metallic"] and r["val_mae_b"] for r in rows)


def test_weights_card_and_predictor(material_run, material_data):
    from specdepth.nets.material import read_material_sample
    from specdepth.nets.material_predict import MaterialPredictor

    weights = Path(material_run["weights"])
    card = json.loads(weights.with_suffix(".json").read_text())
    assert weights.name == "material-resnet10t-6ch-5out.safetensors" and card["dtype"] == "float16"
    assert card["model"]["task"] == "material" and card["input"]["size"] == 64 and len(card["input"]["mean"]) == 6
    assert card["training"]["epoch_selected"] == material_run["best_epoch"]
    predictor = MaterialPredictor(weights, threads=1)
    color, mask, _ = read_material_sample(sorted(Path(material_data["val"]).glob("0*"))[0])
    values = predictor.predict(color, mask)
    assert list(values) == ["metallic", "roughness", "r", "g", "b"]
    assert all(0.0 <= v <= 1.0 for v in values.values())


def test_evaluate_matches_validation_metric(material_run, material_data):
    from specdepth.nets.material import find_material_samples
    from specdepth.nets.material_predict import MaterialPredictor
    from specdepth.nets.material_task import evaluate_material

    predictor = MaterialPredictor(material_run["weights"], threads=1)
    m = evaluate_material(predictor, find_material_samples(material_data["val"]))
    best = _log(material_run["run_dir"])[material_run["best_epoch"] - 1]
    # the shipped weights are float16: the metric moves a little from the float32 validation
    assert m["samples"] == 4 and m["mse"] == pytest.approx(float(best["val_mse"]), rel=0.05, abs=2e-4)
    assert set(m["mae"]) == {"metallic", "roughness", "r", "g", "b"}


def test_resume_continues(material_run, material_data, tmp_path):
    import shutil

    from specdepth.nets.train import train as train_material

    from .conftest import tiny_material_config

    run = tmp_path / "run"
    shutil.copytree(material_run["run_dir"], run)
    result = train_material(tiny_material_config(material_data, run, epochs=5), resume=True)
    assert [int(r["epoch"]) for r in _log(run)] == [1, 2, 3, 4, 5] and result["last"]["epoch"] == 5
    with pytest.raises(InputError, match="holds a run already"):
        train_material(tiny_material_config(material_data, run))


def test_tampered_weights_are_refused(material_run, tmp_path):
    import shutil

    from specdepth.nets.material_predict import MaterialPredictor

    weights = Path(material_run["weights"])
    for p in (weights, weights.with_suffix(".json")):
        shutil.copy(p, tmp_path / p.name)
    bad = tmp_path / weights.name
    data = bytearray(bad.read_bytes())
    data[-1] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(InputError, match="SHA-256"):
        MaterialPredictor(bad)


def test_config_checks(material_data, tmp_path):
    from specdepth.nets.train import train as train_material

    from .conftest import tiny_material_config

    for bad, match in ((dict(inputs=4), "--inputs"), (dict(outputs=3), "--outputs"), (dict(size=50), "multiple of 32"),
                       (dict(encoder="nope"), "encoder")):
        with pytest.raises(InputError, match=match):
            train_material(tiny_material_config(material_data, tmp_path / "r", **bad))
    with pytest.raises(InputError, match="material.json"):
        empty = tmp_path / "plain"
        (empty / "000000").mkdir(parents=True)
        from specdepth.io import write_color

        write_color(empty / "000000" / "color.png", np.zeros((8, 8, 3), np.uint8))
        train_material(tiny_material_config({"train": empty, "val": None}, tmp_path / "r2", val=None))


def test_onnx_export_matches_and_needs_no_torch(material_run, material_data, tmp_path, capsys):
    import subprocess
    import sys

    from specdepth.cli.main import main
    from specdepth.nets.material import find_material_samples, read_material_sample
    from specdepth.nets.material_predict import MaterialPredictor

    onnx = tmp_path / "m.onnx"
    assert main(["export-onnx", "--weights", material_run["weights"], "-o", str(onnx)]) == 0
    card = json.loads(onnx.with_suffix(".json").read_text())
    assert card["onnx"]["max_abs_diff_vs_torch"] < 1e-4 and card["model"]["task"] == "material"
    color, mask, _ = read_material_sample(find_material_samples(material_data["val"])[0])
    a = MaterialPredictor(onnx, threads=1).predict(color, mask)
    b = MaterialPredictor(material_run["weights"], threads=1).predict(color, mask)
    assert a.keys() == b.keys() and max(abs(a[k] - b[k]) for k in a) < 1e-4
    code = (f"import sys, numpy as np; from specdepth.nets.material_predict import MaterialPredictor; "
            f"p = MaterialPredictor({str(onnx)!r}, threads=1); m = np.zeros((40, 40), bool); m[10:30, 10:30] = True; "
            f"v = p.predict(np.full((40, 40, 3), 90, np.uint8), m); assert 'torch' not in sys.modules, 'torch'; print(len(v))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "5", done.stderr[-500:]


def test_init_from_a_material_network(material_run, material_data, tmp_path, capsys):
    """--init: the new run starts from the source's weights (its validation MSE before any step is
    the source's), records them, and takes encoder / inputs / outputs from their card."""
    from specdepth.cli.main import main
    from specdepth.nets.material import MaterialDataset, find_material_samples
    from specdepth.nets.config import MaterialTrainConfig
    from specdepth.nets.material_task import predict_dataset
    from specdepth.nets.train import resolve_config
    from specdepth.nets.models import load_weights

    from .conftest import tiny_material_config

    init = {"file": material_run["weights"]}
    config = resolve_config(tiny_material_config(material_data, tmp_path / "a", init=init, seed=9), resume=False)
    source, card = load_weights(material_run["weights"])
    assert config.mean == card["input"]["mean"] and len(config.init["sha256"]) == 64
    from specdepth.nets.train import initial_model

    model = initial_model(config)
    loader = torch.utils.data.DataLoader(MaterialDataset(find_material_samples(material_data["val"]), 6, source.outputs,
                                                         config.mean, config.std, 64), batch_size=4)
    assert np.array_equal(predict_dataset(model, loader)[0], predict_dataset(source, loader)[0])
    run = tmp_path / "cli"
    assert main(["train", "material", "--data", str(material_data["train"]), "--init", material_run["weights"],
                 "--resolution", "64", "--epochs", "1", "--batch", "4", "--threads", "1", "--no-progress",
                 "-o", str(run)]) == 0
    saved = MaterialTrainConfig.load(run / "config.json")
    assert (saved.encoder, saved.inputs, saved.outputs) == ("resnet10t", 6, 5) and saved.init == config.init
    assert json.loads((run / "material-resnet10t-6ch-5out.json").read_text())["init"] == config.init
    assert main(["train", "material", "--data", str(material_data["train"]), "--init", material_run["weights"],
                 "--inputs", "3", "-o", str(tmp_path / "bad")]) == 2
    assert "pass --inputs 6" in capsys.readouterr().err
