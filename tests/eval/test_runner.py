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
        return Guidance(frame.true_normals, frame.true_boundaries, (intrinsics.width, intrinsics.height), 0.0)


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
    for region in REGIONS:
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
    """With exact guidance and all three removal steps (the oracle; here also "+ normal removal",
    whose "predicted" guidance is the truth too) the pipeline halves every baseline's error."""
    rmse = {k: v["objects"]["rmse"] for k, v in evaluation.metrics.items()}
    for method in ("oracle", "with_normal_removal"):
        for baseline in ("raw", "telea", "nearest", "joint_bilateral", "zhang_funkhouser"):
            assert rmse[method] < 0.5 * rmse[baseline], (method, baseline, rmse)
    # the removal is what helps: the same guidance without it keeps the mirrored depth
    spec = {k: v["specular"]["delta_1.05"] for k, v in evaluation.metrics.items()}
    assert spec["oracle"] > spec["oracle_no_removal"] + 5.0
    # the shipped default skips step (b) with predicted normals: it keeps the mirrored patch
    assert spec["full"] < spec["with_normal_removal"]


def test_removal_takes_wrong_depth(evaluation, frame):
    assert set(evaluation.removal) == {"full", "with_normal_removal", "oracle"}
    objects = evaluation.removal["oracle"]["objects"]
    counts = objects["any"]
    assert counts["wrong"] > 100  # the mirrored patch
    assert counts["removed_wrong"] >= 0.9 * counts["wrong"]
    # far more precise than removing object depth at random
    has_depth = (frame.raw > 0) & frame.regions["objects"]
    assert counts["removed_wrong"] / counts["removed"] > 1.5 * counts["wrong"] / has_depth.sum()
    assert counts["removed"] <= sum(objects[s]["removed"] for s in ("boundary", "normal_angle", "opening"))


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


def _fake(rmse: dict, delta: float = 95.0) -> dict:
    return {"kind": "generator", "size": [424, 240], "timings": {"full": {"total": 0.1}},
            "metrics": {k: {"objects": {"rmse": rmse.get(k, 1.0), "delta_1.05": delta}} for k in METHOD_KEYS}}


def test_targets():
    rows = check_targets({"a": _fake({"full": 0.010, "zhang_funkhouser": 0.020, "raw": 0.012}),
                          "b": _fake({"full": 0.015, "zhang_funkhouser": 0.020, "telea": 0.014}, delta=80.0)})
    met = {(r["dataset"], r["target"].split(" (")[0]): r["met"] for r in rows}
    assert met[("a", "object RMSE ≥ 30 % below Zhang & Funkhouser")] is True
    assert met[("a", "object RMSE below every baseline")] is True
    assert met[("a", "object δ1.05 ≥ 90 %")] is True
    assert met[("b", "object RMSE ≥ 30 % below Zhang & Funkhouser")] is False  # 25 %
    assert met[("b", "object RMSE below every baseline")] is False  # Telea is better
    assert met[("b", "object δ1.05 ≥ 90 %")] is False
    assert met[("a", "total latency at 424x240 ≤ 0.15 s")] is True
    best = next(r for r in rows if r["dataset"] == "b" and r["target"] == "object RMSE below every baseline")
    assert best["best_baseline"] == "telea"
    real = check_targets({"cg": dict(_fake({"full": 0.02, "telea": 0.03}), kind="cleargrasp", size=[64, 48])})
    assert [(r["target"], r["met"]) for r in real] == [("object RMSE below Telea inpainting", True)]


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
    for label in ("Telea inpainting", "Zhang & Funkhouser", "full + normal removal", "oracle full", "object pixels",
                  "specular-object pixels", "holes in the raw depth", "## Targets", "what the removal took"):
        assert label in report, label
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
