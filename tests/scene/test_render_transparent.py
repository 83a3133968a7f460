"""Transparent objects in real Blender renders (64x64, 4 samples): material classes, the depth
behind the glass, and ground truth on the glass's outer surface."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from specdepth.scene import SamplingSettings, catalog, custom, sample_tabletop  # noqa: E402
from specdepth.scene.blender import render_sample  # noqa: E402
from specdepth.scene.description import validate_description  # noqa: E402
from specdepth.truth import BACKGROUND, TRANSPARENT, class_table, material_class  # noqa: E402
from specdepth.scene.sample import read_sample  # noqa: E402
from specdepth.scene.sampling import sample_transparent_material  # noqa: E402

SETTINGS = SamplingSettings(camera=custom(64, 64, 40.0), render_samples=4, denoise=False, settle_frames=150,
                            min_objects=3, max_objects=4, transparent_fraction=0.5)


@pytest.fixture(scope="module")
def glass_scene(tmp_path_factory):
    # the first index whose picture mixes transparent and opaque objects
    root = tmp_path_factory.mktemp("glass")
    for index in range(8):
        d = sample_tabletop(2, index, SETTINGS)
        classes = {material_class(o["material"]) for o in d["objects"]}
        if TRANSPARENT not in classes or len(classes) == 1:
            continue
        s = read_sample(render_sample(d, root / f"{index}"))
        seen = s["material_class"]
        if (seen == TRANSPARENT).sum() > 10 and ((seen > BACKGROUND) & (seen != TRANSPARENT)).any():
            return d, s
    raise AssertionError("no scene of seed 2 shows glass beside an opaque object")


def test_material_class_agrees_with_the_scene_and_the_mask(glass_scene):
    d, s = glass_scene
    classes, mask = s["material_class"], s["mask"]
    assert classes.dtype == np.uint8 and classes.shape == mask.shape
    np.testing.assert_array_equal(classes, class_table(s["scene"])[mask])
    assert np.all(classes[mask == 0] == BACKGROUND)
    for o in d["objects"]:
        pixels = mask == o["pass_index"]
        if pixels.any():
            assert np.all(classes[pixels] == material_class(o["material"]))
    assert (classes == TRANSPARENT).sum() > 10 and ((classes > BACKGROUND) & (classes != TRANSPARENT)).any()


def test_depth_behind_the_glass_is_farther_and_equal_elsewhere(glass_scene):
    _, s = glass_scene
    glass = s["material_class"] == TRANSPARENT
    depth, behind = s["depth"], s["depth_behind"]
    np.testing.assert_array_equal(behind[~glass], depth[~glass])
    seen = glass & (behind > 0)  # a ray through the glass may go on to the background
    assert seen.sum() > 10
    assert np.all(behind[seen] > depth[seen] + 1e-3)  # through at least a wall and some air


def test_a_thin_glass_wall_has_its_outer_surface_as_ground_truth(tmp_path):
    """A closed glass box, 100 mm wide with 3 mm walls, faces the camera 350 mm away: the
    truth at its centre is the outer face (350 mm), not the inner one (353 mm), nor the
    table behind."""
    d = json.loads(json.dumps(sample_tabletop(0, 0, SETTINGS)))
    size, wall, distance = 0.1, 0.03, 0.4
    d["objects"] = [{"shape": "glass_box", "dimensions": [size, size, size],
                     "shape_params": {"wall_ratio": wall, "lid": "closed"},
                     "material": sample_transparent_material(np.random.default_rng(0)) | {"roughness": 0.0},
                     "pass_index": 1, "position": [0.0, 0.0, size / 2], "rotation_quat_wxyz": [1.0, 0.0, 0.0, 0.0],
                     "dynamic": False}]
    d["camera"] |= {"position": [0.0, -distance, size / 2], "look_at": [0.0, 0.0, size / 2]}
    validate_description(d)
    assert catalog.SHAPES["glass_box"].vessel
    s = read_sample(render_sample(d, tmp_path / "box"))
    centre = s["depth"][29:35, 29:35]
    np.testing.assert_allclose(centre, distance - size / 2, atol=3e-4)
    assert np.all(s["material_class"][29:35, 29:35] == TRANSPARENT)
    np.testing.assert_allclose(s["normals"][29:35, 29:35], np.broadcast_to([0, 0, -1], (6, 6, 3)), atol=1e-3)
    behind = s["depth_behind"][29:35, 29:35]  # a level ray past the box: the far wall hidden too, then the sky
    assert np.all((behind == 0) | (behind > distance + size / 2))
