"""``specdepth demo`` on the bundled frames: outputs, strict-JSON metrics, the stacked figure, and
the measured error beside the baselines (held to the numbers measured when the frames were made)."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
    objects = {m: mean[m]["objects"]["rmse"] for m in ("raw", "telea", "zhang_funkhouser", "thesis", "completed")}
    # measured on 2026-12-23 (learned removal): raw 48.0 (valid pixels only), Telea 47.9, Z&F 45.7,
    # thesis removal 42.7, ours 43.9 mm (the demo frames are of the stereo sensor model, the
    # wrong-depth classifier learned on the rules model's)
    assert objects["completed"] < min(objects["telea"], objects["zhang_funkhouser"])
    assert objects["completed"] < 0.046
    assert mean["completed"]["all"]["coverage"] == 1.0 > mean["raw"]["all"]["coverage"]
    assert mean["raw"]["holes"]["rmse"] is None  # raw has no depth in its holes

    figure = read_color(out / "demo_comparison.png")  # 3 rows: colour | raw | cleaned | completed | truth
    assert figure.shape[0] > 2 * figure.shape[1] / 5 and figure.std() > 10
    assert np.unique(figure.reshape(-1, 3), axis=0).shape[0] > 100


def test_thesis_removal_reproduces_the_result_before_the_learned_one():
    """``removal="thesis"`` is the pipeline as it was before the learned removal (main at 55f4149,
    whose `specdepth demo` gave these object RMSEs on the three bundled frames, and the same depth
    maps to the bit: no region there is left unanchored, so the island fill changes nothing)."""
    from specdepth.cli.demo import DEMO_DATA
    from specdepth.eval.datasets import generator_sources
    from specdepth.eval.runner import region_metrics
    from specdepth.pipeline import CorrectionConfig, GuidancePredictor, correct_frame

    predictor = GuidancePredictor(threads=1)
    before_mm = {"000000": 64.214, "000001": 30.313, "000002": 33.451}
    for source in generator_sources(DEMO_DATA, dataset="demo"):
        frame = source.load()
        result = correct_frame(frame.color, frame.raw, frame.intrinsics, CorrectionConfig(removal="thesis"), predictor)
        rmse = region_metrics(result.completed, frame, sparse=False)["objects"]["rmse"]
        assert 1000 * rmse == pytest.approx(before_mm[frame.name], abs=0.01), frame.name
        assert result.completion.unanchored.sum() == 0
