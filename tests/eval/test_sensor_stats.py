import importlib.util
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.eval.sensor_stats import aggregate_reports, noise_vs_distance, sensor_report
from specdepth.metrics.raw_depth import edge_band, error_stats, hole_rate_near_edges, invalid_left_band_px, valid_fraction
from specdepth.truth import discontinuities, fill_nearest
from specdepth.io import write_depth_exr, write_depth_png
from specdepth.sensor import D435Rig

ROOT = Path(__file__).resolve().parents[2]
REALDATA = ROOT.parent / "shared" / "realdata"
K = Intrinsics(160, 120, 200.0, 200.0, 79.5, 59.5)


def _step(width=40, height=20, col=20, near=0.5, far=1.0):
    depth = np.full((height, width), far)
    depth[:, :col] = near
    return depth


def _tilted_plane(k: Intrinsics, z0: float, slope_u: float, slope_v: float = 0.0) -> np.ndarray:
    """Planar depth of a 3-D plane: 1/Z linear in the pixel coordinates."""
    v, u = np.mgrid[0 : k.height, 0 : k.width]
    return 1.0 / (1.0 / z0 + slope_u * (u - k.cx) / k.fx + slope_v * (v - k.cy) / k.fy)


def test_valid_fraction_and_region():
    raw = np.array([[0.5, 0.0], [0.6, 0.7]])
    assert valid_fraction(raw) == 0.75
    assert valid_fraction(raw, np.array([[True, True], [False, False]])) == 0.5
    assert math.isnan(valid_fraction(raw, np.zeros((2, 2), bool)))
    with pytest.raises(ValueError):
        valid_fraction(raw, np.ones((3, 3), bool))


def test_invalid_left_band_and_fill():
    raw = np.full((10, 30), 0.8)
    raw[:, :7] = 0
    raw[0, 3] = 0.8  # one stray pixel: 10 % of its column, still in the band
    assert invalid_left_band_px(raw) == 7
    filled = fill_nearest(raw)
    assert (filled > 0).all() and np.allclose(filled, 0.8)


def test_edge_band_of_a_step():
    depth = _step()  # jump between columns 19 and 20
    edge = discontinuities(depth)
    assert np.flatnonzero(edge.any(axis=0)).tolist() == [19, 20]
    band = edge_band(depth, 3)
    assert np.flatnonzero(band.all(axis=0)).tolist() == list(range(17, 23))  # 3 px each side
    assert not band[:, :17].any() and not band[:, 23:].any()
    assert not edge_band(depth, 0).any()
    # a 1 % step is no discontinuity at rel_jump 2 %; depth next to no depth is one (or not)
    assert not edge_band(_step(near=0.995), 3).any()
    with_bg = _step(near=0.0)
    assert edge_band(with_bg, 2).any(axis=0).tolist().count(True) == 4
    assert not edge_band(with_bg, 2, empty_is_edge=False).any()


def test_hole_rates_near_a_step_edge():
    truth = _step()
    raw = truth.copy()
    raw[::2, 18:22] = 0  # holes only near the edge: half of the 8-px band (4 px each side)
    rate_in, rate_out = hole_rate_near_edges(raw, truth, width_px=4)
    assert rate_in == pytest.approx(0.25) and rate_out == 0.0  # 40 holes / 160 band pixels
    # without a truth, the filled raw depth gives the same edge, hence the same rates
    assert hole_rate_near_edges(raw, None, width_px=4) == pytest.approx((0.25, 0.0))
    # a truth with holes of its own: filled first when it is not complete
    truth_holes = truth.copy()
    truth_holes[5, 30:33] = 0
    assert hole_rate_near_edges(raw, truth_holes, 4, reference_complete=False) == pytest.approx((0.25, 0.0))
    # background in a complete truth is not counted, and its border is an edge
    truth_bg = truth.copy()
    truth_bg[:, 36:] = 0
    raw_bg = raw.copy()
    raw_bg[:, 36:] = 0
    rate_in, rate_out = hole_rate_near_edges(raw_bg, truth_bg, 4)
    assert rate_out == 0.0 and 0 < rate_in < 0.25


def test_error_stats_planted_errors():
    truth = np.full((10, 10), 0.5)
    raw = truth.copy()
    flat = raw.reshape(-1)
    flat[:10] += 0.020  # too far
    flat[10:15] -= 0.030  # too near
    flat[15:20] = 0.0  # missing
    flat[20:30] += 0.004  # right within 10 mm
    s = error_stats(raw, truth)
    assert s["count"] == 95 and s["count_truth"] == 100
    assert s["pct_missing"] == pytest.approx(5.0)
    assert s["pct_wrong"] == pytest.approx(100 * 15 / 95)
    assert s["pct_wrong_too_far"] == pytest.approx(100 * 10 / 15)
    assert s["median_abs_mm"] == pytest.approx(0.0, abs=1e-9)
    assert s["p90_abs_mm"] == pytest.approx(np.percentile(np.abs(raw - truth)[raw > 0] * 1000, 90))
    assert s["mae_mm"] == pytest.approx((10 * 20 + 5 * 30 + 10 * 4) / 95)
    # inside a region; truth-less pixels are ignored
    region = np.zeros_like(truth, dtype=bool)
    region.reshape(-1)[:20] = True
    r = error_stats(raw, truth, region)
    assert r["count"] == 15 and r["pct_missing"] == pytest.approx(25.0) and r["pct_wrong"] == 100.0
    assert r["median_abs_mm"] == pytest.approx(20.0)
    empty = error_stats(np.zeros_like(truth), truth)
    assert empty["pct_missing"] == 100.0 and math.isnan(empty["median_abs_mm"]) and empty["count"] == 0


@pytest.mark.parametrize("sigma_mm", [0.5, 2.0])
def test_noise_of_a_tilted_plane_with_gaussian_noise(sigma_mm):
    rng = np.random.default_rng(1)
    depth = _tilted_plane(K, 0.6, 0.3, 0.2)
    raw = depth + rng.normal(0.0, sigma_mm / 1000, depth.shape)
    raw[rng.random(depth.shape) < 0.03] = 0  # scattered holes: windows with 90 % depth still fit
    out = noise_vs_distance(raw, K, bins_m=(0.5, 0.7))
    (row,) = out["bins"]
    assert row["windows"] > 5000 and row["clipped"] == 0
    assert row["rms_mm"] == pytest.approx(sigma_mm, rel=0.10)
    assert out["fx_px"] == K.fx and out["baseline_m"] == 0.05 and out["subpixel_rms_px"] == 0.08


def test_noise_follows_the_d435_model_across_bins_and_skips_a_step():
    rng = np.random.default_rng(2)
    k = Intrinsics(320, 240, 390.0, 390.0, 159.5, 119.5)
    depth = _tilted_plane(k, 0.75, 1.0)  # about 0.45 .. 1.9 m from left to right
    depth[100:140, 100:140] *= 0.9  # a box in front: its border windows straddle a 10 % step
    sigma = D435Rig().depth_sigma_m(depth, k)
    raw = depth + rng.normal(0.0, 1.0, depth.shape) * sigma
    out = noise_vs_distance(raw, k)
    used = [b for b in out["bins"] if b["windows"] > 2000]
    assert len(used) >= 3
    for b in used:
        assert b["ratio"] == pytest.approx(1.0, abs=0.1), b
        assert b["subpixel_px"] == pytest.approx(0.08, rel=0.1)
        assert b["z_lo_m"] <= b["z_mean_m"] < b["z_hi_m"]
    assert sum(b["clipped"] for b in out["bins"]) > 100  # the step's windows
    # the model's focal length can be the IR imagers' rather than the given camera's
    half = noise_vs_distance(raw, k, fx_px=780.0)
    assert half["fx_px"] == 780.0
    assert half["bins"][2]["model_mm"] == pytest.approx(out["bins"][2]["model_mm"] / 2)


def test_sensor_report_is_strict_json_and_aggregates():
    rng = np.random.default_rng(3)
    truth = _tilted_plane(K, 0.6, 0.2)
    objects = np.zeros(truth.shape, bool)
    objects[40:80, 60:100] = True
    truth[objects] *= 0.9
    raw = truth + rng.normal(0, 0.0005, truth.shape)
    raw[45:50, 60:100] = 0
    shiny = np.zeros_like(objects)
    shiny[40:60, 60:100] = True
    r = sensor_report(raw, K, truth, objects, shiny, fx_px=150.0)
    text = json.dumps(r, allow_nan=False)  # no NaN anywhere
    assert r["valid_fraction"] == pytest.approx(1 - 200 / truth.size)
    assert r["valid_fraction_objects"] == pytest.approx(1 - 200 / 1600)
    assert set(r["errors"]) == {"all", "objects", "outside_objects", "shiny"}
    assert r["errors"]["shiny"]["pct_missing"] == pytest.approx(25.0)
    assert r["holes_near_edges"]["reference"] == "truth" and r["noise"]["fx_px"] == 150.0
    assert r["noise"]["bins"][-1]["rms_mm"] is None  # an empty bin
    bare = sensor_report(raw, K)
    assert "errors" not in bare and bare["valid_fraction_objects"] is None
    assert bare["holes_near_edges"]["reference"] == "raw, filled"

    raw2 = raw.copy()
    raw2[:, :10] = 0
    r2 = sensor_report(raw2, K, truth, objects, shiny, fx_px=150.0)
    agg = aggregate_reports([r, r2])
    json.dumps(agg, allow_nan=False)
    assert agg["frames"] == 2 and len(text) > 100
    assert agg["valid_fraction"] == pytest.approx((r["valid_fraction"] + r2["valid_fraction"]) / 2)
    assert agg["invalid_left_band_px"] == pytest.approx(5.0)
    assert agg["errors"]["all"]["count"] == r["errors"]["all"]["count"] + r2["errors"]["all"]["count"]
    b, b1, b2 = (x["noise"]["bins"][1] for x in (agg, r, r2))
    assert b["windows"] == b1["windows"] + b2["windows"]
    expected = math.sqrt((b1["windows"] * b1["rms_mm"] ** 2 + b2["windows"] * b2["rms_mm"] ** 2) / b["windows"])
    assert b["rms_mm"] == pytest.approx(expected)
    assert agg["holes_near_edges"]["reference"] == "truth"
    assert aggregate_reports([r, bare])["holes_near_edges"]["reference"] == "mixed"


def _load_benchmark():
    spec = importlib.util.spec_from_file_location("sensor_calibration", ROOT / "benchmarks" / "sensor_calibration.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fake_sample(folder, k, materials):
    """A sample folder of a tilted table (0.6 m, 0.2 rad) with two 10x10 px objects (ids 1, 2)
    of ``materials``: (folder, truth depth, mask); raw depth is the caller's."""
    folder.mkdir(parents=True)
    truth = _tilted_plane(k, 0.6, 0.2).astype(np.float32)
    mask = np.zeros(truth.shape, np.uint8)
    mask[10:20, 10:20], mask[30:40, 30:40] = 1, 2
    write_depth_exr(folder / "depth.exr", truth)
    cv2.imwrite(str(folder / "mask.png"), mask)
    (folder / "camera.json").write_text(json.dumps({"intrinsics": k.to_dict()}))
    scene = {"camera": {"preset": "custom"},
             "objects": [{"pass_index": j + 1, "material": m} for j, m in enumerate(materials)]}
    (folder / "scene.json").write_text(json.dumps(scene))
    return folder, truth, mask


def _run_benchmark_on_fake(sim, tmp_path, capsys) -> tuple[str, dict]:
    """benchmarks/sensor_calibration.py on the dataset ``sim`` (no real data): (what it printed,
    its JSON result for that dataset)."""
    out = tmp_path / "out.json"
    assert _load_benchmark().main(["--realdata", str(tmp_path / "none"), "--sim", f"{sim}:fake", "--json", str(out)]) == 0
    return capsys.readouterr().out, json.loads(out.read_text())["datasets"]["sim fake"]


def test_benchmark_sim_column(tmp_path, capsys):
    """A fake simulated dataset (truth + 5 % dropout + noise, made here): shiny objects from
    scene.json, a sample without raw_depth.png skipped with a note, missing real data noted."""
    rng = np.random.default_rng(4)
    sim = tmp_path / "sim"
    k = Intrinsics(64, 48, 60.0, 60.0, 31.5, 23.5)
    for i in range(3):
        folder, truth, mask = _fake_sample(sim / f"{i:06d}", k, [{"roughness": 0.5, "metallic": 0.0},
                                                                 {"roughness": 0.05, "metallic": 0.9}])
        if i < 2:
            raw = truth + rng.normal(0, 0.001, truth.shape)
            raw[rng.random(truth.shape) < 0.05] = 0
            raw[30:40, 30:35] = 0  # half the shiny object missing
            write_depth_png(folder / "raw_depth.png", raw)
    printed, result = _run_benchmark_on_fake(sim, tmp_path, capsys)
    assert "| statistic | sim fake |" in printed and "1 of 3 samples have no raw_depth.png" in printed
    assert "cleargrasp_d435 (real, transparent glass): skipped" in printed
    agg = result["aggregate"]
    assert agg["frames"] == 2
    assert agg["errors"]["shiny"]["count_truth"] == 200  # object 2 only, in 2 frames
    assert agg["errors"]["shiny"]["pct_missing"] == pytest.approx(50.0, abs=5.0)


def test_benchmark_transparent_and_matte_rows(tmp_path, capsys):
    """Transparent pixels from material_class.png, or from scene.json in a dataset made before the
    file existed; matte objects eroded by 3 px. Object 1 matte, object 2 glass: half of it
    missing, 30 % seen through (+50 mm), 20 % on the glass."""
    sim = tmp_path / "sim"
    k = Intrinsics(64, 48, 60.0, 60.0, 31.5, 23.5)
    materials = [{"roughness": 0.8, "metallic": 0.0},
                 {"roughness": 0.05, "metallic": 0.0, "transmission": 0.95, "ior": 1.5}]
    for i in range(2):
        folder, truth, mask = _fake_sample(sim / f"{i:06d}", k, materials)
        raw = truth.copy()
        raw[30:35, 30:40] = 0
        raw[35:38, 30:40] += 0.05
        write_depth_png(folder / "raw_depth.png", raw)
        if i == 0:
            classes = np.select([mask == 1, mask == 2], [1, 3], 0).astype(np.uint8)  # diffuse, transparent
            cv2.imwrite(str(folder / "material_class.png"), classes)
    printed, result = _run_benchmark_on_fake(sim, tmp_path, capsys)
    assert "| transparent: valid % | 50.0 |" in printed and "| transparent: % of wrong too far | 100 |" in printed
    assert "| matte objects: valid % | 100.0 |" in printed
    frames = result["frames"]
    for f in frames:  # the same with and without material_class.png
        glass, matte = f["regions"]["transparent"], f["regions"]["matte"]
        assert glass["count_truth"] == 100 and glass["valid_fraction"] == pytest.approx(0.5)
        assert glass["pct_wrong"] == pytest.approx(60.0) and glass["median_abs_mm"] == pytest.approx(50.0, abs=1.0)
        assert matte["count_truth"] == 16 and matte["median_abs_mm"] < 0.6  # 10x10 eroded by 3 px: 4x4


@pytest.mark.skipif(not (REALDATA / "cleargrasp_d435").is_dir(), reason="../shared/realdata is absent")
def test_real_cleargrasp_frames_match_the_readme():
    """README: raw 51-86 % valid overall, 23-71 % inside the masks; median |raw - truth| 11-49 mm
    inside the masks, 1-2 mm outside (over pixels where both have depth)."""
    bench = _load_benchmark()
    frames, _ = bench.load_cleargrasp(REALDATA / "cleargrasp_d435", quick=False)
    assert len(frames) == 4
    for f in frames:
        raw, truth, mask = f["raw"], f["truth"], f["objects"]
        assert raw.shape == truth.shape == mask.shape == (720, 1280)
        assert 0.505 <= valid_fraction(raw) <= 0.865
        assert 0.225 <= valid_fraction(raw, mask) <= 0.715
        inside, outside = error_stats(raw, truth, mask), error_stats(raw, truth, ~mask)
        assert 11.0 <= inside["median_abs_mm"] <= 49.5
        assert 0.95 <= outside["median_abs_mm"] <= 2.0
        assert inside["pct_wrong_too_far"] > 90  # seen through the glass: the table behind it
