import json
import sys
from pathlib import Path

import numpy as np
import pytest

from specdepth.io.intrinsics import intrinsics_from_dict
from specdepth.errors import InputError
from specdepth.io import bag_info, frames_from_pipeline, read_bag
from specdepth.io.realsense import pixels_to_rgb

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
D435_BAG = REALDATA / "librealsense_d435_bag" / "single_depth_color_640x480.bag"


def _rs():
    try:
        import pyrealsense2 as rs
    except (ImportError, OSError):
        pytest.skip("pyrealsense2 is not importable (install specdepth[realsense])")
    return rs


def _real_bag():
    if not D435_BAG.exists():
        pytest.skip("shared real data not present (a user's clone has no ../shared)")
    _rs()
    return D435_BAG


# --- the real D435 recording ------------------------------------------------------------------


def test_real_bag_aligned_to_colour():
    bag = _real_bag()
    frames = list(read_bag(bag))
    assert len(frames) == 1
    frame = frames[0]
    assert frame.index == 0 and frame.depth_scale == 0.001
    assert frame.color.shape == (480, 640, 3) and frame.color.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    expected = intrinsics_from_dict(json.loads((bag.parent / "intrinsics.json").read_text())["color_intrinsics"])
    assert frame.intrinsics == expected
    assert frame.intrinsics.fx == pytest.approx(613.2037, abs=1e-4)
    valid = frame.depth > 0
    # measured here: 97.8 % valid, median 1.533 m (an office wall about 1.5 m away)
    assert 0.96 < valid.mean() < 0.995
    assert 1.45 < float(np.median(frame.depth[valid])) < 1.65
    # depth is whole millimetres
    np.testing.assert_allclose(frame.depth * 1000, np.round(frame.depth * 1000), atol=1e-3)


def test_real_bag_unaligned_keeps_the_depth_camera():
    bag = _real_bag()
    frame = next(iter(read_bag(bag, align_to_color=False)))
    assert frame.intrinsics.fx == pytest.approx(390.43, abs=0.01)
    assert frame.intrinsics.cx == pytest.approx(331.388, abs=1e-3)
    valid = frame.depth > 0
    # measured here: 93.3 % valid, median 1.471 m
    assert 0.90 < valid.mean() < 0.96
    assert 1.40 < float(np.median(frame.depth[valid])) < 1.60


def test_a_pipeline_shares_the_conversion():
    rs = _rs()
    bag = _real_bag()
    pipeline, config = rs.pipeline(), rs.config()
    config.enable_device_from_file(str(bag), repeat_playback=False)
    profile = pipeline.start(config)
    try:
        frames = list(frames_from_pipeline(pipeline, profile, frames=1, source=str(bag)))
    finally:
        pipeline.stop()
    assert len(frames) == 1 and frames[0].depth_scale == 0.001
    assert frames[0].intrinsics.fx == pytest.approx(613.2037, abs=1e-4)
    assert frames[0].depth.shape == (480, 640) and 0.9 < (frames[0].depth > 0).mean() < 1.0


def test_real_bag_info():
    bag = _real_bag()
    info = bag_info(bag, count_frames=True)
    assert info["device"] == "Intel RealSense D435" and info["depth_scale"] == 0.001
    streams = {s["stream"]: s for s in info["streams"]}
    assert streams["depth"]["format"] == "z16" and streams["color"]["format"] == "rgb8"
    assert (streams["color"]["width"], streams["color"]["height"], streams["color"]["fps"]) == (640, 480, 6)
    assert streams["depth"]["intrinsics"]["fx"] == pytest.approx(390.43, abs=0.01)
    assert info["frames"] == 1 and 0 < info["duration_s"] < 1


# --- a recording written here with a software device -----------------------------------------

W, H = 8, 6


def _synthetic(n):
    """n frames at 30 fps: depth 1000 + 7k units (a hole at (1, 1) in frame 2), colour (k, 5, 200)."""
    depth = [np.full((H, W), 1000 + 7 * k, np.uint16) for k in range(n)]
    if n > 2:
        depth[2][1, 1] = 0  # a hole, for the temporal filter to fill
    colors = [np.dstack([np.full((H, W), v, np.uint8) for v in (k, 5, 200)]) for k in range(n)]
    return depth, colors


def _at_30fps(images):
    return [(1000.0 * k / 30, image) for k, image in enumerate(images)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory, record_realsense):
    depth, colors = _synthetic(6)
    path = record_realsense(tmp_path_factory.mktemp("rec") / "synthetic.bag", _at_30fps(depth), _at_30fps(colors), depth_scale=0.0001)
    return path, depth, colors


def test_synthetic_recording_reads_back_exactly(recording):
    path, depth, colors = recording
    for align in (True, False):
        frames = list(read_bag(path, align_to_color=align))
        assert [f.index for f in frames] == list(range(6))
        for frame, units, rgb in zip(frames, depth, colors):
            assert frame.depth_scale == 0.0001
            np.testing.assert_array_equal(frame.depth, (units * 0.0001).astype(np.float32))
            np.testing.assert_array_equal(frame.color, rgb)
            assert (frame.intrinsics.width, frame.intrinsics.fx, frame.intrinsics.cx) == (W, 10.0, 3.5)
        assert frames[1].timestamp_ms > frames[0].timestamp_ms


def test_frame_selection_and_warm_up(recording):
    path, depth, _ = recording
    assert [f.index for f in read_bag(path, frames=[4, 1])] == [1, 4]
    assert [f.index for f in read_bag(path, frames=2, warmup_frames=3)] == [3, 4]
    assert [f.index for f in read_bag(path, warmup_frames=4)] == [4, 5]
    assert list(read_bag(path, frames=0)) == []
    frame = next(iter(read_bag(path, frames=[3])))
    np.testing.assert_array_equal(frame.depth, (depth[3] * 0.0001).astype(np.float32))
    with pytest.raises(InputError, match=r"frames \[9\] requested but the recording has only 6"):
        list(read_bag(path, frames=[5, 9]))
    with pytest.raises(InputError, match="warm-up"):
        read_bag(path, frames=[1], warmup_frames=2)


def test_temporal_filter_builds_history_through_skipped_frames(recording):
    path, depth, _ = recording
    raw = list(read_bag(path))
    filtered = list(read_bag(path, temporal_filter=True))
    assert raw[2].depth[1, 1] == 0 and filtered[2].depth[1, 1] > 0  # the hole is filled from history
    assert not np.array_equal(filtered[3].depth, raw[3].depth)  # smoothed towards earlier frames
    # the same frame, chosen alone or after a warm-up, has the same filtered depth
    alone = next(iter(read_bag(path, frames=[3], temporal_filter=True)))
    warm = next(iter(read_bag(path, frames=1, warmup_frames=3, temporal_filter=True)))
    np.testing.assert_array_equal(alone.depth, filtered[3].depth)
    np.testing.assert_array_equal(warm.depth, filtered[3].depth)


def test_closing_early_stops_playback(recording):
    path, _, _ = recording
    with read_bag(path) as frames:
        first = next(frames)
    assert first.index == 0
    assert list(frames) == []


def test_bgr_colour_stream_is_converted(tmp_path, record_realsense):
    depth, colors = _synthetic(2)
    bgr = [np.ascontiguousarray(c[..., ::-1]) for c in colors]
    path = record_realsense(tmp_path / "bgr.bag", _at_30fps(depth), _at_30fps(bgr), color_format="bgr8")
    frames = list(read_bag(path))
    np.testing.assert_array_equal(frames[1].color, colors[1])
    assert frames[1].depth_scale == 0.001


def test_depth_at_twice_the_colour_rate_pairs_by_nearest_timestamp(tmp_path, record_realsense):
    # depth at 60 fps (t = 0, 16.7, 33.3, ...), colour at 30 fps 2 ms later than every other depth
    depth = [(1000.0 * k / 60, np.full((H, W), 500 + k, np.uint16)) for k in range(8)]
    colors = [(2.0 + 1000.0 * k / 30, np.full((H, W, 3), k, np.uint8)) for k in range(4)]
    path = record_realsense(tmp_path / "rates.bag", depth, colors, fps=(60, 30))
    frames = list(read_bag(path, align_to_color=False))
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert [round(float(f.depth[0, 0]) * 1000) for f in frames] == [500, 502, 504, 506]
    assert [int(f.color[0, 0, 0]) for f in frames] == [0, 1, 2, 3]
    np.testing.assert_allclose([f.timestamp_ms for f in frames], [0.0, 33.333, 66.667, 100.0], atol=1e-3)


def test_recording_without_colour_is_refused(tmp_path, record_realsense):
    depth, _ = _synthetic(2)
    path = record_realsense(tmp_path / "depth_only.bag", _at_30fps(depth))
    with pytest.raises(InputError, match=r"depth_only\.(bag|db3).*no colour stream"):
        read_bag(path)


def test_bad_files_raise_input_error_naming_the_file(tmp_path):
    _rs()
    with pytest.raises(InputError, match="absent.bag.*not found"):
        read_bag(tmp_path / "absent.bag")
    (tmp_path / "fake.bag").write_bytes(b"#ROSBAG V2.0\nnot really")
    with pytest.raises(InputError, match="fake.bag.*not a readable RealSense recording") as err:
        read_bag(tmp_path / "fake.bag")
    assert "\n" not in str(err.value)
    (tmp_path / "text.bag").write_text("hello")
    with pytest.raises(InputError, match="text.bag"):
        bag_info(tmp_path / "text.bag")


def test_missing_pyrealsense2_names_the_extra(tmp_path, monkeypatch):
    (tmp_path / "x.bag").write_bytes(b"")
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # makes `import pyrealsense2` fail
    with pytest.raises(InputError, match=r"x\.bag.*pip install 'specdepth\[realsense\]'.*libusb-1.0-0"):
        read_bag(tmp_path / "x.bag")


# --- colour conversion (no pyrealsense2 needed) ------------------------------------------------


def test_pixels_to_rgb_formats():
    rgb = np.arange(2 * 4 * 3, dtype=np.uint8).reshape(2, 4, 3)
    padded = np.zeros((2, 4 * 3 + 4), np.uint8)  # rows may be padded beyond width * bpp
    padded[:, :12] = rgb.reshape(2, 12)
    np.testing.assert_array_equal(pixels_to_rgb(padded, 4, "rgb8"), rgb)
    np.testing.assert_array_equal(pixels_to_rgb(rgb[..., ::-1].reshape(2, 12).copy(), 4, "bgr8"), rgb)
    rgba = np.dstack([rgb, np.full((2, 4), 9, np.uint8)])
    np.testing.assert_array_equal(pixels_to_rgb(rgba.reshape(2, 16), 4, "rgba8"), rgb)
    np.testing.assert_array_equal(pixels_to_rgb(rgba[..., [2, 1, 0, 3]].reshape(2, 16).copy(), 4, "bgra8"), rgb)
    # YUYV: Y0 U Y1 V per pixel pair. Neutral chroma (128) gives grey, in the limited-range BT.601
    # that librealsense's own unpacker uses: (298 (Y - 16) + 128) >> 8, clamped.
    yuyv = np.array([[50, 128, 200, 128, 90, 128, 10, 128]], np.uint8)
    grey = [40, 214, 86, 0]
    np.testing.assert_array_equal(pixels_to_rgb(yuyv, 4, "yuyv")[0], np.repeat(np.array(grey)[:, None], 3, axis=1))
    uyvy = np.array([[128, 50, 128, 200]], np.uint8)
    np.testing.assert_array_equal(pixels_to_rgb(uyvy, 2, "uyvy")[0], [[40] * 3, [214] * 3])
    with pytest.raises(InputError, match="mjpeg"):
        pixels_to_rgb(yuyv, 4, "mjpeg", "cam.bag")
