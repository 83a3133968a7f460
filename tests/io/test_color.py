import cv2
import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.io import read_color, write_color


@pytest.fixture
def rgb():
    rng = np.random.default_rng(1)
    return rng.integers(0, 256, (6, 9, 3), dtype=np.uint8)


def test_png_round_trip_is_exact_and_rgb_ordered(tmp_path, rgb):
    write_color(tmp_path / "c.png", rgb)
    back = read_color(tmp_path / "c.png")
    assert back.dtype == np.uint8 and back.shape == (6, 9, 3)
    np.testing.assert_array_equal(back, rgb)
    # on disk OpenCV sees BGR: the red channel we wrote is its last channel
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "c.png"))[..., 2], rgb[..., 0])


def test_jpeg_round_trip_is_close(tmp_path):
    smooth = np.zeros((32, 32, 3), np.uint8)
    smooth[..., 0], smooth[..., 1], smooth[..., 2] = 200, 100, 30
    write_color(tmp_path / "c.jpg", smooth)
    back = read_color(tmp_path / "c.jpg")
    assert np.abs(back.astype(int) - smooth).max() <= 3


def test_grey_rgba_and_16_bit_are_converted(tmp_path):
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    cv2.imwrite(str(tmp_path / "g.png"), grey)
    np.testing.assert_array_equal(read_color(tmp_path / "g.png"), np.repeat(grey[..., None], 3, axis=2))

    bgra = np.zeros((2, 2, 4), np.uint8)
    bgra[..., 0], bgra[..., 1], bgra[..., 2], bgra[..., 3] = 10, 20, 30, 128  # B, G, R, alpha
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    assert read_color(tmp_path / "a.png")[0, 0].tolist() == [30, 20, 10]

    bgr16 = np.zeros((2, 2, 3), np.uint16)
    bgr16[..., 0], bgr16[..., 1], bgr16[..., 2] = 65535, 257 * 128, 0
    cv2.imwrite(str(tmp_path / "w.png"), bgr16)
    back = read_color(tmp_path / "w.png")
    assert back.dtype == np.uint8 and back[0, 0].tolist() == [0, 128, 255]


def test_bad_inputs_raise_input_error_naming_the_file(tmp_path, rgb):
    (tmp_path / "broken.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(InputError, match="broken.png"):
        read_color(tmp_path / "broken.png")
    with pytest.raises(InputError, match="nothere.jpg"):
        read_color(tmp_path / "nothere.jpg")
    with pytest.raises(ValueError):
        write_color(tmp_path / "x.png", rgb.astype(np.float32))
