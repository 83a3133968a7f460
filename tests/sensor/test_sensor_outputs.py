"""raw_depth.png through `specdepth generate --sensor rules` and `specdepth sensor`."""

import importlib.util
import json

import cv2
import numpy as np
import pytest

from specdepth.cli.main import main
from specdepth.scene.sample import read_sample
from specdepth.sensor.rules import simulate_rules

needs_bpy = pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs bpy (specdepth[render])")
# 128x96: at 64x48 the D435's disparity noise alone (σZ ∝ Z² / fx) is near the 10 mm median bound
ARGS = ["--count", "2", "--seed", "4", "--resolution", "128x96", "--samples", "2", "--no-denoise"]


def _raw(folder):
    return cv2.imread(str(folder / "raw_depth.png"), cv2.IMREAD_UNCHANGED)


@needs_bpy
def test_generate_with_rules_writes_the_simulation_and_sensor_reproduces_it(tmp_path, capfd):
    out = tmp_path / "ds"
    assert main(["generate", "-o", str(out), *ARGS, "--sensor", "rules"]) == 0
    for i in range(2):
        folder = out / f"{i:06d}"
        raw = _raw(folder)
        assert raw.dtype == np.uint16 and raw.shape == (96, 128)
        expected = np.round(simulate_rules(read_sample(folder)) / 0.001).astype(np.uint16)
        np.testing.assert_array_equal(raw, expected)  # the same simulation, from the files
        meta = json.loads((folder / "raw_depth.json").read_text())
        assert meta["level"] == "rules" and meta["depth_unit_m"] == 0.001
        truth = read_sample(folder)["depth"]
        valid = (raw > 0) & (truth > 0)
        assert valid.mean() > 0.3  # a D435 sees most of a table scene
        assert np.median(np.abs(raw[valid] * 0.001 - truth[valid])) < 0.01
    assert json.loads((out / "dataset.json").read_text())["settings"]["sensor"] == "rules"

    # the same dataset with another sensor level is another dataset: refused, one line
    capfd.readouterr()
    assert main(["generate", "-o", str(out), *ARGS, "--sensor", "stereo"]) == 2
    assert len(capfd.readouterr().err.strip().splitlines()) == 1

    # `specdepth sensor` skips what is there, and --force rewrites the same bytes
    before = (out / "000001" / "raw_depth.png").read_bytes()
    (out / "000000" / "raw_depth.png").unlink()
    assert main(["sensor", "--data", str(out), "--level", "rules"]) == 0
    assert "1 already simulated, 1 to do" in " ".join(capfd.readouterr().err.split())  # rich wraps lines
    assert main(["sensor", "--data", str(out / "000001"), "--force"]) == 0
    assert (out / "000001" / "raw_depth.png").read_bytes() == before


def test_sensor_bad_input_is_one_line_exit_2(tmp_path, capfd):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "half" / "000000").mkdir(parents=True)
    (tmp_path / "half" / "000000" / "scene.json").write_text("{}")
    for args in (["--data", str(tmp_path / "missing")], ["--data", str(tmp_path / "file.txt")],
                 ["--data", str(tmp_path)], ["--data", str(tmp_path / "half" / "000000")],
                 ["--data", str(tmp_path / "half"), "--keep-ir"]):
        capfd.readouterr()
        assert main(["sensor", *args]) == 2, args
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("specdepth: error:"), err


@needs_bpy
def test_contact_sheet_shows_the_raw_depth(tmp_path):
    from specdepth.cli.show import load_panels

    out = tmp_path / "ds"
    assert main(["generate", "-o", str(out), *ARGS[:1], "1", *ARGS[2:], "--sensor", "rules"]) == 0
    panels, _ = load_panels(out / "000000", raw=True)
    assert len(panels) == 7  # colour, depth, normals, boundary, mask, material class, raw
    raw = _raw(out / "000000")
    assert (panels[6][raw == 0] == 0).all() and (panels[6][raw > 0].max(axis=-1) > 0).all()
    assert main(["show", "--data", str(out), "-o", str(tmp_path / "sheet.png")]) == 0
    assert cv2.imread(str(tmp_path / "sheet.png")) is not None
