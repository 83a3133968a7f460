"""``specdepth material``, ``train material`` and ``eval-nets --task material`` end to end;
bad input is one line on stderr and exit code 2."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("timm")

from specdepth.cli.main import main  # noqa: E402
from specdepth.io import read_color, write_color  # noqa: E402


@pytest.fixture(scope="module")
def sample(material_data) -> Path:
    """A rendered validation sample whose object is visible."""
    for folder in sorted(Path(material_data["val"]).glob("0*")):
        if (read_color(folder / "mask.png")[..., 0] > 127).sum() > 30:
            return folder
    pytest.skip("no visible object in the tiny validation set")


def _run(capsys, *argv):
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr()


def test_material_with_mask(material_run, sample, tmp_path, capsys):
    out = tmp_path / "out"
    rc, _ = _run(capsys, "material", "--color", sample / "color.png", "--mask", sample / "mask.png", "--weights",
                 material_run["weights"], "--no-preview", "--threads", 1, "-o", out)
    assert rc == 0
    rec = json.loads((out / "material.json").read_text())
    assert rec["model"] == "material-resnet10t-6ch-5out" and rec["metallic_estimated"] is True
    assert all(0 <= v <= 1 for v in rec["base_color"]["linear_rgb"] + [rec["roughness"], rec["metallic"]])
    assert rec["inputs"]["mask"]["source"] == "file" and rec["base_color"]["srgb_hex"].startswith("#")
    gltf = json.loads((out / "material.gltf").read_text())
    assert gltf["materials"][0]["pbrMetallicRoughness"]["roughnessFactor"] == rec["roughness"]
    assert (out / "material.mtl").is_file() and not (out / "preview.png").exists()
    truth = read_color(sample / "mask.png")[..., 0] > 127
    assert np.array_equal(read_color(out / "mask.png")[..., 0] > 127, truth)


def test_mask_fallbacks(material_run, sample, tmp_path, capsys):
    cam = json.loads((sample / "camera.json").read_text())
    (tmp_path / "k.json").write_text(json.dumps(cam["intrinsics"]))
    common = ["--color", sample / "color.png", "--weights", material_run["weights"], "--no-preview", "--threads", 1]
    rc, _ = _run(capsys, "material", *common, "--depth", sample / "depth.exr", "--intrinsics", tmp_path / "k.json",
                 "-o", tmp_path / "d")
    assert rc == 0 and json.loads((tmp_path / "d" / "material.json").read_text())["inputs"]["mask"]["source"] == "depth"
    truth = read_color(sample / "mask.png")[..., 0] > 127
    found = read_color(tmp_path / "d" / "mask.png")[..., 0] > 127
    assert (found & truth).sum() / (found | truth).sum() > 0.6
    rc, captured = _run(capsys, "material", *common, "-o", tmp_path / "g")
    if rc == 0:
        assert json.loads((tmp_path / "g" / "material.json").read_text())["inputs"]["mask"]["source"] == "grabcut"
    else:  # GrabCut may find nothing on a 64x64 render: then it says so, in one line
        assert rc == 2 and "GrabCut" in captured.err and len(captured.err.strip().splitlines()) == 1


def test_preview_render(material_run, sample, tmp_path, capsys):
    pytest.importorskip("bpy")
    out = tmp_path / "p"
    rc, _ = _run(capsys, "material", "--color", sample / "color.png", "--mask", sample / "mask.png", "--weights",
                 material_run["weights"], "--shape", "cube", "--preview-size", 32, "--preview-samples", 2, "-o", out)
    assert rc == 0
    sheet = read_color(out / "preview.png")
    assert sheet.shape == (32, 3 * 32 + 2 * 4, 3)
    sphere = sheet[:, 36:68].astype(float)
    assert sphere.std() > 3  # a rendered object, not a blank panel
    assert json.loads((out / "material.json").read_text())["shape_class"] == "cube"


def _bad_inputs(root: Path, sample: Path) -> dict:
    color = read_color(sample / "color.png")
    h, w = color.shape[:2]
    write_color(root / "small_mask.png", np.zeros((h // 2, w // 2), np.uint8) + 255)
    write_color(root / "empty.png", np.zeros((h, w), np.uint8))
    write_color(root / "full.png", np.full((h, w), 255, np.uint8))
    (root / "notes.png").write_text("this is not an image\n")
    cv2.imwrite(str(root / "grey.png"), cv2.cvtColor(color, cv2.COLOR_RGB2GRAY))
    write_color(root / "grey3.png", np.repeat(cv2.cvtColor(color, cv2.COLOR_RGB2GRAY)[..., None], 3, axis=2))
    img, msk = sample / "color.png", sample / "mask.png"
    return {
        "sizes differ": (["--color", img, "--mask", root / "small_mask.png"], "image is"),
        "empty mask": (["--color", img, "--mask", root / "empty.png"], "empty"),
        "full mask": (["--color", img, "--mask", root / "full.png"], "whole image"),
        "non-image file": (["--color", root / "notes.png", "--mask", msk], "not a readable image"),
        "greyscale photo": (["--color", root / "grey.png", "--mask", msk], "greyscale"),
        "grey in three channels": (["--color", root / "grey3.png", "--mask", msk], "greyscale"),
        "missing photo": (["--color", root / "nope.png", "--mask", msk], "not found"),
        "depth without intrinsics": (["--color", img, "--depth", sample / "depth.exr"], "--intrinsics"),
    }


def test_outputs_never_overwrite_inputs_or_ground_truth(material_run, sample, tmp_path, capsys):
    import shutil

    folder = tmp_path / "sample"
    shutil.copytree(sample, folder)
    truth = (folder / "material.json").read_text()
    for argv, message in ((["--mask", folder / "mask.png"], "overwrite --mask"), ([], "not written by")):
        rc, captured = _run(capsys, "material", "--color", folder / "color.png", *argv, "--weights",
                            material_run["weights"], "--no-preview", "-o", folder)
        assert rc == 2 and message in captured.err and len(captured.err.strip().splitlines()) == 1
    assert (folder / "material.json").read_text() == truth


def test_bad_inputs_are_one_line_exit_2(material_run, sample, tmp_path, capsys):
    for name, (argv, message) in _bad_inputs(tmp_path, sample).items():
        rc, captured = _run(capsys, "material", *argv, "--weights", material_run["weights"], "--no-preview",
                            "-o", tmp_path / "out")
        lines = captured.err.strip().splitlines()
        assert rc == 2, name
        assert len(lines) == 1 and message in lines[0], (name, lines)
    assert not (tmp_path / "out" / "material.json").exists()


def test_train_and_eval_cli(material_data, tmp_path, capsys, one_torch_thread):
    run = tmp_path / "run"
    rc, _ = _run(capsys, "train", "material", "--data", material_data["train"], "--val", material_data["val"],
                 "--inputs", 3, "--outputs", 5, "--encoder", "resnet10t", "--resolution", 64, "--epochs", 1,
                 "--batch", 4, "--threads", 1, "--no-progress", "-o", run)
    assert rc == 0
    weights = run / "material-resnet10t-3ch-5out.safetensors"
    assert weights.is_file()
    rc, captured = _run(capsys, "eval-nets", "--task", "material", "--weights", weights, "--data", material_data["val"],
                        "--extra-data", material_data["train"], "-o", tmp_path / "eval.json")
    assert rc == 0
    report = json.loads((tmp_path / "eval.json").read_text())
    assert [r["samples"] + r["skipped_empty_mask"] for r in report["results"]] == [4, 12]
    assert all(0 <= r["mse"] <= 1 and set(r["mae"]) == {"metallic", "roughness", "r", "g", "b"}
               for r in report["results"])
    rc, captured = _run(capsys, "train", "material", "--data", material_data["train"], "--resolution", "64x32",
                        "-o", tmp_path / "r2")
    assert rc == 2 and "square" in captured.err
