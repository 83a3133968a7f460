import numpy as np
import OpenEXR
import pytest

from specdepth.errors import InputError
from specdepth.io import read_exr, write_exr


def test_round_trip_is_exact_float32_zip(tmp_path):
    rng = np.random.default_rng(0)
    channels = {"Z": rng.random((5, 7), dtype=np.float32) * 3, "R": rng.standard_normal((5, 7)).astype(np.float32)}
    path = tmp_path / "a.exr"
    write_exr(path, channels)
    back = read_exr(path)
    assert sorted(back) == ["R", "Z"]
    for name in channels:
        assert back[name].dtype == np.float32
        np.testing.assert_array_equal(back[name], channels[name])
    with OpenEXR.File(str(path), header_only=True) as f:
        assert f.header()["compression"] == OpenEXR.ZIP_COMPRESSION
    assert [p.name for p in tmp_path.iterdir()] == ["a.exr"]


def test_half_channels_are_read_as_float32(tmp_path):
    path = tmp_path / "half.exr"
    values = np.array([[0.5, 1.25], [0.0, 2.0]], dtype=np.float16)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"Y": values}) as f:
        f.write(str(path))
    back = read_exr(path)["Y"]
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, values.astype(np.float32))


def test_bad_files_raise_input_error_naming_the_file(tmp_path):
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"not an exr at all")
    with pytest.raises(InputError, match="junk.exr") as err:
        read_exr(junk)
    assert "\n" not in str(err.value)
    with pytest.raises(InputError, match="missing.exr.*not found"):
        read_exr(tmp_path / "missing.exr")


def test_write_rejects_mismatched_channels(tmp_path):
    with pytest.raises(ValueError):
        write_exr(tmp_path / "a.exr", {"R": np.zeros((2, 2)), "G": np.zeros((3, 2))})
    with pytest.raises(ValueError):
        write_exr(tmp_path / "a.exr", {})
    assert list(tmp_path.iterdir()) == []
