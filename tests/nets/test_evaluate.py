"""eval-nets' figures per region (all pixels, table, objects, each material class; ClearGrasp:
all pixels and the glass) and its raw-depth reliability labels, with a stand-in predictor on
hand-made samples whose answers are worked out in the comments (torch-free), then the command
end to end with the shipped ONNX network (structure and the network-independent counts)."""

import json
import math

import numpy as np
import pytest

from specdepth.io import write_exr
from specdepth.nets.evaluate import SAMPLE_REGIONS, evaluate_cleargrasp, evaluate_folders, sample_regions
from specdepth.scene.sample import write_sample
from specdepth.truth import DIFFUSE, TRANSPARENT

TOWARDS_CAMERA = np.array([0.0, 0.0, -1.0], np.float32)


def _tilted(deg: float) -> np.ndarray:
    """The OpenCV normal at ``deg`` degrees from (0, 0, -1)."""
    r = np.radians(deg)
    return np.array([np.sin(r), 0.0, -np.cos(r)], np.float32)


def _predict_flat(color):
    """Stand-in network: every pixel faces the camera; no boundary."""
    h, w = color.shape[:2]
    return np.broadcast_to(TOWARDS_CAMERA, (h, w, 3)).copy(), np.zeros((h, w), np.float32)


def _up(a: np.ndarray, scale: int) -> np.ndarray:
    return np.kron(a, np.ones((scale, scale) + (1,) * (a.ndim - 2), a.dtype)) if scale > 1 else a


def _write_samples(root, scale: int = 1):
    """Two 4x4 samples (x ``scale``). A: diffuse object (id 1) in the top-left 2x2 at 60 degrees,
    transparent object (id 2) at (2, 0), (3, 0) at 30 degrees, raw depth with the diffuse
    object's (0, 0), (0, 1) missing and (1, 0) 0.6 m (wrong), the glass 0.7 m (wrong) and the
    table's (3, 3) missing. B: the diffuse object on (0, 0), (0, 1) only, no raw depth."""
    for index in (0, 1):
        mask = np.zeros((4, 4), np.uint8)
        classes = np.zeros((4, 4), np.uint8)
        normals = np.broadcast_to(TOWARDS_CAMERA, (4, 4, 3)).copy()
        diffuse = (slice(0, 2), slice(0, 2)) if index == 0 else (slice(0, 1), slice(0, 2))
        mask[diffuse], classes[diffuse], normals[diffuse] = 1, DIFFUSE, _tilted(60)
        if index == 0:
            glass = (slice(2, 4), slice(0, 1))
            mask[glass], classes[glass], normals[glass] = 2, TRANSPARENT, _tilted(30)
        sample = {"color": _up(np.full((4, 4, 3), 128, np.uint8), scale), "depth": _up(np.full((4, 4), 0.5), scale),
                  "normals": _up(normals, scale), "mask": _up(mask, scale), "material_class": _up(classes, scale),
                  "boundary": _up(np.zeros((4, 4), np.uint8), scale)}
        if index == 0:
            raw = np.full((4, 4), 0.5)
            raw[0, 0] = raw[0, 1] = raw[3, 3] = 0.0
            raw[1, 0] = 0.6
            raw[2:4, 0] = 0.7
            sample["raw_depth"] = _up(raw, scale)
        folder = root / f"{index:06d}"
        folder.mkdir(parents=True)
        write_sample(folder, sample)
    return root


def test_sample_regions():
    mask = np.array([[0, 1, 2, 3]], np.uint8)
    classes = np.array([[0, 1, 2, 3]], np.uint8)
    r = sample_regions(mask, classes)
    assert tuple(r) == SAMPLE_REGIONS
    assert r["table"].tolist() == [[True, False, False, False]] and r["objects"].tolist() == [[False, True, True, True]]
    assert [r[k].tolist() for k in ("diffuse", "specular", "transparent")] == [[[False, True, False, False]],
                                                                                [[False, False, True, False]],
                                                                                [[False, False, False, True]]]


def test_normals_per_region_and_reliability_labels(tmp_path):
    root = _write_samples(tmp_path / "data")
    res = evaluate_folders(_predict_flat, sorted(root.iterdir()), ("normals", "boundary")).result()
    # all pixels: A has 4 x 60 + 2 x 30 = 300 degrees over 16 pixels, B 2 x 60 = 120 over 16
    assert res["normals"]["pooled"]["mean"] == pytest.approx(420 / 32, abs=1e-4)
    assert res["normals"]["per_image_mean"]["mean"] == pytest.approx((300 / 16 + 120 / 16) / 2, abs=1e-4)
    reg = res["normal_regions"]
    assert tuple(reg) == SAMPLE_REGIONS
    assert reg["table"]["pooled"]["count"] == 10 + 14 and reg["table"]["pooled"]["mean"] == pytest.approx(0, abs=1e-3)
    # objects: (300 + 120) / 8 pooled; per image (300 / 6 + 120 / 2) / 2
    assert reg["objects"]["pooled"]["count"] == 8
    assert reg["objects"]["pooled"]["mean"] == pytest.approx(52.5, abs=1e-4)
    assert reg["objects"]["per_image_mean"]["mean"] == pytest.approx(55.0, abs=1e-4)
    assert reg["objects"]["pooled"]["pct_22_5"] == 0.0
    assert reg["objects"]["pooled"]["median"] == pytest.approx(60, abs=0.02)
    assert reg["diffuse"]["pooled"]["mean"] == pytest.approx(60, abs=1e-4)
    assert reg["diffuse"]["per_image_mean"]["images"] == 2
    t = reg["transparent"]
    assert t["pooled"]["count"] == 2 and t["pooled"]["mean"] == pytest.approx(30, abs=1e-4)
    assert t["per_image_mean"]["images"] == 1 and t["pooled"]["pct_22_5"] == 0.0 and t["pooled"]["pct_11_25"] == 0.0
    assert reg["specular"]["pooled"]["count"] == 0 and math.isnan(reg["specular"]["pooled"]["mean"])
    assert reg["specular"]["per_image_mean"]["images"] == 0
    assert res["boundaries"]["tolerance_px"] == 2  # the boundary section as before

    rel = res["raw_depth_reliability"]  # only sample A has raw_depth.png
    assert rel["images"] == 1 and rel["predicted"] == "the network has no reliability output"
    assert tuple(rel["regions"]) == ("all",) + SAMPLE_REGIONS
    labels = {k: tuple(v["labels"][c] for c in ("count", "missing", "wrong")) for k, v in rel["regions"].items()}
    assert labels == {"all": (16, 3, 3), "table": (10, 1, 0), "objects": (6, 2, 3), "diffuse": (4, 2, 1),
                      "specular": (0, 0, 0), "transparent": (2, 0, 2)}
    assert rel["regions"]["objects"]["labels"]["unreliable_fraction"] == pytest.approx(5 / 6)
    base = rel["regions"]["objects"]["baseline_raw_missing"]
    # raw = 0 finds the 2 missing of the 5 unreliable object pixels and nothing else
    assert base["precision"] == 1.0 and base["recall"] == pytest.approx(0.4) and base["f1"] == pytest.approx(4 / 7)
    assert base["auc"] == pytest.approx(0.7)  # (1 + R - FPR) / 2 with R = 0.4, FPR = 0
    assert rel["regions"]["all"]["baseline_raw_missing"]["recall"] == pytest.approx(0.5)
    assert rel["regions"]["transparent"]["baseline_raw_missing"]["recall"] == 0.0
    assert [rel["regions"][k]["labels"]["images"] for k in ("specular", "transparent")] == [0, 1]


def test_samples_without_mask_or_raw_depth_have_no_new_sections(tmp_path):
    from specdepth.io import write_color, write_normals_exr

    folder = tmp_path / "data" / "000000"
    folder.mkdir(parents=True)
    write_color(folder / "color.png", np.full((4, 4, 3), 100, np.uint8))
    write_normals_exr(folder / "normals.exr", np.broadcast_to(_tilted(10), (4, 4, 3)).copy())
    res = evaluate_folders(_predict_flat, [folder], ("normals",)).result()
    assert res["normals"]["pooled"]["mean"] == pytest.approx(10, abs=1e-4)
    assert "normal_regions" not in res and "raw_depth_reliability" not in res


def _write_cleargrasp(root, scale: int = 1):
    """One 4x4 ClearGrasp frame (x ``scale``): glass in the top-left 2x2 at 60 degrees from the
    camera axis; raw depth missing on the glass' (0, 0), (0, 1) and the table's (2, 2), 0.7 m
    (wrong) on the glass' (1, 0), (1, 1); the opaque truth 0.5 m with a hole (NaN) at (3, 3)."""
    from specdepth.io import write_color

    root.mkdir(parents=True)
    stored = np.zeros((4, 4, 3), np.float32)
    stored[..., 2] = 1.0  # (x, y up, z to the viewer): faces the camera
    r = np.radians(60)
    stored[:2, :2] = (np.sin(r), 0.0, np.cos(r))
    stored = _up(stored, scale)
    write_exr(root / "000-normals.exr", {"R": stored[..., 0], "G": stored[..., 1], "B": stored[..., 2]})
    write_color(root / "000-transparent-rgb-img.jpg", _up(np.full((4, 4, 3), 90, np.uint8), scale))
    mask = np.zeros((4, 4), np.uint8)
    mask[:2, :2] = 255
    write_color(root / "000-mask.png", _up(mask, scale))
    raw = np.full((4, 4), 0.5, np.float32)
    raw[0, :2] = 0.0
    raw[1, :2] = 0.7
    raw[2, 2] = 0.0
    truth = np.full((4, 4), 0.5, np.float32)
    truth[3, 3] = np.nan
    for name, depth in (("000-transparent-depth-img.exr", raw), ("000-opaque-depth-img.exr", truth)):
        write_exr(root / name, {c: _up(depth, scale) for c in "RGB"})
    return root


def test_cleargrasp_all_pixels_glass_and_reliability(tmp_path):
    cg = evaluate_cleargrasp(_predict_flat, _write_cleargrasp(tmp_path / "cg"), size=None)
    assert cg["frames"] == 1 and "boundary truth" in cg["boundaries_note"]
    assert cg["all_pixels"]["pooled"]["mean"] == pytest.approx(4 * 60 / 16, abs=1e-3)
    assert cg["inside_mask"]["pooled"]["count"] == 4
    assert cg["inside_mask"]["pooled"]["mean"] == pytest.approx(60, abs=1e-3)
    rel = cg["raw_depth_reliability"]["regions"]
    assert tuple(rel) == ("all", "glass")
    # 15 pixels with truth (the hole is not counted): 3 missing, 2 wrong; the glass: 4, 2 missing, 2 wrong
    assert [rel["all"]["labels"][k] for k in ("count", "missing", "wrong")] == [15, 3, 2]
    assert [rel["glass"]["labels"][k] for k in ("count", "missing", "wrong")] == [4, 2, 2]
    assert rel["glass"]["baseline_raw_missing"]["precision"] == 1.0 and rel["glass"]["labels"]["images"] == 1
    assert [r["name"] for r in rel["glass"]["images"]] == ["000"]  # per-image rows
    assert rel["glass"]["baseline_raw_missing"]["recall"] == pytest.approx(0.5)
    assert rel["all"]["baseline_raw_missing"]["recall"] == pytest.approx(0.6)
    # resized by nearest neighbour to 2x2: the top-left pixel of each 2x2 block survives
    small = evaluate_cleargrasp(_predict_flat, tmp_path / "cg", size=(2, 2))["raw_depth_reliability"]["regions"]
    assert small["glass"]["labels"]["count"] == 1


def test_eval_nets_command_reports_regions_and_reliability(tmp_path, capsys):
    from specdepth.cli.main import main
    from specdepth.nets.card import shipped_weights

    onnx = [p for p in shipped_weights() if p.suffix == ".onnx" and p.name.startswith("joint")]
    if not onnx:
        pytest.skip("no shipped joint ONNX network")
    data = _write_samples(tmp_path / "data", scale=8)  # 32x32: the network's multiple
    cg = _write_cleargrasp(tmp_path / "cg", scale=8)
    report = tmp_path / "eval.json"
    assert main(["eval-nets", "--weights", str(onnx[0]), "--threads", "1", "--data", str(data), "--cleargrasp", str(cg),
                 "--cleargrasp-size", "native", "-o", str(report)]) == 0
    out = json.loads(report.read_text())
    assert out["data"]["normals"]["pooled"]["count"] == 2 * 32 * 32
    assert {k: v["pooled"]["count"] for k, v in out["data"]["normal_regions"].items()} == {
        "table": 64 * 24, "objects": 64 * 8, "diffuse": 64 * 6, "specular": 0, "transparent": 64 * 2}
    assert out["data"]["boundaries"]["tolerance_px"] == 2
    rel = out["data"]["raw_depth_reliability"]["regions"]
    assert rel["objects"]["labels"]["count"] == 64 * 6 and rel["objects"]["labels"]["wrong"] == 64 * 3
    assert out["cleargrasp"]["inside_mask"]["pooled"]["count"] == 64 * 4
    assert out["cleargrasp"]["raw_depth_reliability"]["regions"]["glass"]["labels"]["missing"] == 64 * 2
    printed = capsys.readouterr().err
    assert "unreliable" in printed and "ClearGrasp" in printed and "transparent" in printed
