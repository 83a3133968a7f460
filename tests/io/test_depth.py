from pathlib import Path

import cv2
import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.io import read_depth, write_depth, write_depth_exr, write_depth_npy, write_depth_png, write_exr

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"


@pytest.fixture
def depth():
    rng = np.random.default_rng(2)
    d = rng.uniform(0.2, 3.0, (12, 16)).astype(np.float32)
    d[0, :4] = 0.0  # no depth
    return d


def test_png_round_trip_within_half_a_millimetre(tmp_path, depth):
    write_depth_png(tmp_path / "d.png", depth)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.ndim == 2
    np.testing.assert_array_equal(raw, np.round(depth.astype(np.float64) * 1000).astype(np.uint16))
    back = read_depth(tmp_path / "d.png")
    assert back.dtype == np.float32 and back.shape == depth.shape
    assert np.abs(back - depth).max() <= 0.0005 + 1e-7
    assert (back[0, :4] == 0).all()


def test_png_depth_scale_is_used_both_ways(tmp_path):
    d = np.array([[0.0, 0.1, 6.5535]], np.float32)
    write_depth_png(tmp_path / "d.png", d, depth_scale=0.0001)
    assert cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED).tolist() == [[0, 1000, 65535]]
    np.testing.assert_allclose(read_depth(tmp_path / "d.png", depth_scale=0.0001), d, atol=1e-7)
    with pytest.raises(ValueError, match="6.5535 m"):
        write_depth_png(tmp_path / "far.png", np.array([[7.0]]), depth_scale=0.0001)
    assert not (tmp_path / "far.png").exists()


def test_exr_and_npy_round_trips_are_exact(tmp_path, depth):
    write_depth_exr(tmp_path / "d.exr", depth)
    np.testing.assert_array_equal(read_depth(tmp_path / "d.exr"), depth)
    write_depth_npy(tmp_path / "d.npy", depth)
    np.testing.assert_array_equal(read_depth(tmp_path / "d.npy"), depth)
    for suffix in (".png", ".exr", ".npy"):
        write_depth(tmp_path / f"w{suffix}", depth)
        tolerance = 0.0005 + 1e-7 if suffix == ".png" else 0.0
        assert np.abs(read_depth(tmp_path / f"w{suffix}") - depth).max() <= tolerance
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_integer_npy_is_units_times_scale(tmp_path):
    np.save(tmp_path / "u.npy", np.array([[0, 1500]], np.uint16))
    np.testing.assert_array_equal(read_depth(tmp_path / "u.npy"), np.array([[0.0, 1.5]], np.float32))
    np.testing.assert_allclose(read_depth(tmp_path / "u.npy", depth_scale=0.00025), [[0.0, 0.375]])


def test_exr_channel_choice(tmp_path):
    z = np.full((2, 3), 1.25, np.float32)
    write_exr(tmp_path / "z.exr", {"Z": z, "R": z * 0})
    np.testing.assert_array_equal(read_depth(tmp_path / "z.exr"), z)
    write_exr(tmp_path / "layer.exr", {"ViewLayer.Depth.Z": z})
    np.testing.assert_array_equal(read_depth(tmp_path / "layer.exr"), z)
    write_exr(tmp_path / "rgb.exr", {"R": z, "G": z, "B": z})  # ClearGrasp: three identical channels
    np.testing.assert_array_equal(read_depth(tmp_path / "rgb.exr"), z)
    write_exr(tmp_path / "v.exr", {"V": z})
    np.testing.assert_array_equal(read_depth(tmp_path / "v.exr"), z)
    write_exr(tmp_path / "picture.exr", {"R": z, "G": z * 2, "B": z})
    with pytest.raises(InputError, match="picture.exr.*channel Z"):
        read_depth(tmp_path / "picture.exr")


@pytest.mark.parametrize(
    "name, make, message",
    [
        ("eight.png", lambda p: cv2.imwrite(str(p), np.zeros((4, 4), np.uint8)), "16-bit.*depth-scale"),
        ("rgb16.png", lambda p: cv2.imwrite(str(p), np.zeros((4, 4, 3), np.uint16)), "single-channel"),
        ("nan.npy", lambda p: np.save(p, np.array([[1.0, np.nan]], np.float32)), "NaN.*replace them with 0"),
        ("inf.exr", lambda p: write_exr(p, {"Z": np.array([[np.inf, 1.0]])}), "NaN/inf"),
        ("neg.npy", lambda p: np.save(p, np.array([[-0.5, 1.0]])), "negative"),
        ("cube.npy", lambda p: np.save(p, np.zeros((2, 3, 4), np.float32)), r"shape \(2, 3, 4\).*2-D"),
        ("text.npy", lambda p: p.write_text("hello"), "not a readable .npy"),
        ("bools.npy", lambda p: np.save(p, np.ones((2, 2), bool)), "type bool"),
        ("depth.tiff", lambda p: p.write_bytes(b"II*"), "unknown depth file type '.tiff'"),
        ("missing.png", lambda p: None, "not found"),
    ],
)
def test_bad_depth_raises_one_line_input_error_naming_the_file(tmp_path, name, make, message):
    path = tmp_path / name
    make(path)
    with pytest.raises(InputError, match=message) as err:
        read_depth(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_writers_refuse_nan_and_negative(tmp_path):
    for bad in (np.array([[np.nan]]), np.array([[-1.0]]), np.zeros((2, 2, 2))):
        for suffix in (".png", ".exr", ".npy"):
            with pytest.raises(ValueError):
                write_depth(tmp_path / f"bad{suffix}", bad)
    with pytest.raises(ValueError, match="unknown"):
        write_depth(tmp_path / "d.jpg", np.zeros((2, 2)))
    assert list(tmp_path.iterdir()) == []


def test_reads_cleargrasp_raw_depth():
    path = REALDATA / "cleargrasp_d435" / "000000080-transparent-depth-img.exr"
    if not path.exists():
        pytest.skip("shared real data not present")
    depth = read_depth(path)
    assert depth.shape == (720, 1280) and depth.dtype == np.float32
    assert 0.5 < (depth > 0).mean() < 0.9  # README: 51-86 % valid
    assert 0.3 < float(np.median(depth[depth > 0])) < 0.96
