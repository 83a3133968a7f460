"""The sample folder (Blender-free): what write_sample writes, read_sample reads back."""

import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.truth import class_map
from specdepth.scene.sample import (FILES, GROUND_TRUTH, REQUIRED_FILES, boundary_mask, missing_files, read_sample,
                                    write_sample)

H, W = 12, 16


def _sample() -> dict:
    rng = np.random.default_rng(0)
    depth = np.full((H, W), 0.8, np.float32)
    depth[:2] = 0.0  # background
    ids = np.zeros((H, W), np.uint8)
    ids[4:8, 5:10] = 1
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1.0
    scene = {"objects": [{"pass_index": 1, "material": {"finish": "rough", "roughness": 0.8, "metallic": 0.0}}]}
    return {"color": rng.integers(0, 256, (H, W, 3), dtype=np.uint8), "depth": depth, "normals": normals,
            "mask": ids, "boundary": ids > 0, "camera": {"intrinsics": {"width": W, "height": H}}, "scene": scene,
            "raw_depth": np.where(rng.random((H, W)) < 0.2, 0.0, 0.801).astype(np.float32)}


def test_round_trip_and_derived_parts(tmp_path):
    s = _sample()
    write_sample(tmp_path, s)
    assert missing_files(tmp_path, GROUND_TRUTH) == [FILES["material_class"], FILES["depth_behind"]]
    assert missing_files(tmp_path, ("color", "raw_depth")) == []
    got = read_sample(tmp_path)
    assert tuple(got) == GROUND_TRUTH
    np.testing.assert_array_equal(got["color"], s["color"])
    np.testing.assert_array_equal(got["depth"], s["depth"])
    np.testing.assert_array_equal(got["normals"], s["normals"])
    np.testing.assert_array_equal(got["mask"], s["mask"])
    assert got["boundary"].dtype == np.uint8 and set(np.unique(got["boundary"])) == {0, 255}
    np.testing.assert_array_equal(boundary_mask(got["boundary"]), s["boundary"])
    assert got["camera"] == s["camera"] and got["scene"] == s["scene"]
    # derived for samples without the files: classes from mask + scene, depth behind = depth
    np.testing.assert_array_equal(got["material_class"], class_map(s["mask"], s["scene"]))
    np.testing.assert_array_equal(got["depth_behind"], s["depth"])
    raw = read_sample(tmp_path, ("raw_depth",))["raw_depth"]
    np.testing.assert_allclose(raw, s["raw_depth"], atol=5e-4)  # uint16 millimetres


def test_what_is_read_writes_the_same_files(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    write_sample(a, _sample())
    write_sample(b, read_sample(a, [p for p in FILES if FILES[p] in REQUIRED_FILES]))
    for name in REQUIRED_FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_refusals(tmp_path):
    s = _sample()
    write_sample(tmp_path, {k: s[k] for k in ("color", "mask")})
    with pytest.raises(InputError, match="depth.exr"):
        read_sample(tmp_path, ("color", "depth"))
    write_sample(tmp_path, {"mask": np.zeros((H + 1, W), np.uint8)})
    with pytest.raises(InputError, match=r"mask.png: size 16x13 differs from color.png \(16x12\)"):
        read_sample(tmp_path, ("color", "mask"))
    with pytest.raises(ValueError, match="unknown sample parts"):
        read_sample(tmp_path, ("colour",))
    with pytest.raises(ValueError, match="unknown sample parts"):
        write_sample(tmp_path, {"colour": s["color"]})
