"""Real Blender renders of tiny scenes (64x64, 4 samples): files, conventions, physics, determinism."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bmesh  # noqa: E402
import cv2  # noqa: E402

from specdepth.camera import Intrinsics  # noqa: E402
from specdepth.geometry.normals import normals_from_depth  # noqa: E402
from specdepth.scene import SamplingSettings, custom, sample_material_scene, sample_tabletop  # noqa: E402
from specdepth.scene import catalog  # noqa: E402
from specdepth.scene.sample import read_sample, sample_files  # noqa: E402
from specdepth.scene.blender import build_scene, render_sample  # noqa: E402
from specdepth.scene.blender.build import make_shape_object, reset_blender  # noqa: E402
from specdepth.scene.description import project  # noqa: E402

SETTINGS = SamplingSettings(camera=custom(64, 64, 40.0), render_samples=4, denoise=False,
                            settle_frames=150, min_objects=3, max_objects=4)




@pytest.fixture(scope="module")
def tabletop(tmp_path_factory):
    root = tmp_path_factory.mktemp("render")
    d = sample_tabletop(1, 0, SETTINGS)
    return d, read_sample(render_sample(d, root / "a")), read_sample(render_sample(d, root / "b")), root


def test_files_dtypes_and_shapes(tabletop):
    d, s, _, root = tabletop
    assert sorted(p.name for p in (root / "a").iterdir()) == sorted(sample_files(d))
    assert not [p for p in root.iterdir() if p.name.startswith(".")]  # no temporary left
    assert s["color"].dtype == np.uint8 and s["color"].shape == (64, 64, 3)
    assert s["depth"].dtype == np.float32 and s["depth"].shape == (64, 64)
    assert s["normals"].dtype == np.float32 and s["normals"].shape == (64, 64, 3)
    assert s["mask"].dtype == np.uint8 and s["mask"].shape == (64, 64)
    assert s["boundary"].dtype == np.uint8 and set(np.unique(s["boundary"])) <= {0, 255}
    assert s["camera"]["intrinsics"] == {k: d["camera"]["intrinsics"][k] for k in ("width", "height", "fx", "fy", "cx", "cy")}
    w2c = np.array(s["camera"]["world_to_camera"])
    pc = w2c[:3, :3] @ np.array(d["camera"]["look_at"]) + w2c[:3, 3]
    assert pc[0] == pytest.approx(0, abs=1e-9) and pc[1] == pytest.approx(0, abs=1e-9) and pc[2] > 0
    assert len(s["scene"]["settled"]) == len(d["objects"])


def test_depth_and_normals(tabletop):
    _, s, _, _ = tabletop
    z, n = s["depth"], s["normals"]
    surface = z > 0
    assert surface.mean() > 0.5  # the table fills most of the view
    assert np.all(np.isfinite(z)) and z.max() < 5
    assert np.allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-4)  # every pixel, background too
    k = s["camera"]["intrinsics"]
    u, v = np.meshgrid(np.arange(64) - k["cx"], np.arange(64) - k["cy"])
    rays = np.stack([u / k["fx"], v / k["fy"], np.ones_like(u)], axis=-1)
    facing = (n * rays).sum(-1)[surface]
    assert np.mean(facing < 0) > 0.99  # towards the camera (smooth shading can tip silhouettes)


def test_normals_agree_with_depth(tabletop):
    _, s, _, _ = tabletop
    nd, ok = normals_from_depth(s["depth"], Intrinsics(**s["camera"]["intrinsics"]))
    ok &= cv2.dilate(s["boundary"], np.ones((3, 3), np.uint8)) == 0
    angle = np.degrees(np.arccos(np.clip((nd * s["normals"]).sum(-1), -1, 1)))[ok]
    assert ok.sum() > 1000
    assert np.median(angle) < 3.0  # measured: 0.0 (table plane exact), p90 0.02 deg


def test_objects_at_rest_and_in_the_mask(tabletop):
    d, s, _, _ = tabletop
    mask = s["mask"]
    assert set(np.unique(mask)) <= {0} | {o["pass_index"] for o in d["objects"]}
    for pose in s["scene"]["settled"]:
        assert pose["rest_displacement_m"] < 1e-3, pose
        u, v, z = project(d["camera"], np.array([pose["position"]]))[0]
        ui, vi = int(round(u)), int(round(v))
        if 0 <= ui < 64 and 0 <= vi < 64 and z > 0:
            assert pose["pass_index"] in mask[max(vi - 1, 0):vi + 2, max(ui - 1, 0):ui + 2], pose
            assert pose["pass_index"] in mask  # visible object: it has mask pixels
        assert pose["position"][2] > 0  # on (not through) the table


def test_deterministic(tabletop):
    _, a, b, _ = tabletop
    for key in ("depth", "normals", "mask", "boundary", "color"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert a["scene"] == b["scene"]


def test_refuses_existing_folder(tabletop, tmp_path):
    d, *_ = tabletop
    (tmp_path / "x").mkdir()
    with pytest.raises(FileExistsError):
        render_sample(d, tmp_path / "x")


@pytest.mark.parametrize("shape", list(catalog.shapes_in("train")) + list(catalog.shapes_in("heldout")))
def test_shapes_fit_their_dimensions(shape):
    reset_blender()
    dims = [0.08, 0.05, 0.03]
    params = {k: (v.lo + v.hi) / 2 if isinstance(v, catalog.Float) else v.options[0]
              for k, v in catalog.SHAPES[shape].params.items()}
    obj = make_shape_object("o", shape, dims, params)
    bpy.context.view_layer.update()
    assert list(obj.dimensions) == pytest.approx(dims, abs=1e-6)
    corners = np.array([c[:] for c in obj.bound_box])
    assert (corners.min(0) + corners.max(0)) / 2 == pytest.approx([0, 0, 0], abs=1e-6)
    if shape in catalog.shapes_in("heldout") or catalog.SHAPES[shape].vessel:  # closed, outward normals
        bm = bmesh.new()
        bm.from_mesh(obj.data)
        # Outward normals: positive signed volume (the mug's handle is an open tube in its wall).
        assert bm.calc_volume(signed=True) > 0
        open_edges = sum(not e.is_manifold for e in bm.edges)
        assert open_edges == (24 if shape == "mug" else 0)  # the handle's two 12-vertex ends
        bm.free()


def test_material_mode_renders(tmp_path):
    d = sample_material_scene(3, 0, SETTINGS)
    s = read_sample(render_sample(d, tmp_path / "m"))
    pose = s["scene"]["settled"][0]
    assert pose["position"] == pytest.approx(d["objects"][0]["position"], abs=1e-6)  # static
    u, v, _ = project(d["camera"], np.array([pose["position"]]))[0]
    assert s["mask"][int(round(v)), int(round(u))] == 255  # binary object mask
    assert set(np.unique(s["mask"])) == {0, 255}
    material = json.loads((tmp_path / "m" / "material.json").read_text())
    m = d["objects"][0]["material"]
    assert material == {"base_color": pytest.approx(m["base_color"]), "metallic": pytest.approx(m["metallic"]),
                        "roughness": pytest.approx(m["roughness"])}
    assert all(0 <= x <= 1 for x in [*material["base_color"], material["metallic"], material["roughness"]])


def test_build_every_texture_and_environment():
    base = sample_tabletop(5, 0, SETTINGS)
    for kind in catalog.PROCEDURAL:
        d = json.loads(json.dumps(base))
        rng = np.random.default_rng(0)
        from specdepth.scene.sampling import _sample_params

        d["table"]["material"]["texture"] = {"kind": kind, "scale": 3.0,
                                             "params": _sample_params(rng, catalog.PROCEDURAL[kind])}
        d["objects"][0]["material"]["texture"] = {"kind": "image", "scale": 5.0,
                                                  "params": {"source": "skimage", "image": "brick"}}
        h = build_scene(d, simulate=False)
        assert len(h.objects) == len(d["objects"])
    for seed in range(6):  # covers sky, studio and emitters
        build_scene(sample_tabletop(seed, 1, SETTINGS), simulate=False)


def test_principal_point_shift(tmp_path):
    """Off-centre (cx, cy) moves the image exactly as the pinhole model says."""
    f = 64 / (2 * np.tan(np.radians(20)))
    offsets = []
    for cx, cy in [(31.5, 31.5), (22.0, 40.0)]:
        d = sample_material_scene(3, 0, SamplingSettings(camera=Intrinsics(64, 64, f, f, cx, cy),
                                                         render_samples=1, denoise=False))
        mask = read_sample(render_sample(d, tmp_path / f"{cx}_{cy}"))["mask"]
        vs, us = np.nonzero(mask == 255)  # material mode: binary mask
        u, v, _ = project(d["camera"], np.array([d["objects"][0]["position"]]))[0]
        offsets.append((us.mean() - u, vs.mean() - v))
    assert np.allclose(offsets[0], offsets[1], atol=0.3), offsets  # measured: equal to 0.01 px


@pytest.mark.parametrize("index", [6, 14])
def test_rolling_objects_stop_on_the_table(index):
    """Default-settings scenes where, before braking (sampling.BRAKE_*), a cylinder lying on its
    side rolled off the table (and fell 4-9 m) and others still rolled 3-23 mm in the last 10
    frames. Measured now: max rest motion 0.1 mm (20 default scenes)."""
    d = sample_tabletop(0, index, SamplingSettings())
    h = build_scene(d)
    assert max(h.rest_displacement_m) < 1e-3, h.rest_displacement_m
    half = np.array(d["table"]["size_m"]) / 2
    for obj in h.objects:
        p = np.array(obj.matrix_world.translation)
        assert p[2] > 0 and np.all(np.abs(p[:2]) < half.min()), (obj.name, p)
