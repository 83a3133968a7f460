"""specdepth train / eval-nets / export-onnx end to end on the tiny data, and their one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")

from specdepth.cli.main import main  # noqa: E402
from specdepth.io.cleargrasp import read_cleargrasp_normals  # noqa: E402

from .conftest import TINY_ENCODER  # noqa: E402

CLEARGRASP = Path(__file__).resolve().parents[3] / "shared" / "realdata" / "cleargrasp_d435"


def test_train_eval_export_commands(tiny_data, tmp_path, capsys):
    run_dir = tmp_path / "run"
    code = main(["train", "normals", "--data", str(tiny_data["train"]), "--val", str(tiny_data["val"]),
                 "--encoder", TINY_ENCODER, "--resolution", "32", "--epochs", "1", "--batch", "4", "--workers", "0",
                 "--threads", "1", "--no-progress", "--count", "4", "-o", str(run_dir)])
    assert code == 0
    weights = run_dir / f"normals-unet-{TINY_ENCODER}.safetensors"
    assert weights.is_file() and (run_dir / "log.csv").is_file() and (run_dir / "config.json").is_file()
    assert main(["export-onnx", "--weights", str(weights)]) == 0
    report = tmp_path / "eval.json"
    assert main(["eval-nets", "--weights", str(weights.with_suffix(".onnx")), "--data", str(tiny_data["val"]),
                 "-o", str(report)]) == 0
    data = json.loads(report.read_text())["data"]
    assert data["samples"] == 4 and data["normals"]["pooled"]["count"] == 4 * 64 * 64
    assert set(data["normals"]["per_image_mean"]) >= {"mean", "median", "pct_11_25", "pct_22_5", "pct_30"}
    # the core install (no torch) runs and scores the .onnx network
    blocker = ("import sys, importlib.abc\n"
               "class Block(importlib.abc.MetaPathFinder):\n"
               "    def find_spec(self, name, path=None, target=None):\n"
               "        if name.split('.')[0] in ('torch', 'segmentation_models_pytorch', 'timm', 'torchvision'):\n"
               "            raise ImportError('blocked: ' + name)\n"
               "sys.meta_path.insert(0, Block())\n"
               "from specdepth.cli.main import main\n"
               "sys.exit(main(sys.argv[1:]))\n")
    core = subprocess.run([sys.executable, "-c", blocker, "eval-nets", "--weights", str(weights.with_suffix(".onnx")),
                           "--data", str(tiny_data["val"]), "-o", str(tmp_path / "core.json")],
                          capture_output=True, text=True, timeout=120)
    assert core.returncode == 0, core.stderr
    assert json.loads((tmp_path / "core.json").read_text())["data"]["normals"] == data["normals"]
    blocked = subprocess.run([sys.executable, "-c", blocker, "eval-nets", "--weights", str(weights),
                              "--data", str(tiny_data["val"])], capture_output=True, text=True, timeout=120)
    assert blocked.returncode == 2 and "pip install 'specdepth[train]'" in blocked.stderr


def test_joint_eval_reports_boundaries(trained_run, tiny_data, tmp_path):
    report = tmp_path / "eval.json"
    assert main(["eval-nets", "--weights", trained_run["weights"], "--data", str(tiny_data["val"]), "-o", str(report),
                 "--per-image"]) == 0
    b = json.loads(report.read_text())["data"]["boundaries"]
    assert b["tolerance_px"] == 2 and 0 <= b["ods_f"] <= 1 and len(b["images"]) == 4
    assert {"precision", "recall", "f1"} <= set(b["pooled"])


def test_eval_examples_sheet(trained_run, tiny_data, tmp_path):
    from specdepth.io import read_color

    sheet = tmp_path / "examples.png"
    assert main(["eval-nets", "--weights", trained_run["weights"], "--data", str(tiny_data["val"]),
                 "--examples", str(sheet), "--examples-count", "3"]) == 0
    image = read_color(sheet)
    assert image.shape[1] > 1.5 * image.shape[0] > 0  # three rows of six panels: wider than tall
    assert not list(tmp_path.glob("*.tmp*"))  # written under a temporary name, renamed


@pytest.mark.parametrize("args,message", [
    (["train", "normals", "--data", "{tmp}/missing", "-o", "{tmp}/run"], "folder not found"),
    (["train", "normals", "--data", "{tmp}", "-o", "{tmp}/run"], "no sample folders"),
    (["train", "normals", "-o", "{tmp}/run", "--resume"], "no run to resume"),
    (["train", "normals", "--data", "{tmp}", "--encoder", "resnet7", "-o", "{tmp}/run"], "unknown encoder"),
    (["eval-nets", "--weights", "{tmp}/w.safetensors", "--data", "{tmp}"], "no sample folders"),
    (["eval-nets", "--weights", "{tmp}/w.safetensors", "--data", "{train}"], "file not found"),
    (["eval-nets", "--weights", "{tmp}/w.safetensors"], "--data DIR and/or --cleargrasp"),
    (["eval-nets", "--weights", "{tmp}/w.safetensors", "--data", "{train}", "--examples", "{tmp}/no/x.png"],
     "its folder does not exist"),
    (["export-onnx", "--weights", "{tmp}/w.txt"], "file not found"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, tiny_data, tmp_path, capsys):
    args = [a.format(tmp=tmp_path, train=tiny_data["train"]) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_tampered_weights_exit_2(trained_run, tiny_data, tmp_path, capsys):
    import shutil

    src = Path(trained_run["weights"])
    bad = tmp_path / src.name
    shutil.copy(src, bad)
    shutil.copy(src.with_suffix(".json"), bad.with_suffix(".json"))
    bad.write_bytes(bad.read_bytes()[:-1] + b"\0")
    assert main(["eval-nets", "--weights", str(bad), "--data", str(tiny_data["val"])]) == 2
    assert "differs" in capsys.readouterr().err


def test_cleargrasp_normals_convention(tmp_path):
    from specdepth.io import write_exr

    stored = np.array([[[0.0, 0.6, 0.8], [-1.0, -1.0, -1.0]]], np.float32)  # (x, y up, z to viewer); none
    path = tmp_path / "n.exr"
    write_exr(path, {"R": stored[..., 0], "G": stored[..., 1], "B": stored[..., 2]})
    normals, valid = read_cleargrasp_normals(path)
    assert valid.tolist() == [[True, False]]
    assert np.allclose(normals[0, 0], [0.0, -0.6, -0.8]) and not normals[0, 1].any()


@pytest.mark.skipif(not CLEARGRASP.is_dir(), reason="../shared/realdata/cleargrasp_d435 not present")
def test_cleargrasp_conversion_agrees_with_its_depth():
    """The converted normals agree with normals computed from ClearGrasp's own ground-truth depth."""
    import cv2

    from specdepth.camera import Intrinsics
    from specdepth.metrics.normals import normal_angle_errors
    from specdepth.geometry.normals import normals_from_depth
    from specdepth.io import read_exr

    normals, valid = read_cleargrasp_normals(CLEARGRASP / "000000080-normals.exr")
    depth = read_exr(CLEARGRASP / "000000080-opaque-depth-img.exr")["R"]
    depth = cv2.resize(np.where(np.isfinite(depth), depth, 0).astype(np.float32), (320, 180), interpolation=cv2.INTER_NEAREST)
    k = Intrinsics(1280, 720, 921.0, 921.0, 642.0, 359.0).scaled(320, 180)
    from_depth, ok = normals_from_depth(cv2.medianBlur(depth, 5), k)
    small = cv2.resize(normals, (320, 180), interpolation=cv2.INTER_NEAREST)
    small_valid = cv2.resize(valid.astype(np.uint8), (320, 180), interpolation=cv2.INTER_NEAREST) > 0
    angles = normal_angle_errors(small, from_depth, ok & small_valid)
    assert np.median(angles) < 20.0
    flipped = small * np.array([1.0, -1.0, -1.0], np.float32)  # as stored: clearly worse
    assert np.median(normal_angle_errors(flipped, from_depth, ok & small_valid)) > 60.0
