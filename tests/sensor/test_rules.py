"""The rule-level D435 model (specdepth.sensor.rules): fidelity targets of issue 4 on rendered
scenes (160x120, 4 samples) and analytic ones, determinism (its run time: benchmarks/sensor.py)."""

import copy

import cv2
import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.scene.analytic.spheres import look_at, spheres_on_table
from specdepth.io.depth import read_depth
from specdepth.scene import SamplingSettings, custom, preset, sample_tabletop
from specdepth.sensor import D435Rig, ir_intrinsics
from specdepth.sensor.rules import (RulesParams, glossiness, mirror_strength, simulate_rules,
                                    simulate_rules_layers, virtual_depth)
from specdepth.sensor.outputs import write_raw_depth

RIG = D435Rig()
K = custom(160, 120, 40.0)  # fx = fy = 219.8 px; a custom camera's IR imagers copy it


def wall_sample(k: Intrinsics, depth: np.ndarray, preset_name="custom", seed=1) -> dict:
    """Surfaces facing the camera at the given depths (no table plane)."""
    n = np.zeros(k.shape + (3,), np.float32)
    n[..., 2] = -1.0
    return {"depth": depth.astype(np.float32), "normals": n, "camera": {"intrinsics": k.to_dict()},
            "scene": {"seed": seed, "index": 0, "camera": {"preset": preset_name}}}


def ring(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """Pixels within ``radius_px`` of a True pixel of ``mask``."""
    return cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))).astype(bool)


# --- rendered scenes: one tabletop, rendered matte and mirror ---------------------------------

SETTINGS = SamplingSettings(camera=K, render_samples=4, denoise=False, min_objects=2, max_objects=3,
                            object_size_m=(0.07, 0.1), object_distance_m=(0.3, 0.65),
                            camera_elevation_deg=(40.0, 55.0), transparent_fraction=0.0, color_stream=False)


def _with_materials(d: dict, finish: str, metallic: float, roughness: float) -> dict:
    d = copy.deepcopy(d)
    for o in d["objects"]:
        o["material"] = {k: v for k, v in o["material"].items() if k not in ("transmission", "ior")}
        o["material"] |= {"finish": finish, "metallic": metallic, "roughness": roughness}
    d["table"]["material"] |= {"finish": "rough", "metallic": 0.0, "roughness": 0.8}
    return d


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """The same geometry (seed 11, index 4: two objects at 0.37-0.46 m) with matte objects
    (roughness 0.8, metallic 0) and with mirror objects (roughness 0.03, metallic 1)."""
    pytest.importorskip("bpy")
    from specdepth.scene.blender import render_sample
    from specdepth.scene.sample import read_sample

    root = tmp_path_factory.mktemp("rules")
    d = sample_tabletop(11, 4, SETTINGS)
    return {name: read_sample(render_sample(_with_materials(d, *mat), root / name))
            for name, mat in (("matte", ("rough", 0.0, 0.8)), ("mirror", ("mirror", 1.0, 0.03)))}


def _view_angle_deg(sample) -> np.ndarray:
    rays = Intrinsics(**{k: sample["camera"]["intrinsics"][k] for k in ("width", "height", "fx", "fy", "cx", "cy")}).rays()
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(-np.sum(sample["normals"] * rays, axis=-1), -1, 1)))


def test_matte_surfaces_are_filled_and_accurate(rendered):
    s = rendered["matte"]
    out, layers = simulate_rules_layers(s)
    gt = s["depth"]
    near_boundary = ring(s["boundary"] > 0, 3)
    excluded = layers["hidden_left"] | layers["hidden_right"] | layers["shadow"] | near_boundary
    sel = (gt > 0.4) & (gt < 0.6) & ~excluded & (_view_angle_deg(s) < 65.0)
    assert sel.sum() > 3000
    valid = out[sel] > 0
    err = np.abs(out[sel][valid] - gt[sel][valid])
    print(f"matte at 0.4-0.6 m: {sel.sum()} px, valid {valid.mean():.4f}, median |err| {1e3 * np.median(err):.2f} mm, "
          f"RMS {1e3 * np.sqrt(np.mean(err ** 2)):.2f} mm (predicted sigma at 0.5 m "
          f"{1e3 * RIG.depth_sigma_m(0.5, K):.2f} mm)")
    assert valid.mean() >= 0.95
    assert np.median(err) <= 0.002
    # the matte objects themselves, away from their silhouettes
    obj = (s["mask"] > 0) & ~excluded
    assert obj.sum() > 500
    obj_err = np.abs(out - gt)[obj & (out > 0)]
    print(f"matte objects inside: valid {(out[obj] > 0).mean():.3f}, median |err| {1e3 * np.median(obj_err):.2f} mm")
    assert (out[obj] > 0).mean() >= 0.9 and np.median(obj_err) <= 0.002


def test_mirror_objects_are_missing_or_too_far(rendered):
    gt = rendered["matte"]["depth"]
    obj = rendered["matte"]["mask"] > 0
    assert np.array_equal(obj, rendered["mirror"]["mask"] > 0)  # same geometry, other materials
    rates = {}
    for name, s in rendered.items():
        out, layers = simulate_rules_layers(s)
        missing = obj & (out == 0)
        wrong = obj & (out > 0) & (np.abs(out - gt) > 0.01)
        too_far = wrong & (out > gt)
        rates[name] = (missing | wrong).sum() / obj.sum()
        print(f"{name} objects ({obj.sum()} px): missing {missing.sum() / obj.sum():.3f}, wrong > 10 mm "
              f"{wrong.sum() / obj.sum():.3f}, of the wrong too far {too_far.sum() / max(wrong.sum(), 1):.3f}; "
              f"virtual-image pixels {(layers['mirror'] & obj).sum()}, reflection misses the table "
              f"{(layers['mirror_miss'] & obj).sum()}")
        if name == "mirror":
            assert rates[name] >= 0.30
            assert wrong.sum() > 0.05 * obj.sum() and too_far.sum() > 0.8 * wrong.sum()
            assert layers["mirror_strength"][obj].min() > 0.99
    assert rates["mirror"] > rates["matte"] + 0.3


def test_holes_and_mixed_depth_gather_at_silhouettes(rendered):
    s = rendered["matte"]
    out, layers = simulate_rules_layers(s)
    gt = s["depth"]
    seen = (gt > 0) & ~layers["hidden_left"] & ~layers["hidden_right"]  # occlusion has its own test
    band = ring(s["boundary"] > 0, 3) & seen
    away = ~ring(s["boundary"] > 0, 6) & seen
    hole_band, hole_away = (out[band] == 0).mean(), (out[away] == 0).mean()
    bad = (out == 0) | (np.abs(out - gt) > 0.01)
    print(f"hole rate: 3-px band {hole_band:.3f} ({band.sum()} px), elsewhere {hole_away:.4f} ({away.sum()} px); "
          f"hole or > 10 mm off: band {bad[band].mean():.3f}, elsewhere {bad[away].mean():.4f}; "
          f"fattened {layers['fattened'].sum()}, thinned {layers['thinned'].sum()} px")
    assert hole_band >= 0.15 and hole_band >= 3 * hole_away
    assert bad[band].mean() >= 3 * bad[away].mean()
    assert layers["fattened"].sum() > 0 and layers["thinned"].sum() > 0


def test_same_sample_same_bytes_and_a_seed_changes_the_noise(rendered):
    s = rendered["mirror"]
    a, b = simulate_rules(s), simulate_rules(copy.deepcopy(s))
    assert a.dtype == np.float32 and a.shape == s["depth"].shape
    assert a.tobytes() == b.tobytes()
    c = simulate_rules(s, seed=5)
    both = (a > 0) & (c > 0)
    assert (a != c).sum() > 0.3 * both.sum()
    assert simulate_rules(s, seed=5).tobytes() == c.tobytes()
    other = copy.deepcopy(s)
    other["scene"]["index"] += 1  # (seed, index) is the source when no seed is given
    assert simulate_rules(other).tobytes() != a.tobytes()


# --- analytic scenes --------------------------------------------------------------------------

def test_nothing_closer_than_the_minimum_range():
    # A D435 colour preset (its IR imagers' wider view keeps the left band narrow) facing 12
    # bands of wall, 20 rows each, from 6 cm (top) to 30 cm (bottom).
    k = preset("d435_424x240")
    steps = np.array([0.06, 0.07, 0.08, 0.083, 0.087, 0.09, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3], np.float32)
    depth = np.repeat(np.repeat(steps, 20)[:, None], k.width, axis=1)
    out, layers = simulate_rules_layers(wall_sample(k, depth, "d435_424x240"))
    z_min = RIG.min_range_m(layers["ir"])
    assert z_min == pytest.approx(213.5 * 0.05 / 125, abs=2e-4)  # 0.085 m: disparity 125 px
    print(f"min range {z_min * 1e3:.1f} mm; nearest output {out[out > 0].min() * 1e3:.1f} mm")
    assert out[out > 0].min() >= z_min  # anywhere, mixed edge pixels included
    rows = np.zeros(k.shape, bool)  # band interiors, 5 rows from a depth step
    for i in range(len(steps)):
        rows[20 * i + 5: 20 * i + 15] = True
    assert not out[rows & (depth < z_min)].any()
    inner = rows.copy()
    inner[:, : int(0.6 * k.width)] = False  # clear of the left band at these depths
    assert (out[inner & (depth > z_min)] > 0).mean() > 0.97
    assert layers["out_of_range"][inner & (depth < z_min)].all()
    # and nothing beyond the maximum range either
    assert not simulate_rules(wall_sample(K, np.full(K.shape, 12.0, np.float32))).any()


def test_left_invalid_band_is_about_a_disparity_wide():
    z = 0.5
    out = simulate_rules(wall_sample(K, np.full(K.shape, z, np.float32)))
    width = K.fx * RIG.right_ir_in_color_m[0] / z  # right imager 64.3 mm right of the colour camera
    disparity = K.fx * RIG.baseline_m / z
    valid_cols = (out > 0).mean(axis=0)
    first = int(np.argmax(valid_cols > 0.5))
    print(f"left band: {first} empty columns; disparity {disparity:.1f} px, band predicted {width:.1f} px")
    assert not out[:, : int(width) - 1].any()
    assert abs(first - width) <= 2
    assert valid_cols[int(width) + 2:].min() > 0.95
    # a D435 colour preset: the IR imagers see 89 deg against colour's 69, so the band falls
    # outside the colour image at 0.5 m
    k435 = preset("d435_424x240")
    out435 = simulate_rules(wall_sample(k435, np.full(k435.shape, z, np.float32), "d435_424x240"))
    assert (out435[:, :5] > 0).mean() > 0.95


def test_left_right_occlusion_leaves_a_hole_left_of_a_box():
    depth = np.full(K.shape, 0.8, np.float32)
    depth[40:80, 70:100] = 0.5  # a box 30 cm in front of a wall
    out, layers = simulate_rules_layers(wall_sample(K, depth))
    # the right imager (64.3 mm right of the colour camera) cannot see the wall just left of
    # the box: a strip f * b * (1/0.5 - 1/0.8) wide
    strip = K.fx * RIG.right_ir_in_color_m[0] * (1 / 0.5 - 1 / 0.8)
    row = out[45:75]
    hidden = layers["hidden_left"] | layers["hidden_right"]
    print(f"occluded strip: predicted {strip:.1f} px, hidden {hidden[60, 40:70].sum()} px")
    assert abs(hidden[60, 40:70].sum() - strip) <= 1.5
    assert not row[:, 70 - int(strip) + 1: 70].any()
    assert (row[:, 40: 70 - int(strip) - 4] > 0).mean() > 0.95
    assert (row[:, 104:150] > 0).mean() > 0.95  # nothing hidden on the right
    # the projector sits between the imagers: its shadow lies inside the hidden strip
    assert layers["shadow"].sum() > 0 and (layers["shadow"] & ~hidden).sum() <= 0.1 * layers["shadow"].sum()


def test_grazing_dropout_rises_with_the_angle():
    k = custom(160, 120, 60.0)
    s = spheres_on_table(k, (0.0, -0.2, 0.12), (0.0, 0.6, 0.0), table_size=(20.0, 20.0))
    out, layers = simulate_rules_layers(s)
    angle = _view_angle_deg(s)
    table = (s["depth"] > 0) & (np.arange(k.width)[None, :] > 40)  # right of the left band
    rates = {}
    for lo, hi in ((50, 65), (65, 70), (75, 80), (86, 90)):
        sel = table & (angle >= lo) & (angle < hi)
        rates[(lo, hi)] = (out[sel] == 0).mean()
    print("hole rate by view angle:", {f"{lo}-{hi} deg": round(r, 3) for (lo, hi), r in rates.items()})
    assert rates[(50, 65)] < 0.01 and rates[(65, 70)] < 0.02
    assert 0.1 < rates[(75, 80)] < 0.7 and rates[(86, 90)] > 0.95


def test_small_islands_are_removed():
    depth = np.zeros(K.shape, np.float32)
    depth[20:25, 100:105] = 0.5  # 25 px: below speckle_max_area_px = 40
    depth[60:100, 80:130] = 0.5
    quiet = RulesParams(edge_hole_prob=0.0, fatten_prob=0.0, thin_prob=0.0)
    out, layers = simulate_rules_layers(wall_sample(K, depth), params=quiet)
    assert not out[20:25, 100:105].any() and layers["speckle"][20:25, 100:105].all()
    assert (out[60:100, 80:130] > 0).all()
    assert (simulate_rules(wall_sample(K, depth), params=RulesParams(speckle_max_area_px=0, edge_hole_prob=0.0))
            [20:25, 100:105] > 0).all()


def test_flat_plane_noise_matches_the_subpixel_rms():
    z = 0.5
    out = simulate_rules(wall_sample(K, np.full(K.shape, z, np.float32)))
    v = out[:, 40:] > 0
    err = out[:, 40:][v] - z
    predicted = RIG.depth_sigma_m(z, K)
    print(f"plane at 0.5 m: std {1e3 * err.std():.2f} mm, predicted {1e3 * predicted:.2f} mm; mean {1e3 * err.mean():.2f} mm")
    assert abs(err.std() / predicted - 1.0) < 0.15  # + the 1 mm grid's 0.29 mm
    assert abs(err.mean()) < 0.3e-3
    assert np.all(np.abs(np.round(out / 0.001) * 0.001 - out) < 1e-6)  # on the 1 mm grid


def test_virtual_depth_of_a_vertical_mirror_is_the_table_seen_through_it():
    # A vertical mirror reflects the table z = 0 onto itself: the virtual point is where the
    # straight ray would meet the table beyond the mirror.
    k = Intrinsics(40, 30, 40.0, 40.0, 19.5, 14.5)
    m = look_at((0.0, -0.4, 0.25), (0.0, 0.0, 0.1))
    plane = (m[:3, 2], float(m[:3, 2] @ m[:3, 3]), m, {"z": 0.0, "size_m": [1e3, 1e3], "rotation_deg": 0.0})
    r, t = m[:3, :3], m[:3, 3]
    rays = k.rays().reshape(-1, 3)
    cam_pos = -r.T @ t
    dw = (rays / np.linalg.norm(rays, axis=1, keepdims=True)) @ r
    s_hit = (0.0 - cam_pos[1]) / dw[:, 1]  # mirror plane y = 0, normal -y (towards the camera)
    p_world = cam_pos + dw * s_hit[:, None]
    down = (dw[:, 2] < 0) & (p_world[:, 2] > 0)
    z = (s_hit * (rays / np.linalg.norm(rays, axis=1, keepdims=True))[:, 2])[down]
    n_cam = np.repeat((r @ np.array([0.0, -1.0, 0.0]))[None], down.sum(), axis=0)
    zv = virtual_depth(z, rays[down], n_cam, plane)
    s_table = -cam_pos[2] / dw[down, 2]
    expected = s_table * (rays[down] / np.linalg.norm(rays[down], axis=1, keepdims=True))[:, 2]
    assert down.sum() > 100
    np.testing.assert_allclose(zv, expected, rtol=1e-9)
    assert (zv > z).all()
    # up-going reflections (the mirror's top faces) miss the table
    up = np.repeat((r @ np.array([0.0, 0.0, 1.0]))[None], down.sum(), axis=0)
    assert not virtual_depth(z, rays[down], up, plane).any()


def test_mirror_sphere_on_the_table():
    k = custom(120, 90, 40.0)
    sphere = ((0.0, 0.0, 0.05), 0.05, (1.0, 0.02))
    s = spheres_on_table(k, (0.0, -0.35, 0.3), (0.0, 0.0, 0.04), spheres=[sphere])
    matte = spheres_on_table(k, (0.0, -0.35, 0.3), (0.0, 0.0, 0.04), spheres=[(sphere[0], sphere[1], (0.0, 0.9))])
    obj = s["mask"] == 1
    out, layers = simulate_rules_layers(s)
    gt = s["depth"]
    wrong = obj & (out > 0) & (np.abs(out - gt) > 0.01)
    print(f"mirror sphere: {obj.sum()} px, missing {(obj & (out == 0)).mean() / obj.mean():.3f}, wrong {wrong.sum() / obj.sum():.3f}, "
          f"too far {(wrong & (out > gt)).sum()}")
    assert ((obj & (out == 0)) | wrong).sum() >= 0.5 * obj.sum()
    # "mostly too far" (issue 4). Measured: 98 % with white noise; 76 % since the noise was
    # calibrated on real captures (correlated over 4 px, so some noise patches on the curved
    # shiny surface survive speckle removal and are > 10 mm off, either way).
    assert (wrong & (out > gt)).sum() >= 0.7 * wrong.sum() > 0
    # the top of the sphere reflects the sky: no depth; its lower half shows the table, too far
    assert layers["mirror_miss"][obj].any() and layers["mirror"][obj].any()
    out_m = simulate_rules(matte)
    assert ((out_m == 0) | (np.abs(out_m - gt) > 0.01))[obj].mean() < 0.5 * ((out == 0) | (np.abs(out - gt) > 0.01))[obj].mean()


def test_glossy_highlights_drop_out_in_patches_and_blown_out_images_do_not():
    k = custom(120, 90, 40.0)
    s = spheres_on_table(k, (0.0, -0.35, 0.3), (0.0, 0.0, 0.04), spheres=[((0.0, 0.0, 0.05), 0.05, (0.0, 0.05))])
    obj = s["mask"] == 1
    highlight = np.zeros(k.shape, bool)
    ys, xs = np.nonzero(obj)
    cy, cx = int(ys.mean()), int(xs.mean())
    highlight[cy - 6:cy + 6, cx - 6:cx + 6] = True
    s["color"][highlight] = 255
    out, layers = simulate_rules_layers(s)
    core = highlight & obj & ~ring(~highlight, 2)
    lost = (out[core] == 0).mean()
    dull = obj & ~ring(highlight, 4) & (layers["edge_distance_px"] > 4)
    print(f"highlight: lost {lost:.2f} of its core, dull glossy {(out[dull] == 0).mean():.3f}; "
          f"noise on the glossy sphere {layers['noise_sigma_px'][dull].mean():.3f} px")
    assert lost > 0.6 and (out[dull] == 0).mean() < 0.1
    assert layers["noise_sigma_px"][dull].mean() > 1.4 * RIG.subpixel_rms_px
    # a white-out (every surface saturated: the render, not a highlight) loses nothing to it
    s["color"][:] = 255
    assert not simulate_rules_layers(s)[1]["highlight"].any()


def test_material_strengths_are_smooth_and_bounded():
    assert mirror_strength(1.0, 0.03) == pytest.approx(1.0)
    assert mirror_strength(0.0, 0.0) == 0.0 and mirror_strength(1.0, 0.6) == 0.0
    m = np.linspace(0, 1, 201)
    strength = mirror_strength(m, 0.05)
    assert np.all(np.diff(strength) >= 0) and np.max(np.abs(np.diff(strength))) < 0.02
    assert glossiness(0.05) == 1.0 and glossiness(0.8) == 0.0
    with pytest.raises(ValueError, match="fatten_prob"):
        RulesParams(fatten_prob=1.5)
    with pytest.raises(ValueError, match="grazing"):
        RulesParams(grazing_start_deg=80.0, grazing_full_deg=70.0)


def test_write_raw_depth_is_uint16_millimetres(tmp_path):
    out = simulate_rules(wall_sample(K, np.full(K.shape, 0.5, np.float32)))
    write_raw_depth(tmp_path / "raw_depth.png", out)
    raw = cv2.imread(str(tmp_path / "raw_depth.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.shape == K.shape
    assert np.array_equal(raw, np.round(out * 1000).astype(np.uint16))
    np.testing.assert_array_equal(read_depth(tmp_path / "raw_depth.png"), out)


def test_ir_imagers_at_848x480():
    """(The run time at 848x480: ``python benchmarks/sensor.py --analytic``.)"""
    assert ir_intrinsics(preset("d435_848x480"), "d435_848x480").fx == pytest.approx(427.0)


def test_the_sensor_imports_neither_blender_nor_torch():
    import subprocess
    import sys

    code = ("import sys, specdepth.sensor, specdepth.sensor.rules; "
            "assert 'bpy' not in sys.modules and 'torch' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
