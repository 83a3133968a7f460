import cv2
import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.io import (
    read_normals,
    write_exr,
    write_normals_exr,
    write_normals_npy,
    write_normals_png,
)


@pytest.fixture
def normals():
    rng = np.random.default_rng(3)
    n = rng.standard_normal((7, 5, 3)).astype(np.float32)
    n[..., 2] = -np.abs(n[..., 2]) - 0.1  # towards the camera: negative z
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n[0, 0] = 0.0  # no normal
    return n


def test_exr_and_npy_round_trips_are_exact(tmp_path, normals):
    write_normals_exr(tmp_path / "n.exr", normals)
    np.testing.assert_array_equal(read_normals(tmp_path / "n.exr", shape=(7, 5)), normals)
    write_normals_npy(tmp_path / "n.npy", normals)
    np.testing.assert_array_equal(read_normals(tmp_path / "n.npy"), normals)


def test_exr_xyz_and_layered_channel_names(tmp_path, normals):
    write_exr(tmp_path / "xyz.exr", {"X": normals[..., 0], "Y": normals[..., 1], "Z": normals[..., 2]})
    np.testing.assert_array_equal(read_normals(tmp_path / "xyz.exr"), normals)
    layered = {f"ViewLayer.Normal.{c}": normals[..., i] for i, c in enumerate("XYZ")}
    write_exr(tmp_path / "layer.exr", layered)
    np.testing.assert_array_equal(read_normals(tmp_path / "layer.exr"), normals)


def test_png_is_for_viewing_and_decodes_within_a_degree(tmp_path, normals):
    write_normals_png(tmp_path / "n.png", normals)
    bgr = cv2.imread(str(tmp_path / "n.png"))
    assert bgr[0, 0].tolist() == [0, 0, 0]  # zero vector -> black
    np.testing.assert_array_equal(bgr[..., ::-1][1:], np.round((normals[1:] + 1) * 127.5).astype(np.uint8))
    back = read_normals(tmp_path / "n.png")
    assert (back[0, 0] == 0).all()
    valid = normals.any(axis=2)
    cos = np.sum(back * normals, axis=2)[valid]
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0
    np.testing.assert_allclose(np.linalg.norm(back[valid], axis=1), 1.0, atol=1e-6)


@pytest.mark.parametrize(
    "name, array, message",
    [
        ("flat.npy", np.zeros((7, 5), np.float32), r"expected \(H, W, 3\)"),
        ("four.npy", np.zeros((7, 5, 4), np.float32), r"expected \(H, W, 3\)"),
        ("small.npy", np.zeros((6, 5, 3), np.float32), r"expected \(H, W, 3\) = \(7, 5, 3\)"),
        ("nan.npy", np.full((7, 5, 3), np.nan, np.float32), "NaN"),
        ("long.npy", np.full((7, 5, 3), 1.0, np.float32), "not unit length; normalise them"),
        ("ints.npy", np.zeros((7, 5, 3), np.int32), "type int32"),
    ],
)
def test_bad_normals_raise_input_error_naming_the_file(tmp_path, name, array, message):
    path = tmp_path / name
    np.save(path, array)
    with pytest.raises(InputError, match=message) as err:
        read_normals(path, shape=(7, 5))
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_unit_tolerance_is_five_percent(tmp_path, normals):
    np.save(tmp_path / "ok.npy", normals * 1.04)
    read_normals(tmp_path / "ok.npy")
    np.save(tmp_path / "off.npy", normals * 1.06)
    with pytest.raises(InputError, match="off.npy"):
        read_normals(tmp_path / "off.npy")


def test_other_bad_files(tmp_path):
    write_exr(tmp_path / "depth.exr", {"Z": np.ones((2, 2))})
    with pytest.raises(InputError, match="depth.exr.*R, G, B or X, Y, Z"):
        read_normals(tmp_path / "depth.exr")
    cv2.imwrite(str(tmp_path / "grey.png"), np.zeros((2, 2), np.uint8))
    with pytest.raises(InputError, match="grey.png"):
        read_normals(tmp_path / "grey.png")
    with pytest.raises(InputError, match=r"n.txt.*unknown normals file type"):
        read_normals(tmp_path / "n.txt")
    with pytest.raises(ValueError):
        write_normals_exr(tmp_path / "bad.exr", np.zeros((2, 2)))
