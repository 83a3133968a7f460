import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.io import read_point_cloud_ply, write_point_cloud_ply


def test_round_trip_with_colours_is_exact_and_layout_is_standard(tmp_path):
    rng = np.random.default_rng(5)
    points = rng.standard_normal((100, 3)).astype(np.float32)
    colors = rng.integers(0, 256, (100, 3), dtype=np.uint8)
    path = tmp_path / "cloud.ply"
    write_point_cloud_ply(path, points, colors)
    data = path.read_bytes()
    header, body = data.split(b"end_header\n", 1)
    assert header.startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert b"element vertex 100\nproperty float x\nproperty float y\nproperty float z\n" in header
    assert b"property uchar red\nproperty uchar green\nproperty uchar blue\n" in header
    assert len(body) == 100 * 15  # 3 float32 + 3 uint8 per vertex, packed
    back_points, back_colors = read_point_cloud_ply(path)
    np.testing.assert_array_equal(back_points, points)
    np.testing.assert_array_equal(back_colors, colors)


def test_round_trip_without_colours_and_empty_cloud(tmp_path):
    points = np.array([[0.1, -0.2, 1.5]], np.float32)
    write_point_cloud_ply(tmp_path / "p.ply", points)
    back, colors = read_point_cloud_ply(tmp_path / "p.ply")
    np.testing.assert_array_equal(back, points)
    assert colors is None
    write_point_cloud_ply(tmp_path / "empty.ply", np.zeros((0, 3)))
    back, _ = read_point_cloud_ply(tmp_path / "empty.ply")
    assert back.shape == (0, 3)


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError):
        write_point_cloud_ply(tmp_path / "a.ply", np.zeros((4, 2)))
    with pytest.raises(ValueError):
        write_point_cloud_ply(tmp_path / "a.ply", np.full((1, 3), np.nan))
    with pytest.raises(ValueError):
        write_point_cloud_ply(tmp_path / "a.ply", np.zeros((2, 3)), np.zeros((2, 3), np.float32))
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "ascii.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n")
    with pytest.raises(InputError, match="ascii.ply"):
        read_point_cloud_ply(tmp_path / "ascii.ply")
    (tmp_path / "junk.ply").write_bytes(b"hello")
    with pytest.raises(InputError, match="junk.ply"):
        read_point_cloud_ply(tmp_path / "junk.ply")
    write_point_cloud_ply(tmp_path / "cut.ply", np.zeros((10, 3)))
    (tmp_path / "cut.ply").write_bytes((tmp_path / "cut.ply").read_bytes()[:-5])
    with pytest.raises(InputError, match="cut.ply.*truncated"):
        read_point_cloud_ply(tmp_path / "cut.ply")
