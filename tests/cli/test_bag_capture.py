"""RealSense input end to end: ``complete --bag``, ``capture`` (a recording played through the
camera pipeline) and ``complete --frames`` batch mode, with the shipped networks predicting the
normals and boundaries; plus their bad inputs (one error line, exit 2, nothing written)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from specdepth.io.intrinsics import save_intrinsics
from specdepth.cli.main import main
from specdepth.io import read_color, read_depth, write_color
from specdepth.pipeline import DEFAULT_WEIGHTS
from specdepth.pipeline.outputs import OUTPUT_FILES
from specdepth.scene.analytic import make_tabletop_scene

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
D435_BAG = REALDATA / "librealsense_d435_bag" / "single_depth_color_640x480.bag"
WIDTH, HEIGHT, SEED, FRAMES = 192, 112, 4, 10


def error_lines(err: str) -> list[str]:
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("specdepth: error:")]


@pytest.fixture(scope="module")
def scene():
    return make_tabletop_scene(WIDTH, HEIGHT, SEED)


@pytest.fixture(scope="module")
def bag(tmp_path_factory, scene, record_realsense) -> Path:
    """FRAMES frames of the analytic scene at 30 fps (raw depth in 0.1 mm units, as a D405 stores
    it: the scale must come from the file), colour rgb8, identity extrinsics."""
    k = scene.intrinsics
    units = np.round(scene.raw_depth / 0.0001).astype(np.uint16)
    depth = [(1000.0 * i / 30, units) for i in range(FRAMES)]
    color = [(1000.0 * i / 30, scene.color) for i in range(FRAMES)]
    return record_realsense(tmp_path_factory.mktemp("bag") / "scene.bag", depth, color, depth_scale=0.0001,
                            camera=(k.width, k.height, k.fx, k.fy, k.cx, k.cy))


def read_report(path: Path) -> dict:
    return json.loads(path.read_text())


def test_bag_frame_is_corrected_with_predicted_guidance(tmp_path, bag, scene):
    """The .bag path gives the same result as the same frame from files; the networks run."""
    out = tmp_path / "out"
    assert main(["complete", "--bag", str(bag), "--frame", "1", "-o", str(out)]) == 0
    assert set(OUTPUT_FILES) <= {p.name for p in out.iterdir()}
    report = read_report(out / "report.json")
    assert report["inputs"]["frame"] == 1
    assert report["depth_scale_m_per_unit"] == 0.0001  # from the file, not the PNG default
    assert report["intrinsics"]["fx"] == pytest.approx(scene.intrinsics.fx, rel=1e-6)
    assert report["networks"]["name"] == DEFAULT_WEIGHTS.stem
    assert set(report["timings"]) >= {"networks", "removal", "optimisation", "total"}
    assert report["timings"]["total"] >= report["timings"]["optimisation"] > 0
    completed = read_depth(out / "depth_completed.npy")
    assert report["coverage"]["completed"] == 1.0 > report["coverage"]["raw"]
    assert np.isfinite(completed).all() and completed.min() > 0.1
    assert read_color(out / "normals.png").shape == (HEIGHT, WIDTH, 3)

    # The same frame as read_bag gives it (rs.align resamples the depth), from files.
    from specdepth.io.realsense import read_bag

    with read_bag(bag, frames=[1]) as frames:
        frame = next(iter(frames))
    files = tmp_path / "files"
    files.mkdir()
    write_color(files / "color.png", frame.color)
    np.save(files / "depth.npy", frame.depth)
    save_intrinsics(frame.intrinsics, files / "intrinsics.json")
    out_files = tmp_path / "out_files"
    assert main(["complete", "--color", str(files / "color.png"), "--depth", str(files / "depth.npy"),
                 "--intrinsics", str(files / "intrinsics.json"), "-o", str(out_files)]) == 0
    np.testing.assert_allclose(read_depth(out_files / "depth_completed.npy"), completed, atol=1e-5)


def test_bag_all_frames_and_warmup(tmp_path, bag):
    out = tmp_path / "all"
    assert main(["complete", "--bag", str(bag), "--all", "--warmup-frames", "8", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["frame_000008", "frame_000009"]
    summary = read_report(out / "summary.json")
    assert summary["frames"] == [8, 9]
    a = read_depth(out / "frame_000008" / "depth_completed.npy")
    b = read_depth(out / "frame_000009" / "depth_completed.npy")
    np.testing.assert_array_equal(a, b)  # same input frame, deterministic pipeline


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory, scene, record_realsense) -> Path:
    """60 frames (2 s at 30 fps) for the camera pipeline: its playback runs in real time and drops
    frames a slow consumer misses (on a loaded machine only 1 of 10 frames arrived), as a live
    camera would; a longer recording leaves room for the two the test asks for."""
    k = scene.intrinsics
    units = np.round(scene.raw_depth / 0.001).astype(np.uint16)
    depth = [(1000.0 * i / 30, units) for i in range(60)]
    color = [(1000.0 * i / 30, scene.color) for i in range(60)]
    return record_realsense(tmp_path_factory.mktemp("long") / "long.bag", depth, color, depth_scale=0.001,
                            camera=(k.width, k.height, k.fx, k.fy, k.cx, k.cy))


def test_capture_through_the_camera_pipeline_then_batch(tmp_path, long_bag, capfd):
    frames = tmp_path / "captured"
    assert main(["capture", "--from-bag", str(long_bag), "--count", "2", "--warmup-frames", "0",
                 "-o", str(frames)]) == 0
    captured = read_report(frames / "capture.json")
    assert len(captured["frames"]) == 2
    first = frames / captured["frames"][0]["folder"]
    assert {p.name for p in first.iterdir()} == {"color.png", "depth_raw.png", "intrinsics.json"}

    out = tmp_path / "batch"
    assert main(["complete", "--data", str(frames), "-o", str(out)]) == 0
    summary = read_report(out / "summary.json")
    assert summary["frames"] == [f["folder"] for f in captured["frames"]]
    assert summary["mean_coverage"]["completed"] > summary["mean_coverage"]["raw"]
    report = out / summary["frames"][0] / "report.json"
    written = report.stat().st_mtime_ns
    capfd.readouterr()
    assert main(["complete", "--data", str(frames), "-o", str(out)]) == 0  # a rerun skips finished frames
    assert "2 already done" in " ".join(capfd.readouterr().err.split())  # rich wraps lines
    assert report.stat().st_mtime_ns == written


def test_real_d435_bag(tmp_path):
    if not D435_BAG.exists():
        pytest.skip("shared real data not present (a user's clone has no ../shared)")
    pytest.importorskip("pyrealsense2")
    out = tmp_path / "real"
    assert main(["complete", "--bag", str(D435_BAG), "-o", str(out)]) == 0
    report = read_report(out / "report.json")
    assert report["size"] == {"width": 640, "height": 480}
    assert report["coverage"]["completed"] == 1.0
    completed = read_depth(out / "depth_completed.npy")
    assert 0.3 < float(np.median(completed)) < 3.0  # an office wall 0.6-1.9 m away


@pytest.mark.parametrize("argv_tail, names", [
    (["--frame", "12"], "frames [12]"),
    (["--frame", "0", "--all"], "not both"),
    (["--warmup-frames", "-1"], "--warmup-frames"),
])
def test_bad_bag_selection(tmp_path, bag, capfd, argv_tail, names):
    out = tmp_path / "bad"
    rc = main(["complete", "--bag", str(bag), *argv_tail, "-o", str(out)])
    lines = error_lines(capfd.readouterr().err)
    assert rc == 2 and len(lines) == 1 and names in lines[0]
    assert not out.exists() or not any(out.rglob("*.png"))


def test_bag_without_colour_and_not_a_bag(tmp_path, record_realsense, capfd):
    depth_only = record_realsense(tmp_path / "depth_only.bag", [(0.0, np.full((6, 8), 900, np.uint16))])
    for path, says in ((depth_only, "colour"), (tmp_path / "missing.bag", "not found")):
        rc = main(["complete", "--bag", str(path), "-o", str(tmp_path / "o")])
        lines = error_lines(capfd.readouterr().err)
        assert rc == 2 and len(lines) == 1 and str(path) in lines[0] and says in lines[0]
    notbag = tmp_path / "notes.bag"
    notbag.write_text("not a recording")
    rc = main(["complete", "--bag", str(notbag), "-o", str(tmp_path / "o")])
    lines = error_lines(capfd.readouterr().err)
    assert rc == 2 and len(lines) == 1 and str(notbag) in lines[0]
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_mixed_inputs_and_missing_frames_folder(tmp_path, bag, capfd):
    for argv, says in ((["--bag", str(bag), "--data", str(tmp_path)], "give one input"),
                       (["--data", str(tmp_path / "none")], "not a folder"),
                       (["--data", str(tmp_path)], "no frame folders"),
                       (["--color", "c.png", "--depth", "d.png"], "--intrinsics")):
        rc = main(["complete", *argv, "-o", str(tmp_path / "o")])
        lines = error_lines(capfd.readouterr().err)
        assert rc == 2 and len(lines) == 1 and says in lines[0], lines


def test_weights_with_a_wrong_hash_are_refused(tmp_path, bag, capfd):
    import shutil

    weights = tmp_path / DEFAULT_WEIGHTS.name
    shutil.copy(DEFAULT_WEIGHTS, weights)
    shutil.copy(DEFAULT_WEIGHTS.with_suffix(".json"), weights.with_suffix(".json"))
    with open(weights, "r+b") as f:  # one flipped byte near the end: a damaged download
        f.seek(-10, 2)
        byte = f.read(1)
        f.seek(-10, 2)
        f.write(bytes([byte[0] ^ 0xFF]))
    out = tmp_path / "o"
    rc = main(["complete", "--bag", str(bag), "--weights", str(weights), "-o", str(out)])
    lines = error_lines(capfd.readouterr().err)
    assert rc == 2 and len(lines) == 1 and weights.name in lines[0] and "SHA-256" in lines[0].replace("sha256", "SHA-256")
    assert not out.exists() or not any(out.iterdir())
