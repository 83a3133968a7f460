"""One tiny RGB-D network with every extra head: trained two steps, exported to ONNX, run under ONNX
Runtime and PyTorch; its card records heads and input layout, and a layout mismatch is one line."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")
pytest.importorskip("onnxruntime")

from specdepth.errors import InputError  # noqa: E402
from specdepth.nets.config import Augment, TrainConfig  # noqa: E402
from specdepth.nets.models import HEADS, build_model, model_from_spec, model_spec  # noqa: E402
from specdepth.scene.analytic import make_tabletop_scene  # noqa: E402
from specdepth.scene.sample import write_sample  # noqa: E402
from specdepth.truth import DIFFUSE, TRANSPARENT  # noqa: E402

from .conftest import TINY_DECODER, TINY_ENCODER  # noqa: E402

SIZE = 64


def _write_full_samples(root: Path, count: int) -> Path:
    """Samples with what the extra heads and the RGB-D input read: raw_depth.png, mask.png, material_class.png."""
    root.mkdir(parents=True)
    for i in range(count):
        scene = make_tabletop_scene(SIZE, SIZE, seed=40 + i)
        folder = root / f"{i:06d}"
        folder.mkdir()
        mask = scene.object_mask.astype(np.uint8)
        classes = np.where(mask > 0, np.where(mask % 2 == 1, TRANSPARENT, DIFFUSE), 0).astype(np.uint8)
        write_sample(folder, {"color": scene.color, "depth": scene.depth, "normals": scene.normals, "mask": mask,
                              "boundary": scene.boundary > 0.5, "material_class": classes, "raw_depth": scene.raw_depth})
    return root


@pytest.fixture(scope="module")
def full_data(tmp_path_factory) -> Path:
    return _write_full_samples(tmp_path_factory.mktemp("heads") / "data", 2)


@pytest.fixture(scope="module")
def heads_run(full_data, tmp_path_factory, one_torch_thread) -> dict:
    from specdepth.nets.train import train

    run_dir = tmp_path_factory.mktemp("heads_run") / "run"
    config = TrainConfig(task="joint", data=str(full_data), val=str(full_data), output=str(run_dir), resolution=(64, 64),
                         encoder=TINY_ENCODER, decoder_channels=list(TINY_DECODER), epochs=1, batch=1, workers=0, lr=1e-3,
                         threads=1, progress=False, heads=list(HEADS), input_layout="rgbd", normal_loss="aleatoric",
                         object_share=0.5, object_crop_p=0.5, augment=Augment(hflip=False))
    return train(config) | {"run_dir": run_dir}


def test_model_heads_and_spec_round_trip():
    model = build_model("normals", encoder=TINY_ENCODER, decoder_channels=tuple(TINY_DECODER),
                        heads=("reliability", "confidence"), in_channels=5, seed=0).eval()
    assert model.outputs == ("normals", "confidence", "reliability")
    spec = model_spec(model)
    assert spec["heads"] == ["confidence", "reliability"] and spec["in_channels"] == 5
    assert model_from_spec(spec).outputs == model.outputs
    with torch.no_grad():
        out = model(torch.randn(1, 5, 32, 32))
    assert out["confidence"].shape == (1, 1, 32, 32) and float(out["confidence"].min()) > 0
    with pytest.raises(ValueError, match="takes 5"):
        model(torch.randn(1, 3, 32, 32))
    # the default model's spec is today's (no heads, no in_channels fields)
    plain = model_spec(build_model("joint", encoder=TINY_ENCODER, decoder_channels=tuple(TINY_DECODER)))
    assert "heads" not in plain and "in_channels" not in plain and plain["outputs"] == ["normals", "boundary"]
    with pytest.raises(ValueError, match="confidence"):
        build_model("boundaries", encoder=TINY_ENCODER, heads=("confidence",))
    with pytest.raises(ValueError, match="unknown heads"):
        build_model("joint", encoder=TINY_ENCODER, heads=("depth",))


def test_config_checks_the_new_options():
    base = dict(task="joint", data="d", output="o", encoder=TINY_ENCODER)
    with pytest.raises(InputError, match="go together"):
        TrainConfig(**base, normal_loss="aleatoric").check()
    with pytest.raises(InputError, match="go together"):
        TrainConfig(**base, heads=["confidence"]).check()
    with pytest.raises(InputError, match="input layout"):
        TrainConfig(**base, input_layout="depth").check()
    with pytest.raises(InputError, match="object share"):
        TrainConfig(**base, object_share=1.5).check()
    assert TrainConfig(**base).selection() == "loss" and TrainConfig(**base).labels() == ()
    cfg = TrainConfig(**base, val="v", object_share=0.5, heads=["reliability"])
    assert cfg.selection() == "object_normal_mean" and cfg.labels() == ("object", "reliability")
    again = TrainConfig.from_dict(cfg.to_dict())
    assert again.object_crop_scale == cfg.object_crop_scale and again.heads == ["reliability"]


def test_training_with_every_head_logs_the_object_metric(heads_run):
    run_dir = Path(heads_run["run_dir"])
    with open(run_dir / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1
    row = rows[0]
    assert all(row[k] for k in ("train_loss", "train_reliability_loss", "train_transparent_loss", "val_object_normal_mean"))
    config = TrainConfig.load(run_dir / "config.json")
    assert config.select == "object_normal_mean" and config.input_layout == "rgbd"
    card = json.loads(Path(heads_run["weights"]).with_suffix(".json").read_text())
    assert card["model"]["heads"] == list(HEADS) and card["model"]["in_channels"] == 5
    assert card["input"]["layout"] == "rgbd" and card["metrics"]["selected_by"] == "object_normal_mean"
    assert set(card["outputs"]) == {"normals", "boundary", *HEADS}


def test_export_and_predict_every_head(heads_run, full_data):
    from specdepth.nets.export import export_onnx
    from specdepth.nets.predict import load_predictor
    from specdepth.scene.sample import read_sample

    weights = Path(heads_run["weights"])
    onnx = weights.with_suffix(".onnx")
    entry = export_onnx(weights, onnx)
    assert entry["outputs"] == ["normals", "boundary", *HEADS] and entry["input"]["name"] == "rgbd"
    sample = read_sample(full_data / "000000", ("color", "raw_depth"))
    color, raw = sample["color"][:40, :50], sample["raw_depth"][:40, :50]  # any size: padded to the stride
    results = {}
    for path in (onnx, weights):
        predictor = load_predictor(path, threads=1)
        assert predictor.layout == "rgbd"
        out = predictor.predict_all(color, raw)
        assert set(out) == {"normals", "boundary", *HEADS}
        assert out["normals"].shape == (40, 50, 3) and np.allclose(np.linalg.norm(out["normals"], axis=2), 1, atol=1e-4)
        for name in ("boundary", "reliability", "transparent"):
            assert out[name].shape == (40, 50) and out[name].min() >= 0 and out[name].max() <= 1
        assert out["confidence"].shape == (40, 50) and out["confidence"].min() > 0
        normals, boundary = predictor.predict(color, raw)  # the two-map API, unchanged
        assert np.array_equal(normals, out["normals"]) and np.array_equal(boundary, out["boundary"])
        results[predictor.backend] = out
        with pytest.raises(InputError, match="RGB-D network") as err:
            predictor.predict(color)
        assert "\n" not in str(err.value)
    for name in results["onnx"]:
        assert np.abs(results["onnx"][name] - results["torch"][name]).max() < 1e-3
    with pytest.raises(InputError, match="--input-layout rgb") as err:
        load_predictor(onnx, layout="rgb")
    assert str(onnx) in str(err.value) and "\n" not in str(err.value)


def test_eval_scores_the_predicted_reliability(heads_run, full_data):
    from specdepth.nets.evaluate import evaluate_folders
    from specdepth.nets.predict import load_predictor

    predictor = load_predictor(heads_run["weights"], threads=1)
    folders = sorted(full_data.iterdir())
    res = evaluate_folders(predictor.predict_all, folders, predictor.outputs, depth_input=True).result()
    assert "normals" in res and "boundaries" in res
    reliability = res["raw_depth_reliability"]
    assert reliability["predicted"] == "scored" and "predicted" in reliability["regions"]["all"]


def test_cli_one_line_errors(full_data, tmp_path, capsys):
    from specdepth.cli.main import main

    common = ["--data", str(full_data), "--encoder", TINY_ENCODER, "--no-progress", "-o", str(tmp_path / "run")]
    assert main(["train", "joint", "--normal-loss", "aleatoric", *common]) == 2
    err = capsys.readouterr().err
    assert "go together" in err
    with pytest.raises(SystemExit) as exit_:
        main(["train", "boundaries", "--heads", "confidence", *common])
    assert exit_.value.code == 2


def test_eval_nets_command_scores_the_predicted_reliability(heads_run, full_data, tmp_path):
    from specdepth.cli.main import main
    from specdepth.nets.export import export_onnx

    onnx = tmp_path / "heads.onnx"
    export_onnx(heads_run["weights"], onnx)
    report = tmp_path / "eval.json"
    assert main(["eval-nets", "--weights", str(onnx), "--data", str(full_data), "--examples", str(tmp_path / "ex.png"),
                 "--examples-count", "1", "-o", str(report)]) == 0
    data = json.loads(report.read_text())["data"]
    assert data["samples"] == 2 and "predicted" in data["raw_depth_reliability"]["regions"]["objects"]
    assert json.loads(report.read_text())["outputs"] == ["normals", "boundary"]
