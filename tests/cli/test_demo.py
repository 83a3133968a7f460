"""``specdepth demo`` on a small example: outputs, strict-JSON metrics, the 5-panel figure."""

from __future__ import annotations

import json
import math

import numpy as np

from specdepth.cli.main import main
from specdepth.io import read_color, read_depth
from specdepth.pipeline.outputs import OUTPUT_FILES

WIDTH, HEIGHT = 212, 120


def test_demo_writes_outputs_and_beats_a_measured_bound(tmp_path, capfd):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--width", str(WIDTH), "--height", str(HEIGHT)]) == 0
    err = capfd.readouterr().err
    assert "Traceback" not in err and "raw_holes" in err

    assert set(OUTPUT_FILES) | {"metrics.json", "inputs"} <= {p.name for p in out.iterdir()}
    assert {"color.png", "depth_raw.png", "intrinsics.json", "normals.exr", "boundaries.png",
            "depth_truth.exr"} <= {p.name for p in (out / "inputs").iterdir()}
    assert [p for p in out.rglob("*") if ".tmp-" in p.name] == []

    def reject(constant):  # NaN of empty regions must be written as null, not as invalid JSON
        raise AssertionError(f"metrics.json holds {constant}")

    metrics = json.loads((out / "metrics.json").read_text(), parse_constant=reject)
    assert set(metrics) == {"all", "raw_holes", "wrong_patch", "objects"}
    holes = metrics["raw_holes"]
    assert holes["raw"]["count"] == 0 and holes["raw"]["rmse"] is None  # raw has no depth in its holes
    completed = holes["completed"]
    assert completed["count"] > 500  # measured 1187 hole pixels
    assert math.isfinite(completed["rmse"]) and completed["rmse"] < 0.012  # measured 5.8 mm
    wrong = metrics["wrong_patch"]  # the simulated reflection: a shiny face at the table's depth
    assert wrong["raw"]["rmse"] > 0.03 and wrong["completed"]["rmse"] < wrong["raw"]["rmse"] / 5
    # without the removal the optimisation keeps much of the wrong depth (thesis Fig. 39)
    assert wrong["no_removal"]["rmse"] > 3 * wrong["completed"]["rmse"]
    assert metrics["all"]["completed"]["rmse"] < 0.010  # measured 4.4 mm

    depth = read_depth(out / "depth_completed.npy")
    assert depth.shape == (HEIGHT, WIDTH) and (depth > 0).all()

    figure = read_color(out / "comparison.png")  # colour | raw | cleaned | completed | ground truth
    assert figure.shape[1] > 4 * figure.shape[0]
    assert figure.std() > 10  # not a blank image
    assert np.unique(figure.reshape(-1, 3), axis=0).shape[0] > 100
