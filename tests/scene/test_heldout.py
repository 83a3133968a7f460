"""Held-out shapes and HDRI environments, rendered by Blender (64x64, few samples)."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import cv2  # noqa: E402

from specdepth.camera import Intrinsics  # noqa: E402
from specdepth.colorspace import srgb_to_linear  # noqa: E402
from specdepth.geometry.normals import normals_from_depth  # noqa: E402
from specdepth.scene import SamplingSettings, custom, sample_material_scene, sample_tabletop  # noqa: E402
from specdepth.scene import catalog  # noqa: E402
from specdepth.scene.sample import read_sample, sample_files  # noqa: E402
from specdepth.scene.blender import render_sample  # noqa: E402
from specdepth.scene.description import camera_rotation, project  # noqa: E402

HELDOUT = SamplingSettings(split="heldout", camera=custom(64, 64, 40.0), render_samples=4, denoise=False,
                           min_objects=3, max_objects=4)




def test_heldout_tabletop_renders(tmp_path):
    d = sample_tabletop(1, 0, HELDOUT)
    assert {o["shape"] for o in d["objects"]} <= set(catalog.shapes_in("heldout"))
    folder = render_sample(d, tmp_path / "h")
    s = read_sample(folder)
    assert sorted(p.name for p in folder.iterdir()) == sorted(sample_files(d))
    assert s["color"].shape == (64, 64, 3) and s["depth"].shape == (64, 64)
    # normals agree with the depth map (as the train render test)
    nd, ok = normals_from_depth(s["depth"], Intrinsics(**s["camera"]["intrinsics"]))
    ok &= cv2.dilate(s["boundary"], np.ones((3, 3), np.uint8)) == 0
    angle = np.degrees(np.arccos(np.clip((nd * s["normals"]).sum(-1), -1, 1)))[ok]
    assert ok.sum() > 1000
    assert np.median(angle) < 3.0
    # objects at rest, on the table, and in the mask where their centre is in view
    mask = s["mask"]
    assert set(np.unique(mask)) <= {0} | {o["pass_index"] for o in d["objects"]}
    for pose in s["scene"]["settled"]:
        assert pose["rest_displacement_m"] < 1e-3, pose
        u, v, z = project(d["camera"], np.array([pose["position"]]))[0]
        ui, vi = int(round(u)), int(round(v))
        if 0 <= ui < 64 and 0 <= vi < 64 and z > 0:
            assert pose["pass_index"] in mask  # visible object: it has mask pixels
        assert pose["position"][2] > 0


# ------------------------------------------------------------------------------------ HDRI


def _equirect_pixel(direction, rotation_deg, width, height):
    """(column, row from the top) of a world direction in Blender's equirectangular map, for
    a world with the environment rotated by ``rotation_deg`` about z (Mapping node)."""
    a = math.radians(rotation_deg)
    x, y, z = direction
    x, y = math.cos(a) * x - math.sin(a) * y, math.sin(a) * x + math.cos(a) * y
    u = 0.5 - math.atan2(y, -x) / (2 * math.pi)
    v = 0.5 - (math.acos(z) - math.pi / 2) / math.pi  # 0 at the bottom
    return (u % 1.0) * width, (1.0 - v) * height


def _write_hdr(path, sun_px=None, width=128, height=64):
    """Sky gradient (0.03 at the horizon .. 0.15 at the zenith, 0.03 below) plus an optional
    sun blob of peak 500 (float32 HDR, values far above 1)."""
    rows = np.arange(height)[:, None] + 0.5
    elev = (0.5 - rows / height) * np.pi
    sky = np.where(elev > 0, 0.03 + 0.12 * np.sin(elev), 0.03) * np.ones((1, width))
    img = np.stack([sky * 0.8, sky * 0.9, sky], axis=-1).astype(np.float32)  # R, G, B
    if sun_px is not None:
        cols = np.arange(width)[None, :] + 0.5
        du = np.minimum(np.abs(cols - sun_px[0]), width - np.abs(cols - sun_px[0]))
        blob = 500.0 * np.exp(-(du**2 + (rows - sun_px[1]) ** 2) / (2 * 0.8**2))
        img += blob[..., None].astype(np.float32)
    assert cv2.imwrite(str(path), img[..., ::-1].copy())  # OpenCV: BGR
    return path


def test_hdri_environment_renders(tmp_path):
    renders = {}
    for name, with_sun in (("sun", True), ("nosun", False)):
        path = tmp_path / f"{name}.hdr"
        settings = SamplingSettings(camera=custom(64, 64, 40.0), render_samples=4, denoise=False,
                                    hdri_files=(str(path),), hdri_probability=1.0)
        d = sample_material_scene(2, 0, settings)
        assert d["environment"]["kind"] == "hdri" and d["environment"]["params"]["path"] == str(path)
        cam = d["camera"]
        # Sun 35 deg above the horizon, 90 deg to the camera's right: a sphere shows a lit and
        # a shadowed half.
        right = camera_rotation(cam)[:, 0].copy()
        right[2] = 0
        right /= np.linalg.norm(right)
        sun = np.cos(np.radians(35)) * right + np.array([0, 0, np.sin(np.radians(35))])
        _write_hdr(path, _equirect_pixel(sun, d["environment"]["rotation_deg"], 128, 64) if with_sun else None)
        if with_sun:
            assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).max() > 100  # really HDR
        o = d["objects"][0]  # a matte white sphere, so the shading shows where the light is
        size = max(o["dimensions"])
        o |= {"shape": "uv_sphere", "dimensions": [size] * 3, "shape_params": {},
              "position": [o["position"][0], o["position"][1], size / 2]}
        o["material"] |= {"base_color": [0.8, 0.8, 0.8], "metallic": 0.0, "roughness": 1.0,
                          "texture": {"kind": "plain", "scale": 1.0, "params": {}}}
        renders[name] = read_sample(render_sample(d, tmp_path / name))
    s = renders["sun"]
    colour = s["color"].astype(float)
    dark_env = renders["nosun"]["color"].astype(float)
    assert colour.mean() > 20  # rendered, not black
    assert colour.mean() > 1.5 * dark_env.mean()  # the sun lights the scene
    sphere = s["mask"] > 0
    n_world = s["normals"] @ camera_rotation(cam).T
    facing = n_world @ sun
    lit, dark = sphere & (facing > 0.5), sphere & (facing < -0.3)
    assert lit.sum() > 20 and dark.sum() > 20
    linear = srgb_to_linear(colour / 255.0)
    assert linear[lit].mean() > 3 * linear[dark].mean()  # brighter on the sun's side
    print(f"hdri: mean colour {colour.mean():.1f} (no sun {dark_env.mean():.1f}); sphere linear lit "
          f"{linear[lit].mean():.3f} vs shadowed {linear[dark].mean():.3f}")
