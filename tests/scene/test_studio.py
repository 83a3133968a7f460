"""Material mode's photo studio (sampling.sample_studio_environment): drawn in material mode
only, deterministic, valid, exposure bounded, highlights that saturate on smooth surfaces."""

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.scene import SamplingSettings, sample_material_scene, sample_tabletop
from specdepth.scene import studio as S
from specdepth.scene.description import AREA_LIGHT_SHAPES, description_to_json, validate_description
from specdepth.scene.presets import custom

EXP2 = SamplingSettings(camera=custom(128, 128, 40.0), material_metallic=False, point_light_probability=1.0)
LEGACY = {"material_environment": "legacy"}


def _area(light: dict) -> float:
    unit = math.pi / 4 if light["shape"] in ("DISK", "ELLIPSE") else 1.0
    return unit * light["size_m"] * light["size_y_m"]


def test_material_mode_draws_the_studio_and_only_material_mode():
    scenes = [sample_material_scene(5, i) for i in range(60)]
    assert {d["environment"]["kind"] for d in scenes} == {"photo_studio"}
    lights = [light for d in scenes for light in d["environment"]["params"]["lights"]]
    assert {light["type"] for light in lights} == {"area"}
    assert {light["shape"] for light in lights} == set(AREA_LIGHT_SHAPES)  # every outline drawn
    assert all(light["position"][2] > 0.0 for light in lights)  # above the table top
    strips = [light for light in lights if light["size_y_m"] > 2.9 * light["size_m"]]
    assert len(strips) > 0.1 * len(lights)
    # tabletop scenes keep their environments, whatever material_environment says
    for i in range(20):
        table = sample_tabletop(5, i)
        assert table["environment"]["kind"] in ("sky", "studio", "emitters")
        legacy = sample_tabletop(5, i, SamplingSettings(**LEGACY))
        assert legacy["environment"] == table["environment"] and legacy["objects"] == table["objects"]


def test_legacy_setting_gives_the_same_scene_under_the_old_environments():
    legacy = replace(EXP2, **LEGACY)
    for i in range(20):
        new, old = sample_material_scene(2000, i, EXP2), sample_material_scene(2000, i, legacy)
        assert old["environment"]["kind"] in ("sky", "studio", "emitters")
        for key in ("objects", "camera", "table", "lights"):  # the studio is drawn last
            assert new[key] == old[key]
    with pytest.raises(InputError, match="material_environment"):
        SamplingSettings(material_environment="hdri")
    # a user's HDRIs are still drawn (the studio replaces the procedural environments only)
    hdri = replace(EXP2, hdri_files=("/data/room.hdr",), hdri_probability=0.5)
    kinds = [sample_material_scene(2000, i, hdri)["environment"]["kind"] for i in range(40)]
    assert set(kinds) == {"hdri", "photo_studio"}


def test_studio_is_deterministic_and_valid():
    first = [description_to_json(sample_material_scene(9, i, EXP2)) for i in range(8)]
    assert description_to_json(sample_material_scene(9, 6, EXP2)) == first[6]  # alone == after 0..5
    assert len(set(first)) == 8
    d = sample_material_scene(9, 1, EXP2)
    bad = copy.deepcopy(d)
    bad["environment"]["params"]["lights"][0]["shape"] = "HEXAGON"
    with pytest.raises(ValueError, match=r"environment\.params\.lights\[0\]\.shape"):
        validate_description(bad)
    bad = copy.deepcopy(d)
    bad["environment"]["params"]["lights"][0]["type"] = "sphere"
    with pytest.raises(ValueError, match=r"lights\[0\]\.type"):
        validate_description(bad)


def _visible_normals(to_camera: np.ndarray, n: int = 4000) -> np.ndarray:
    v = np.random.default_rng(0).normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v[v @ to_camera >= 0]


def test_exposure_is_bounded_and_key_lights_saturate_a_smooth_dielectric():
    """Independent of the sampler's own bookkeeping: irradiance on every visible normal from
    every light (area light: P / (pi d^2) face-on, as Blender's radiance P / (pi A) over the
    solid angle A / d^2; point light P / (4 pi d^2); backdrop pi x radiance over the upper
    half) stays under the exposure range's top, and the key lights' mirror images saturate."""
    worst, margins, solid = [], [], []
    for i in range(100):
        d = sample_material_scene(2000, i, EXP2)
        centre = np.asarray(d["objects"][0]["position"])
        to_camera = np.asarray(d["camera"]["position"]) - centre
        to_camera /= np.linalg.norm(to_camera)
        normals = _visible_normals(to_camera)
        env = d["environment"]
        e = np.pi * env["strength"] * max(env["params"]["background_color"]) * (1 + normals[:, 2]) / 2
        for light in env["params"]["lights"] + d["lights"]:
            v = np.asarray(light["position"]) - centre
            dist = float(np.linalg.norm(v))
            face_on = light["power_w"] / ((4 if light["type"] == "point" else 1) * np.pi * dist**2)
            e += face_on * np.maximum(normals @ (v / dist), 0.0)
            if light["type"] == "area" and light["power_w"] / (np.pi * _area(light)) > 2.0:  # key light
                cos_i = math.sqrt((1 + float(v / dist @ to_camera)) / 2)
                margins.append(light["power_w"] / (np.pi * _area(light)) * S._fresnel_dielectric(cos_i))
                solid.append(_area(light) / dist**2)
        worst.append(float(e.max()))
    assert max(worst) <= 1.05 * S.STUDIO_EXPOSURE_W_M2[1]  # 5 %: normals sampled more finely here
    assert np.median(worst) > S.STUDIO_EXPOSURE_W_M2[0] * 0.9  # and the range is used
    margins = np.array(margins)
    assert np.median(margins) >= S.STUDIO_CLIP_MARGIN[0]
    # the others: a lone key light dimmed further, where a bright point light leaves little room
    assert np.mean(margins >= S.STUDIO_CLIP_MARGIN[0] * S.STUDIO_MIN_DIMMING - 1e-6) > 0.75
    assert min(solid) >= 0.98 * S.STUDIO_MIN_SOLID_ANGLE_SR / 6  # a 3 x 2 window's pane at least


def test_cli_flag_selects_the_environment():
    from specdepth.cli.generate import settings_from_args
    from specdepth.cli.main import build_parser

    argv = ["generate", "-o", "out", "--count", "1", "--mode", "material"]
    assert settings_from_args(build_parser().parse_args(argv)).material_environment == "studio"
    legacy = settings_from_args(build_parser().parse_args(argv + ["--material-environment", "legacy"]))
    assert legacy.material_environment == "legacy"


def _bright_and_white(color: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    from specdepth.colorspace import srgb_to_linear

    pixels = color[mask]
    linear = srgb_to_linear(pixels.astype(np.float64) / 255.0).mean(axis=1)
    return float(np.mean(linear > 0.9)), float(np.mean(np.all(pixels >= 250, axis=1)))


def test_smooth_sphere_shows_saturated_highlights_and_rough_one_none(tmp_path):
    pytest.importorskip("bpy")
    from specdepth.scene.blender import render_sample
    from specdepth.scene.sample import read_sample

    settings = replace(EXP2, camera=custom(96, 96, 40.0), point_light_probability=0.0, denoise=False)
    d = sample_material_scene(11, 0, settings)
    obj = d["objects"][0]
    size = max(obj["dimensions"])
    obj |= {"shape": "uv_sphere", "dimensions": [size] * 3, "shape_params": {}}
    obj["position"][2] = size / 2
    d["camera"]["look_at"] = obj["position"]
    results = {}
    for roughness in (0.05, 0.8):
        obj["material"] |= {"base_color": [0.5, 0.5, 0.5], "roughness": roughness}
        s = read_sample(render_sample(d, tmp_path / f"r{roughness}"))
        results[roughness] = _bright_and_white(s["color"], s["mask"] > 0)
    (smooth_bright, smooth_white), (rough_bright, rough_white) = results[0.05], results[0.8]
    assert smooth_bright > 0.003 and rough_bright == 0.0
    assert smooth_white < 0.2 and rough_white < 0.2
