import cv2
import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.io import read_boundaries, write_boundaries_png, write_exr


@pytest.fixture
def prob():
    rng = np.random.default_rng(4)
    p = rng.random((9, 11)).astype(np.float32)
    p[0, 0], p[0, 1] = 0.0, 1.0
    return p


def test_png_round_trip_within_one_step(tmp_path, prob):
    write_boundaries_png(tmp_path / "b.png", prob)
    raw = cv2.imread(str(tmp_path / "b.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint8 and raw.ndim == 2 and raw[0, 0] == 0 and raw[0, 1] == 255
    back = read_boundaries(tmp_path / "b.png", shape=(9, 11))
    assert back.dtype == np.float32
    assert np.abs(back - prob).max() <= 1 / 255


def test_sixteen_bit_grey_three_channel_npy_and_exr(tmp_path, prob):
    cv2.imwrite(str(tmp_path / "b16.png"), np.array([[0, 65535, 32768]], np.uint16))
    np.testing.assert_allclose(read_boundaries(tmp_path / "b16.png"), [[0.0, 1.0, 32768 / 65535]], rtol=1e-6)
    grey = np.array([[0, 51, 255]], np.uint8)
    cv2.imwrite(str(tmp_path / "rgb.png"), np.repeat(grey[..., None], 3, axis=2))
    np.testing.assert_allclose(read_boundaries(tmp_path / "rgb.png"), [[0.0, 0.2, 1.0]], rtol=1e-6)
    np.save(tmp_path / "mask.npy", np.array([[True, False]]))
    np.testing.assert_array_equal(read_boundaries(tmp_path / "mask.npy"), [[1.0, 0.0]])
    np.save(tmp_path / "p.npy", prob)
    np.testing.assert_array_equal(read_boundaries(tmp_path / "p.npy"), prob)
    write_exr(tmp_path / "p.exr", {"Y": prob})
    np.testing.assert_array_equal(read_boundaries(tmp_path / "p.exr"), prob)


@pytest.mark.parametrize(
    "name, make, message",
    [
        ("colour.png", lambda p: cv2.imwrite(str(p), np.dstack([np.zeros((9, 11), np.uint8), np.ones((9, 11), np.uint8)] * 2)[..., :3]), "single-channel"),
        ("range.npy", lambda p: np.save(p, np.full((9, 11), 255.0)), r"span 255\.\.255.*\[0, 1\]"),
        ("neg.npy", lambda p: np.save(p, np.full((9, 11), -0.1)), r"\[0, 1\]"),
        ("nan.npy", lambda p: np.save(p, np.full((9, 11), np.nan)), "NaN"),
        ("cube.npy", lambda p: np.save(p, np.zeros((9, 11, 2))), "2-D"),
        ("other.npy", lambda p: np.save(p, np.zeros((8, 11))), r"expected \(H, W\) = \(9, 11\)"),
        ("b.jpg", lambda p: p.write_bytes(b"x"), "unknown boundary file type"),
    ],
)
def test_bad_boundaries_raise_input_error_naming_the_file(tmp_path, name, make, message):
    path = tmp_path / name
    make(path)
    with pytest.raises(InputError, match=message) as err:
        read_boundaries(path, shape=(9, 11))
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_writer_refuses_out_of_range(tmp_path):
    with pytest.raises(ValueError):
        write_boundaries_png(tmp_path / "b.png", np.array([[1.5]]))
    assert list(tmp_path.iterdir()) == []
