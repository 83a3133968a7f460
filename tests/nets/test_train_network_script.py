"""scripts/train_network.sh, the one command that generates, trains, evaluates and exports: its
train/eval/export steps on the tiny analytic dataset, and a rerun that resumes and redoes nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "train_network.sh"
ENCODER = "tu-resnet10t"


def _run(work: Path, data: Path) -> subprocess.CompletedProcess:
    specdepth = Path(sys.executable).with_name("specdepth")
    env = {**os.environ, "DATA": str(data), "STEPS": "train,eval,export", "SPECDEPTH": str(specdepth),
           "ENCODER": ENCODER, "PRETRAINED": "0", "LAYOUT": "rgb", "HEADS": "", "OBJECT_SHARE": "0",
           "OBJECT_CROP_P": "0", "RES": "32", "BATCH": "4", "EPOCHS": "1", "THREADS": "1",
           "TRAIN_ARGS": "--no-progress --workers 0"}
    return subprocess.run(["bash", str(SCRIPT), str(work)], env=env, capture_output=True, text=True, timeout=600)


def test_train_eval_export_then_a_rerun_redoes_nothing(tiny_data, tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for name, source in (("train", "train"), ("val", "val"), ("test", "val"), ("test_heldout", "val")):
        (data / name).symlink_to(tiny_data[source], target_is_directory=True)
    work = tmp_path / "work"
    first = _run(work, data)
    assert first.returncode == 0, first.stdout[-1000:] + first.stderr[-2000:]
    run = work / "joint"
    weights = run / f"joint-unet-{ENCODER}.safetensors"
    for path in (weights, weights.with_suffix(".onnx"), run / "eval_heldout_seeds.json",
                 run / "eval_heldout_shapes.json", run / "examples_heldout_seeds.png"):
        assert path.is_file(), path
    report = json.loads((run / "eval_heldout_seeds.json").read_text())
    assert "normals" in json.dumps(report)
    stamps = {p: p.stat().st_mtime_ns for p in run.iterdir() if p.is_file()}

    second = _run(work, data)
    assert second.returncode == 0, second.stdout[-1000:] + second.stderr[-2000:]
    assert "training" not in second.stdout and "evaluating" not in second.stdout and "exporting" not in second.stdout
    for path in (weights, weights.with_suffix(".onnx"), run / "eval_heldout_shapes.json"):
        assert path.stat().st_mtime_ns == stamps[path], f"{path.name} was rewritten by the rerun"
