import copy
import json

import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.scene import (HDRI_SUFFIXES, load_description, sample_material_scene, sample_tabletop,
                             save_description, scan_asset_folder, validate_description)
from specdepth.scene.description import camera_rotation, description_to_json


@pytest.fixture(scope="module")
def scene():
    return sample_tabletop(11, 0)


def test_save_load_round_trip_is_exact(tmp_path, scene):
    for d in (scene, sample_material_scene(11, 0)):
        path = tmp_path / f"{d['mode']}.json"
        save_description(path, d)
        assert load_description(path) == d
        assert path.read_text() == description_to_json(d)
        assert list(tmp_path.glob(".*tmp*")) == []  # atomic write left nothing behind


@pytest.mark.parametrize("path, value", [
    (("format",), 2),
    (("seed",), -1),
    (("mode",), "kitchen"),
    (("camera", "up"), [0.0, 0.0]),
    (("camera", "intrinsics", "width"), 0),
    (("objects", 0, "material", "roughness"), 1.3),
    (("objects", 0, "material", "metallic"), -0.1),
    (("objects", 0, "material", "base_color"), [0.5, 2.0, 0.5]),
    (("objects", 0, "shape"), "teapot"),
    (("objects", 0, "dimensions"), [0.1, 0.1, 0.0]),
    (("objects", 0, "dynamic"), 1),
    (("table", "material", "texture", "kind"), "plaid"),
    (("environment", "kind"), "moon"),
    (("render", "samples"), 0),
])
def test_validation_rejects_out_of_range_values(scene, path, value):
    d = copy.deepcopy(scene)
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ValueError) as err:
        validate_description(d)
    assert str(path[-1]) in str(err.value)


@pytest.mark.parametrize("key", ["format", "generator_version", "seed", "index", "mode", "camera",
                                 "table", "environment", "objects", "lights", "physics", "render"])
def test_validation_rejects_missing_keys(scene, key):
    d = copy.deepcopy(scene)
    del d[key]
    with pytest.raises(ValueError, match=key):
        validate_description(d)


def test_validation_names_nested_missing_keys(scene):
    d = copy.deepcopy(scene)
    del d["objects"][0]["material"]["roughness"]
    with pytest.raises(ValueError, match=r"objects\[0\]\.material\.roughness: missing"):
        validate_description(d)


def test_load_reports_bad_files_as_input_errors(tmp_path, scene):
    with pytest.raises(InputError):
        load_description(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(scene | {"mode": "x"}))
    with pytest.raises(InputError, match="bad.json.*mode"):
        load_description(bad)


def test_camera_rotation_is_opencv(scene):
    r = camera_rotation(scene["camera"])
    assert np.allclose(r.T @ r, np.eye(3))
    forward = np.subtract(scene["camera"]["look_at"], scene["camera"]["position"])
    assert np.allclose(r[:, 2], forward / np.linalg.norm(forward))
    assert r[2, 1] < 0  # image y (down) points to world -z for a camera above the table


def test_scan_asset_folder(tmp_path):
    (tmp_path / "b.HDR").write_text("x")
    (tmp_path / "a.exr").write_text("x")
    (tmp_path / "notes.txt").write_text("x")
    assert scan_asset_folder(tmp_path, HDRI_SUFFIXES) == [str((tmp_path / n).resolve()) for n in ("a.exr", "b.HDR")]
    empty = tmp_path / "empty"
    empty.mkdir()
    for folder in (tmp_path / "missing", tmp_path / "notes.txt", empty):
        with pytest.raises(InputError) as err:
            scan_asset_folder(folder, HDRI_SUFFIXES)
        assert str(folder) in str(err.value) and "\n" not in str(err.value)


def test_scan_asset_folder_unreadable(tmp_path, monkeypatch):
    import pathlib

    def refuse(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(pathlib.Path, "iterdir", refuse)
    with pytest.raises(InputError, match="cannot read"):
        scan_asset_folder(tmp_path, [".png"])
