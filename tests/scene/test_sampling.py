import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.scene import SamplingSettings, catalog, sample_material_scene, sample_tabletop
from specdepth.scene.description import description_to_json, project

SETTINGS = SamplingSettings(camera="d435_424x240")


@pytest.mark.parametrize("sampler", [sample_tabletop, sample_material_scene])
def test_same_inputs_give_the_same_text_and_order_does_not_matter(sampler):
    first = [description_to_json(sampler(3, i, SETTINGS)) for i in range(6)]
    assert description_to_json(sampler(3, 5, SETTINGS)) == first[5]  # index 5 alone == after 0..4
    assert description_to_json(sampler(3, 2, SamplingSettings(camera="d435_424x240"))) == first[2]
    assert len(set(first)) == 6  # different index -> different scene
    assert description_to_json(sampler(4, 0, SETTINGS)) != first[0]
    d = sampler(3, 1, SETTINGS)
    assert (d["format"], d["seed"], d["index"]) == (1, 3, 1)
    assert d["mode"] == ("tabletop" if sampler is sample_tabletop else "material")
    assert isinstance(d["generator_version"], str)


def _shapes(scenes):
    return {o["shape"] for d in scenes for o in d["objects"]}


def test_shapes_come_only_from_the_selected_split(train_scenes, heldout_scenes):
    assert _shapes(train_scenes) == set(catalog.shapes_in("train"))  # all appear, none held out
    assert _shapes(heldout_scenes) <= set(catalog.shapes_in("heldout"))
    images = {o["material"]["texture"]["params"]["image"] for d in train_scenes for o in d["objects"] + [d["table"]]
              if o["material"]["texture"]["kind"] == "image"}
    assert images and images <= set(catalog.skimage_textures_in("train"))


def test_every_object_is_within_range_and_in_view(train_scenes, heldout_scenes):
    for d in train_scenes + heldout_scenes:
        cam = np.asarray(d["camera"]["position"])
        k = d["camera"]["intrinsics"]
        assert 1 <= len(d["objects"]) <= 6
        for o in d["objects"]:
            drop = np.asarray(o["position"])
            rest = np.array([drop[0], drop[1], d["table"]["z"] + o["dimensions"][2] / 2])
            for p in (drop, rest):
                assert 0.2 <= np.linalg.norm(p - cam) <= 1.0
            # dropped above the table whatever its rotation (bounding sphere clear of z = 0)
            assert drop[2] - np.linalg.norm(o["dimensions"]) / 2 > d["table"]["z"]
            u, v, z = project(d["camera"], rest[None])[0]
            assert z > 0 and 0 <= u <= k["width"] - 1 and 0 <= v <= k["height"] - 1


def test_finishes_include_mirrors_and_rough_objects(train_scenes):
    mats = [o["material"] for d in train_scenes for o in d["objects"]]
    mirror = [m for m in mats if m["metallic"] > 0.8 and m["roughness"] < 0.1]
    rough = [m for m in mats if m["roughness"] > 0.6]
    assert len(mirror) > 0.05 * len(mats) and len(rough) > 0.2 * len(mats)
    assert all(0 <= m["metallic"] <= 1 and 0 <= m["roughness"] <= 1 for m in mats)


def test_material_mode_values_and_options():
    scenes = [sample_material_scene(1, i) for i in range(200)]
    for d in scenes:
        (obj,) = d["objects"]
        m = obj["material"]
        assert all(0 <= c <= 1 for c in m["base_color"]) and 0 <= m["metallic"] <= 1 and 0 <= m["roughness"] <= 1
        assert d["camera"]["look_at"] == obj["position"] and d["physics"] is None
        assert 0.2 <= np.linalg.norm(np.subtract(obj["position"], d["camera"]["position"])) <= 1.0
        for light in d["lights"]:  # near the camera
            assert np.linalg.norm(np.subtract(light["position"], d["camera"]["position"])) <= 0.31
    with_light = sum(bool(d["lights"]) for d in scenes)
    assert 50 < with_light < 150  # point_light_probability 0.5
    second = SamplingSettings(material_metallic=False, point_light_probability=1.0)
    for i in range(20):
        d = sample_material_scene(1, i, second)
        assert d["objects"][0]["material"]["metallic"] == 0.0 and len(d["lights"]) == 1


def test_material_mode_exposure_stays_in_the_environments_range():
    # Version 4 drew the point light's power whatever its distance (0.6-240 W/m^2 at the
    # object) and clipped close objects; now the irradiance at the object is bounded.
    point = SamplingSettings(material_metallic=False, point_light_probability=1.0, material_environment="legacy")
    irradiance, sky = [], []
    for i in range(200):
        d = sample_material_scene(3, i, point)
        (light,) = d["lights"]
        r = np.linalg.norm(np.subtract(light["position"], d["objects"][0]["position"]))
        irradiance.append(light["power_w"] / (4 * np.pi * r**2))
        if d["environment"]["kind"] == "sky":
            sky.append(d["environment"]["strength"])
    assert 0.3 - 1e-4 <= min(irradiance) and max(irradiance) <= 1.5 + 1e-4
    assert np.ptp(irradiance) > 0.8  # drawn across the range, not a constant
    assert sky and max(sky) <= 0.06 < 0.1  # darker than the tabletop scenes' sky
    table_sky = [d["environment"]["strength"] for d in (sample_tabletop(3, i) for i in range(60))
                 if d["environment"]["kind"] == "sky"]
    assert table_sky and min(table_sky) >= 0.1


def test_user_files_are_chosen_by_path():
    tex, hdri = ("/data/tex/a.png", "/data/tex/b.jpg"), ("/data/hdri/room.hdr",)
    s = SamplingSettings(texture_files=tex, hdri_files=hdri, hdri_probability=1.0)
    scenes = [sample_tabletop(2, i, s) for i in range(30)]
    assert all(d["environment"] == d["environment"] | {"kind": "hdri", "params": {"path": hdri[0]}} for d in scenes)
    images = {o["material"]["texture"]["params"]["image"] for d in scenes for o in d["objects"]
              if o["material"]["texture"]["kind"] == "image"}
    assert images and images <= set(tex)


def test_bad_inputs_are_one_line_errors():
    for bad in (-1, 1.5, True):
        with pytest.raises(InputError):
            sample_tabletop(bad, 0)
    with pytest.raises(InputError):
        SamplingSettings(split="test")
    with pytest.raises(InputError):
        SamplingSettings(camera="nope")
    with pytest.raises(InputError):
        SamplingSettings(min_objects=3, max_objects=2)
