"""Every method on one analytic frame, the per-region metrics, aggregation, targets, and the
whole suite with its cache and report. Guidance: the frame's exact normals and boundaries (the
shipped networks run in tests/cli/test_evaluate.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from specdepth.eval.datasets import REGIONS, generator_sources, load_generator_frame, write_analytic_sample
from specdepth.eval.runner import METHOD_KEYS, Evaluator, aggregate, region_metrics
from specdepth.eval.suite import DatasetSpec, check_targets, run_suite
from specdepth.pipeline import Guidance
from specdepth.scene.analytic import make_tabletop_scene

# 212x120, seed 79: every object keeps some depth through the oracle's removal (no island that
# no observed depth reaches), and a shiny box carries a wrong (mirrored) depth patch that only
# the removal step takes out.
WIDTH, HEIGHT, SEED = 212, 120, 79


class TrueGuidance:
    """Guidance from the frame's own ground truth, counting its calls."""

    def __init__(self, frames: dict):
        self.frames = frames
        self.calls = 0

    def __call__(self, color, intrinsics, raw_depth):
        self.calls += 1
        frame = next(f for f in self.frames.values() if f.color is color or np.array_equal(f.color, color))
        return Guidance(frame.true_normals, frame.true_boundaries, (intrinsics.width, intrinsics.height), 0.0,
                        extras=oracle_extras(frame))


def oracle_extras(frame) -> dict:
    """The learned removal's heads as a perfect network would give them: reliability 1 where the
    raw depth is missing or > 10 mm off, no transparent pixel, confident normals."""
    wrong = ~(frame.raw > 0) | (np.abs(frame.raw - frame.truth) > 0.010)
    shape = frame.raw.shape
    return {"reliability": wrong.astype(np.float32), "transparent": np.zeros(shape, np.float32),
            "confidence": np.full(shape, 50.0, np.float32)}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("analytic")
    for i, seed in enumerate((SEED, 2)):
        write_analytic_sample(root / f"{i:06d}", make_tabletop_scene(WIDTH, HEIGHT, seed))
    return root


@pytest.fixture(scope="module")
def frame(dataset):
    return load_generator_frame(dataset / "000000", "analytic")


@pytest.fixture(scope="module")
def evaluation(frame):
    return Evaluator(TrueGuidance({"f": frame})).evaluate(frame)


def test_metrics_of_the_truth_are_exact(frame):
    m = region_metrics(frame.truth, frame, sparse=False)
    assert not frame.regions["transparent"].any() and m["transparent"]["count"] == 0  # no glass here
    for region in (r for r in REGIONS if r != "transparent"):
        assert m[region]["rmse"] == 0.0 and m[region]["mae"] == 0.0 and m[region]["rel"] == 0.0
        assert m[region]["delta_1.05"] == 100.0 and m[region]["coverage"] == 1.0
        assert m[region]["count"] == m[region]["pixels"] == frame.regions[region].sum()


def test_sparse_and_dense_scoring(frame):
    raw = region_metrics(frame.raw, frame, sparse=True)
    assert raw["holes"]["count"] == 0 and math.isnan(raw["holes"]["rmse"]) and raw["holes"]["coverage"] == 0.0
    assert raw["all"]["coverage"] == pytest.approx((frame.raw[frame.regions["all"]] > 0).mean())
    dense = region_metrics(frame.raw, frame, sparse=False)  # the holes count as predictions of 0
    assert dense["holes"]["delta_1.25"] == 0.0
    assert dense["holes"]["mae"] == pytest.approx(frame.truth[frame.regions["holes"]].mean(), rel=1e-6)
    negative = region_metrics(-frame.truth, frame, sparse=False)  # not a depth: fails every delta
    assert negative["all"]["delta_1.25"] == 0.0 and negative["all"]["coverage"] == 0.0


def test_preservation_per_region(frame):
    """raw_right = the region's raw pixels within 10 mm of the truth (the analytic scene's own
    wrong mask says which are not); a map that keeps the raw depth keeps them all."""
    scene = make_tabletop_scene(WIDTH, HEIGHT, SEED)
    from specdepth.eval.baselines import nearest_fill

    filled = region_metrics(nearest_fill(frame.raw), frame, sparse=False)
    shifted = region_metrics(np.where(frame.raw > 0, frame.raw + 0.006, 0.0), frame, sparse=False)
    raw = region_metrics(frame.raw, frame, sparse=True)
    for region in REGIONS:
        right = int((frame.regions[region] & (scene.raw_depth > 0) & ~scene.wrong_mask).sum())
        assert raw[region]["raw_right"] == raw[region]["raw_kept"] == right, region
        assert filled[region]["raw_right"] == filled[region]["raw_kept"] == right, region
        assert shifted[region]["raw_right"] == right and shifted[region]["raw_kept"] == 0, region
    assert raw["objects"]["raw_right"] > 100 and raw["holes"]["raw_right"] == 0
    assert raw["specular"]["raw_right"] + raw["diffuse"]["raw_right"] == raw["objects"]["raw_right"]


def test_every_method_and_region(evaluation, frame):
    assert set(evaluation.metrics) == set(METHOD_KEYS)
    for key, regions in evaluation.metrics.items():
        assert set(regions) == set(REGIONS)
        if key not in ("raw", "full_cleaned"):
            assert regions["all"]["coverage"] == 1.0, key
    assert evaluation.maps["full_cleaned"].shape == frame.raw.shape
    assert set(evaluation.timings["full"]) == {"removal", "optimisation", "total"}
    assert evaluation.timings["full"]["total"] >= evaluation.timings["full"]["optimisation"]


def test_pipeline_beats_the_baselines_on_objects(evaluation):
    """With exact guidance (here the "predicted" guidance is the truth too, with a perfect
    reliability head) both removals halve every baseline's error on the objects."""
    rmse = {k: v["objects"]["rmse"] for k, v in evaluation.metrics.items()}
    for method in ("oracle", "oracle_thesis", "full"):
        for baseline in ("raw", "telea", "nearest", "joint_bilateral", "zhang_funkhouser"):
            assert rmse[method] < 0.5 * rmse[baseline], (method, baseline, rmse)
    # the removal is what helps: the same guidance without it keeps the mirrored depth
    spec = {k: v["specular"]["delta_1.05"] for k, v in evaluation.metrics.items()}
    assert spec["oracle"] > spec["oracle_no_removal"] + 5.0
    # the thesis's removal without step (b) keeps the mirrored patch; a reliable head drops it
    assert spec["full"] > spec["thesis"] + 5.0
    assert spec["thesis"] < spec["thesis_all_steps"]


def test_removal_takes_wrong_depth(evaluation, frame):
    assert set(evaluation.removal) == {"full", "thesis", "thesis_all_steps", "oracle", "oracle_thesis"}
    objects = evaluation.removal["oracle_thesis"]["objects"]
    counts = objects["any"]
    assert counts["wrong"] > 100  # the mirrored patch
    assert counts["removed_wrong"] >= 0.9 * counts["wrong"]
    # far more precise than removing object depth at random
    has_depth = (frame.raw > 0) & frame.regions["objects"]
    assert counts["removed_wrong"] / counts["removed"] > 1.5 * counts["wrong"] / has_depth.sum()
    assert counts["removed"] <= sum(objects[s]["removed"] for s in ("boundary", "normal_angle", "opening"))
    # a reliability of 1 on exactly the wrong pixels drops exactly them
    learned = evaluation.removal["oracle"]["objects"]["dropped"]
    assert learned["removed"] == learned["removed_wrong"] == learned["wrong"] == counts["wrong"]


def test_aggregate_means_over_frames_where_evaluated(evaluation):
    a = evaluation.metrics
    b = json.loads(json.dumps(a, default=float).replace("NaN", "null"))  # as read back from the cache
    b["full"]["objects"] = dict(b["full"]["objects"], rmse=3 * a["full"]["objects"]["rmse"], count=10)
    out = aggregate([a, b])
    assert out["full"]["objects"]["rmse"] == pytest.approx(2 * a["full"]["objects"]["rmse"])
    assert out["full"]["objects"]["images"] == 2 and out["full"]["objects"]["frames"] == 2
    assert out["full"]["objects"]["count"] == a["full"]["objects"]["count"] + 10
    assert out["raw"]["holes"]["images"] == 0 and math.isnan(out["raw"]["holes"]["rmse"])
    assert out["raw"]["holes"]["frames"] == 2 and out["raw"]["holes"]["coverage"] == 0.0


def test_aggregate_pools_the_preservation_counts(frame):
    """Counts summed over frames, then divided; NaN where no raw pixel was right. (Per-frame
    metrics of two maps only: no pipeline run.)"""
    from specdepth.eval.baselines import nearest_fill

    shifted = np.where(frame.raw > 0, frame.raw + 0.006, 0.0)
    a = {"raw": region_metrics(frame.raw, frame, sparse=True), "full": region_metrics(shifted, frame, sparse=False)}
    b = json.loads(json.dumps(a, default=float).replace("NaN", "null"))  # as read back from the cache
    b["full"] = json.loads(json.dumps(region_metrics(nearest_fill(frame.raw), frame, sparse=False), default=float)
                           .replace("NaN", "null"))
    right = a["raw"]["objects"]["raw_right"]
    out = aggregate([a, b])
    assert right > 100
    assert (out["full"]["objects"]["raw_right"], out["full"]["objects"]["raw_kept"]) == (2 * right, right)
    assert out["full"]["objects"]["preserved"] == 0.5  # frame a kept none, frame b all
    assert out["raw"]["objects"]["preserved"] == 1.0
    assert math.isnan(out["full"]["holes"]["preserved"]) and out["full"]["holes"]["raw_right"] == 0
    assert out["telea"]["objects"]["raw_right"] == 0 and math.isnan(out["telea"]["objects"]["preserved"])


def _fake(rmse: dict, delta: float = 95.0, preserved: float = 0.995, kind: str = "generator", size=(424, 240),
          total: float = 0.09, per_frame: dict | None = None) -> dict:
    """A dataset of run_suite's result: object aggregates (RMSE per method, default 1 m) and
    per-frame object RMSE."""
    return {"kind": kind, "size": list(size), "timings": {"full": {"total": total}},
            "metrics": {k: {"objects": {"rmse": rmse.get(k, 1.0), "delta_1.05": delta, "preserved": preserved}}
                        for k in METHOD_KEYS},
            "per_frame_object_rmse": per_frame or {}}


def _met(rows: list[dict]) -> dict:
    return {(r["dataset"], r["target"].split(" (")[0]): r for r in rows}


def test_generator_targets():
    rows = _met(check_targets({"a": _fake({"full": 0.010, "zhang_funkhouser": 0.020}),
                               "b": _fake({"full": 0.015, "zhang_funkhouser": 0.020}, delta=80.0, preserved=0.98,
                                          total=0.12)}))
    reduction = rows[("a", "object RMSE ≥ 30 % below Zhang & Funkhouser")]
    assert reduction["met"] is True and reduction["value"] == pytest.approx(0.5) and reduction["unit"] == "fraction"
    assert rows[("b", "object RMSE ≥ 30 % below Zhang & Funkhouser")]["value"] == pytest.approx(0.25)
    assert rows[("b", "object RMSE ≥ 30 % below Zhang & Funkhouser")]["met"] is False
    assert rows[("a", "object δ1.05 ≥ 90 %")]["met"] is True and rows[("b", "object δ1.05 ≥ 90 %")]["met"] is False
    keep = "object pixels the camera had right kept ≥ 99 %"
    assert rows[("a", keep)]["met"] is True and rows[("b", keep)]["met"] is False
    assert rows[("a", keep)]["required"] == 0.99
    latency = "total latency at 424x240 ≤ 0.1 s"
    assert rows[("a", latency)]["met"] is True and rows[("b", latency)]["met"] is False
    assert "during the evaluation, not the benchmark" in rows[("a", latency)]["target"]
    assert not any("every frame" in t or "39 mm" in t for _, t in rows)


def test_cleargrasp_targets_need_every_frame():
    """Three frames; in 002 the pipeline beats Telea but not Zhang & Funkhouser: 2 of 3 won."""
    per_frame = {"000": {"full": 0.030, "telea": 0.050, "zhang_funkhouser": 0.040},
                 "001": {"full": 0.020, "telea": 0.050, "zhang_funkhouser": 0.030},
                 "002": {"full": 0.036, "telea": 0.050, "zhang_funkhouser": 0.035},
                 "003": {"full": None, "telea": None, "zhang_funkhouser": None}}  # no object pixels: not counted
    mean = (0.030 + 0.020 + 0.036) / 3  # 28.7 mm
    rows = check_targets({"cg": _fake({"full": mean}, kind="cleargrasp", size=(1280, 720), total=0.7,
                                      per_frame=per_frame)})
    by = _met(rows)
    every = by[("cg", "object RMSE below Telea and Zhang & Funkhouser on every frame")]
    assert (every["value"], every["required"], every["unit"], every["met"]) == (2, 3, "frames", False)
    assert every["frames_lost"] == ["002"]
    assert by[("cg", "mean object RMSE ≤ 39 mm")]["met"] is True
    stretch = by[("cg", "mean object RMSE ≤ 29 mm")]
    assert stretch["stretch"] is True and stretch["met"] is True and stretch["required"] == 0.029
    assert by[("cg", "object pixels the camera had right kept ≥ 99 %")]["met"] is True
    assert by[("cg", "total latency at 1280x720 ≤ 0.6 s")]["met"] is False
    assert not any("Zhang & Funkhouser" in t and "30 %" in t for _, t in by)
    for row in rows:
        assert {"dataset", "target", "value", "required", "unit", "met"} <= set(row)
    per_frame["002"]["full"] = 0.034
    won = _met(check_targets({"cg": _fake({"full": 0.045}, kind="cleargrasp", per_frame=per_frame)}))
    assert won[("cg", "object RMSE below Telea and Zhang & Funkhouser on every frame")]["met"] is True
    assert won[("cg", "mean object RMSE ≤ 39 mm")]["met"] is False


def test_suite_writes_the_report_and_resumes(tmp_path, dataset):
    sources = generator_sources(dataset, "analytic")
    frames = {s.name: s.load() for s in sources}
    guide = TrueGuidance(frames)
    spec = DatasetSpec("analytic", "generator", dataset, sources)
    result = run_suite([spec], tmp_path, Evaluator(guide), figures=1)
    calls = guide.calls
    assert calls >= len(sources)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    ds = metrics["datasets"]["analytic"]
    assert ds["frames"] == 2 and ds["size"] == [WIDTH, HEIGHT]
    assert set(ds["metrics"]) == set(METHOD_KEYS)
    assert ds["metrics"]["full"]["objects"]["rmse"] == result["datasets"]["analytic"]["metrics"]["full"]["objects"]["rmse"]
    report = (tmp_path / "report.md").read_text()
    for label in ("Telea inpainting", "Zhang & Funkhouser", "thesis removal, 3 steps", "oracle learned", "object pixels",
                  "specular-object pixels", "holes in the raw depth", "## Targets", "what the removal took"):
        assert label in report, label
    for label in ("## Never worse where the camera was right", "### analytic: object RMSE per frame [mm]",
                  "| method | 000000 | 000001 | mean |", "No transparent-object pixels in analytic",
                  "learned (shipped default)"):
        assert label in report, label
    full = ds["metrics"]["full"]["objects"]
    assert full["preserved"] == pytest.approx(full["raw_kept"] / full["raw_right"], rel=1e-5)
    assert ds["metrics"]["raw"]["objects"]["preserved"] == 1.0
    first = next(line for line in report.splitlines() if line.startswith("| raw depth |"))
    assert first == "| raw depth | 100.00 | 100.00 |"  # the preservation table comes first
    figures = sorted((tmp_path / "figures").iterdir())
    assert [p.name for p in figures] == ["analytic-000000-comparison.png", "analytic-000000-errors.png"]
    assert all(20_000 < p.stat().st_size < 300_000 for p in figures)
    assert len(list((tmp_path / "frames" / "analytic").glob("*.json"))) == 2

    # a second run reads every frame from the cache: no guidance is predicted again
    first = (tmp_path / "metrics.json").read_text()
    run_suite([spec], tmp_path, Evaluator(guide), figures=1)
    assert guide.calls == calls
    assert (tmp_path / "metrics.json").read_text() == first
    # other settings: the frames are evaluated again
    from specdepth.depth.cleanup import CleanupConfig
    from specdepth.pipeline import CorrectionConfig

    run_suite([spec], tmp_path, Evaluator(guide, CorrectionConfig(cleanup=CleanupConfig(opening_diameter_px=3))),
              figures=0)
    assert guide.calls > calls
