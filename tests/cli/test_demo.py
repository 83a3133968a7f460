"""``specdepth demo`` on the bundled frames: outputs, strict-JSON metrics, the stacked figure, and
the measured error beside the baselines (held to the numbers measured when the frames were made)."""

from __future__ import annotations

import json

import numpy as np

from specdepth.cli.main import main
from specdepth.io import read_color, read_depth
from specdepth.pipeline.outputs import OUTPUT_FILES


def test_demo_corrects_the_bundled_frames_and_beats_the_baselines(tmp_path, capfd):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out)]) == 0
    err = capfd.readouterr().err
    assert "Traceback" not in err and "specdepth" in err and "Telea" in err
    assert [p for p in out.rglob("*") if ".tmp-" in p.name] == []

    def reject(constant):  # NaN of empty regions must be written as null, not as invalid JSON
        raise AssertionError(f"metrics.json holds {constant}")

    metrics = json.loads((out / "metrics.json").read_text(), parse_constant=reject)
    assert metrics["frames"] == ["000000", "000001", "000002"]
    for frame in metrics["frames"]:
        assert set(OUTPUT_FILES) <= {p.name for p in (out / frame).iterdir()}
        depth = read_depth(out / frame / "depth_completed.npy")
        assert depth.shape == (240, 424) and (depth > 0).mean() > 0.99
    mean = metrics["mean_over_frames"]
    objects = {m: mean[m]["objects"]["rmse"] for m in ("raw", "telea", "zhang_funkhouser", "completed")}
    # measured at 15:50 on 2026-12-16: raw 48.0 (valid pixels only), Telea 47.9, Z&F 45.0, ours 40.7 mm
    assert objects["completed"] < min(objects["telea"], objects["zhang_funkhouser"])
    assert objects["completed"] < 0.046
    assert mean["completed"]["all"]["coverage"] == 1.0 > mean["raw"]["all"]["coverage"]
    assert mean["raw"]["holes"]["rmse"] is None  # raw has no depth in its holes

    figure = read_color(out / "demo_comparison.png")  # 3 rows: colour | raw | cleaned | completed | truth
    assert figure.shape[0] > 2 * figure.shape[1] / 5 and figure.std() > 10
    assert np.unique(figure.reshape(-1, 3), axis=0).shape[0] > 100
