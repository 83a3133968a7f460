"""The ``stereo`` level of the D435 model: SGBM on synthetic dot pairs (no Blender), and the
IR pair rendered by Blender for small scenes, compared with the ground-truth depth.

Achievable accuracy of the rendered tests: 160x120, 24 deg HFOV (fx = 376 px), baseline 50 mm,
surfaces at 0.44-0.6 m. One disparity pixel is Z² / (fx·B) = 13 mm at 0.5 m; with the D435's
0.08 px RMS, σZ = 1.06 mm at 0.5 m (1.5 mm at 0.6 m), so a median |error| of ~0.7-1 mm is
expected and the 2 mm bound is meaningful (at 89 deg HFOV, fx = 79 px, one pixel would be
63 mm and σZ 5 mm). Minimum range fx·B/125 = 0.15 m.
"""

import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.scene.presets import preset
from specdepth.sensor import D435Rig, ir_intrinsics
from specdepth.sensor.stereo import (SGBMParams, disparity_to_depth, fill_pinholes, match_disparity,
                                     stereo_raw_depth)

RIG = D435Rig()


def dot_image(h: int, w: int, shift: float, seed: int = 0, density: float = 0.08, sigma: float = 0.8,
              noise_dn: float = 1.0) -> np.ndarray:
    """uint8 (h, w) random Gaussian dots (sigma px) moved ``shift`` px to the left, plus noise."""
    rng = np.random.default_rng(seed)
    n = int(density * h * (w + 160))
    xs, ys = rng.uniform(-10, w + 150, n) - shift, rng.uniform(-3, h + 3, n)
    amp = rng.uniform(120, 240, n)
    img = np.zeros((h, w))
    r = np.arange(-4, 5)
    for x, y, a in zip(xs, ys, amp):
        us, vs = int(round(x)) + r, int(round(y)) + r
        us, vs = us[(us >= 0) & (us < w)], vs[(vs >= 0) & (vs < h)]
        if len(us) and len(vs):
            img[np.ix_(vs, us)] += a * np.outer(np.exp(-(vs - y) ** 2 / (2 * sigma**2)),
                                                np.exp(-(us - x) ** 2 / (2 * sigma**2)))
    img += noise_dn * np.random.default_rng(seed + 1).standard_normal(img.shape) + 10
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def pair(h, w, d, seed=0):
    """A fronto-parallel dot plane at disparity d: the right image is the left moved d px left."""
    return dot_image(h, w, 0.0, seed), dot_image(h, w, d, seed)


# ------------------------------------------------------------------------ SGBM, no Blender


@pytest.mark.parametrize("d", [20.0, 20.25, 20.5, 20.75, 63.4])
def test_known_shift_is_recovered_to_a_tenth_of_a_pixel(d):
    left, right = pair(90, 160, d)
    disp = match_disparity(left, right)
    assert disp.dtype == np.float32 and disp.shape == left.shape
    inner = disp[5:-5, int(d) + 8:-5]
    assert (inner > 0).mean() > 0.99
    err = inner[inner > 0] - d
    # measured (2 phases): median |error| 0.02-0.09 px, RMS <= 0.1; OpenCV's own subpixel
    # (phases=1) is off by up to 0.19 px at half-pixel disparities
    assert np.median(np.abs(err)) < 0.1
    assert np.sqrt(np.mean(err**2)) < 0.1
    # the invalid band: the left imager's first d columns have no match in the right image
    assert (disp[:, : int(d) - 3] > 0).mean() < 0.1


def test_one_phase_is_opencvs_own_subpixel_and_locks_onto_pixels():
    left, right = pair(90, 160, 20.5)
    one = match_disparity(left, right, params=SGBMParams(phases=1))
    two = match_disparity(left, right)
    sl = (slice(5, -5), slice(28, -5))
    e1 = np.abs(one[sl][one[sl] > 0] - 20.5)
    e2 = np.abs(two[sl][two[sl] > 0] - 20.5)
    assert np.all(np.round(one[one > 0] * 16) == one[one > 0] * 16)  # OpenCV: 4 fractional bits
    assert np.median(e2) < np.median(e1)


def test_disparities_beyond_the_search_are_dropped():
    left, right = pair(90, 240, 131.0)  # nearer than the minimum range
    disp = match_disparity(left, right)
    assert disp.max() <= RIG.disparity_search_px - 1
    k = Intrinsics(240, 90, 100.0, 100.0, 119.5, 44.5)
    z = disparity_to_depth(disp, RIG, k)
    assert np.all(z[z > 0] >= RIG.min_range_m(k))


def test_disparity_to_depth():
    k = Intrinsics(4, 1, 400.0, 400.0, 1.5, 0.0)
    z = disparity_to_depth(np.array([[40.0, 0.0, -1.0, 1e-3]], np.float32), RIG, k)
    assert z.dtype == np.float32
    np.testing.assert_allclose(z, [[0.5, 0.0, 0.0, 0.0]], rtol=1e-6)  # 20 km > max range


def test_fill_pinholes_fills_one_pixel_gaps_only():
    z = np.full((5, 7), 0.5, np.float32)
    z[2, 3] = 0  # a warp pinhole
    z[:, 5:] = 0  # a real hole, two columns wide
    z[0, 1] = 0  # on the border: left alone
    out = fill_pinholes(z)
    assert out[2, 3] == np.float32(0.5) and np.all(out[:, 5:] == 0) and out[0, 1] == 0
    step = np.full((3, 3), 0.5, np.float32)
    step[:, 2] = 0.8
    step[1, 1] = 0
    step[0, 1] = step[2, 1] = 0  # neighbours disagree (0.5 vs 0.8): a depth edge, not a pinhole
    assert fill_pinholes(step)[1, 1] == 0


@pytest.mark.parametrize("camera", ["d435_424x240", "custom"])
def test_raw_depth_of_a_plane_in_the_colour_frame(camera):
    color_k = preset("d435_424x240") if camera != "custom" else Intrinsics(200, 120, 180.0, 180.0, 99.5, 59.5)
    ir_k = ir_intrinsics(color_k, camera)
    z_true = 0.6
    d = ir_k.fx * RIG.baseline_m / z_true
    left, right = pair(color_k.height, color_k.width, d, seed=3)
    raw = stereo_raw_depth(left, right, color_k, camera, RIG)
    assert raw.dtype == np.float32 and raw.shape == color_k.shape
    assert np.allclose(raw[raw > 0] / RIG.depth_unit_m, np.round(raw[raw > 0] / RIG.depth_unit_m), atol=1e-3)
    # the left imager's invalid band (its first d columns, unseen by the right imager) in the
    # colour image: colour column u sees the left imager's column fx_ir·((u - cx)/fx - 0.0143/Z)
    # + cx_ir (none for the D435 preset, whose IR view is wider than the colour one)
    band = color_k.cx + color_k.fx * ((d - ir_k.cx) / ir_k.fx + RIG.left_ir_in_color_m[0] / z_true)
    band = max(int(np.ceil(band)), 0)
    inner = raw[5:-5, band + 6:-5]
    assert (inner > 0).mean() > 0.99
    assert abs(np.median(inner[inner > 0]) - z_true) <= 0.0015  # 1 mm steps, float32
    sigma = RIG.depth_sigma_m(z_true, ir_k)  # 2.3 mm (424 preset), 1.9 mm (custom)
    assert np.median(np.abs(inner[inner > 0] - z_true)) < 2 * sigma
    if band > 10:
        assert (raw[:, : band - 4] > 0).mean() < 0.1


def test_disparity_noise_option():
    left, right = pair(60, 120, 20.0)
    k = Intrinsics(120, 60, 100.0, 100.0, 59.5, 29.5)
    clean = stereo_raw_depth(left, right, k, None, RIG)
    noisy = stereo_raw_depth(left, right, k, None, RIG, disparity_noise_px=0.5, rng=np.random.default_rng(0))
    both = (clean > 0) & (noisy > 0)
    # Z = 0.25 m: σZ = Z² · 0.5 / (fx · B) = 6.2 mm
    assert 0.003 < np.std(noisy[both] - clean[both]) < 0.012
    with pytest.raises(ValueError):
        stereo_raw_depth(left, right, k, None, RIG, disparity_noise_px=0.5)


def test_bad_inputs_are_refused():
    a = np.zeros((10, 20), np.uint8)
    with pytest.raises(ValueError):
        match_disparity(a, np.zeros((10, 21), np.uint8))
    with pytest.raises(ValueError):
        match_disparity(a.astype(np.float32), a)
    with pytest.raises(ValueError):
        match_disparity(a, a, RIG, Intrinsics(21, 10, 10.0, 10.0, 10.0, 5.0))


# ------------------------------------------------------------------------ rendered pairs


W, H, FOV = 160, 120, 24.0
SEED = 5  # a cube (object 1, the mirror) and a sphere
PLAIN = {"kind": "plain", "scale": 1.0, "params": {}}


def tabletop(mirror: bool) -> dict:
    """Table + 2 objects, all matte grey (or object 1 a mirror), camera 50-70 deg above the
    table and shifted so the objects sit right of centre, clear of the left invalid band."""
    from specdepth.scene import SamplingSettings, custom, sample_tabletop
    from specdepth.scene.description import camera_rotation

    settings = SamplingSettings(camera=custom(W, H, FOV), render_samples=8, denoise=False, min_objects=2,
                                max_objects=2, object_distance_m=(0.3, 0.7), object_size_m=(0.06, 0.1),
                                camera_elevation_deg=(50.0, 70.0))
    d = sample_tabletop(SEED, 0, settings)
    for o in d["objects"]:  # opaque whatever the sampler drew
        o["material"] = {k: v for k, v in o["material"].items() if k not in ("transmission", "ior")}
    d["table"]["material"].update(finish="rough", metallic=0.0, roughness=1.0, base_color=[0.6, 0.6, 0.6],
                                  texture=PLAIN)
    for i, o in enumerate(d["objects"]):
        o["material"].update(finish="rough", metallic=0.0, roughness=1.0, base_color=[0.5, 0.45, 0.4],
                             texture=PLAIN)
        if mirror and i == 0:
            o["material"].update(finish="mirror", metallic=1.0, roughness=0.05, base_color=[0.9, 0.9, 0.9])
    cam = d["camera"]
    dist = float(np.linalg.norm(np.subtract(cam["look_at"], cam["position"])))
    shift = -0.3 * dist * W / (2 * cam["intrinsics"]["fx"]) * camera_rotation(cam)[:, 0]
    cam["position"] = [float(x) for x in np.add(cam["position"], shift)]
    cam["look_at"] = [float(x) for x in np.add(cam["look_at"], shift)]
    return d


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """{name: (description, ir_left, ir_right, gt depth, ids)} for the matte scene (twice) and
    the mirror scene; temporary files all inside one folder, checked empty afterwards."""
    pytest.importorskip("bpy")
    import tempfile

    from specdepth.scene.blender.ir import render_ir_pair
    from specdepth.scene.blender.cycles import BACKGROUND_DEPTH_M
    from specdepth.scene.blender.render import render_passes

    tmp = tmp_path_factory.mktemp("ir")
    old = tempfile.tempdir
    tempfile.tempdir = str(tmp)
    out = {}
    try:
        for name, mirror in (("matte", False), ("matte_again", False), ("mirror", True)):
            d = tabletop(mirror)
            with tempfile.TemporaryDirectory() as work:
                from pathlib import Path

                handles, p = render_passes(d, Path(work))
                left, right = render_ir_pair(handles, d, passes=p)
            z = p["z"]
            gt = np.where(np.isfinite(z) & (z > 0) & (z < BACKGROUND_DEPTH_M), z, 0).astype(np.float32)
            out[name] = (d, left, right, gt, np.round(p["index"]).astype(np.uint8))
        leftovers = list(tmp.iterdir())
    finally:
        tempfile.tempdir = old
    assert leftovers == []  # render_ir_pair leaves no files behind
    return out


def _raw_and_measurable(d, left, right, gt, ids):
    import cv2

    from specdepth.scene.blender.render import boundaries
    from specdepth.sensor import visible_from

    k = d["camera"]["intrinsics"]
    color_k = Intrinsics(*(k[key] for key in ("width", "height", "fx", "fy", "cx", "cy")))
    ir_k = ir_intrinsics(color_k, d["camera"]["preset"])
    raw = stereo_raw_depth(left, right, color_k, d["camera"]["preset"], RIG)
    # measurable: seen by both imagers and lit by the projector (no occlusion or shadow), away
    # from silhouettes (3 px: the 7x7 window), not on the image border
    ok = gt > 0
    for origin in (RIG.left_ir_in_color_m, RIG.right_ir_in_color_m, RIG.projector_in_color_m):
        ok &= visible_from(gt, color_k, ir_k, origin)
    ok &= cv2.dilate(boundaries(gt, ids).astype(np.uint8), np.ones((7, 7), np.uint8)) == 0
    ok[:4], ok[-4:], ok[:, :4], ok[:, -4:] = False, False, False, False
    return raw, ok, ir_k


def test_ir_pair_is_8bit_greyscale_with_dots(rendered):
    d, left, right, _, _ = rendered["matte"]
    for img in (left, right):
        assert img.dtype == np.uint8 and img.shape == (H, W)
    # auto-exposure: the mean of the 8-bit pair (clipped dots included) at 96 DN
    assert 0.5 * (left.mean() + right.mean()) == pytest.approx(96.0, abs=1.0)
    # the dots: a bright sparse pattern over a dim ambient
    assert np.percentile(left, 50) < 0.5 * np.percentile(left, 99)


def test_ir_pair_is_deterministic(rendered):
    _, l1, r1, _, _ = rendered["matte"]
    _, l2, r2, _, _ = rendered["matte_again"]
    assert l1.tobytes() == l2.tobytes() and r1.tobytes() == r2.tobytes()


def test_matte_scene_is_measured_densely_and_accurately(rendered):
    raw, ok, ir_k = _raw_and_measurable(*rendered["matte"])
    gt = rendered["matte"][3]
    assert ok.sum() > 5000
    valid = ok & (raw > 0)
    # measured: 97.7 % valid, median |error| 1.1 mm (table 1.1, objects 1.0), p90 3.1 mm
    assert valid.sum() / ok.sum() >= 0.95
    assert np.median(np.abs(raw - gt)[valid]) <= 0.002
    assert raw[raw > 0].min() >= RIG.min_range_m(ir_k) - RIG.depth_unit_m


def test_mirror_object_takes_the_reflected_depth(rendered):
    d, left, right, gt, ids = rendered["mirror"]
    raw, _, ir_k = _raw_and_measurable(d, left, right, gt, ids)
    obj = (ids == d["objects"][0]["pass_index"]) & (gt > 0)
    assert obj.sum() > 500
    err = raw - gt
    missing = obj & (raw == 0)
    too_far = obj & (raw > 0) & (err > 0.01)
    too_near = obj & (raw > 0) & (err < -0.01)
    # measured: 96 % of its pixels missing or > 10 mm off (36 % missing, 56 % too far, 4 % too near)
    assert (missing | too_far | too_near).sum() / obj.sum() >= 0.30
    assert too_far.sum() > too_near.sum()
    # the same object, matte, is measured (in the matte scene: 7 % missing, 10 % bad, mostly
    # at its silhouette)
    dm, lm, rm, gtm, idsm = rendered["matte"]
    raw_m, _, _ = _raw_and_measurable(dm, lm, rm, gtm, idsm)
    obj_m = (idsm == dm["objects"][0]["pass_index"]) & (gtm > 0)
    bad_m = obj_m & ((raw_m == 0) | (np.abs(raw_m - gtm) > 0.01))
    assert bad_m.sum() / obj_m.sum() < 0.5 * (missing | too_far | too_near).sum() / obj.sum()
    assert raw[raw > 0].min() >= RIG.min_range_m(ir_k) - RIG.depth_unit_m


def test_ambient_in_view_is_the_identity_from_the_same_place():
    pytest.importorskip("bpy")
    from specdepth.scene.blender.ir import ambient_in_view

    k = Intrinsics(40, 30, 50.0, 50.0, 19.5, 14.5)
    lum = np.random.default_rng(0).random(k.shape)
    depth = np.full(k.shape, 0.5, np.float32)
    same = ambient_in_view(lum, depth, k, k, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(same, lum, atol=1e-6)
    # 10 mm to the right at 0.5 m: the view sees the colour image 1 px further right
    moved = ambient_in_view(lum, depth, k, k, (0.01, 0.0, 0.0))
    np.testing.assert_allclose(moved[:, :-2], lum[:, 1:-1], atol=1e-5)
    sky = ambient_in_view(lum, np.zeros(k.shape, np.float32), k, k, (0.01, 0.0, 0.0))
    np.testing.assert_allclose(sky, lum, atol=1e-6)  # no surface: by direction


def test_pair_without_passes_renders_the_dimmed_lights():
    pytest.importorskip("bpy")
    import tempfile
    from pathlib import Path

    from specdepth.scene import SamplingSettings, custom, sample_tabletop
    from specdepth.scene.blender.ir import render_ir_pair
    from specdepth.scene.blender.render import render_passes

    d = sample_tabletop(5, 0, SamplingSettings(camera=custom(64, 48, 40.0), render_samples=4, denoise=False,
                                               max_objects=2, settle_frames=30))
    with tempfile.TemporaryDirectory() as work:
        handles, _ = render_passes(d, Path(work))
        left, right = render_ir_pair(handles, d, samples=2)
    assert left.dtype == right.dtype == np.uint8 and left.shape == right.shape == (48, 64)
    assert 0.5 * (left.mean() + right.mean()) == pytest.approx(96.0, abs=1.0) and left.tobytes() != right.tobytes()


def test_ambient_source_takes_passes_or_a_sample():
    pytest.importorskip("bpy")
    from specdepth.colorspace import linear_to_srgb
    from specdepth.scene.blender.ir import _ambient_source

    rgb = np.random.default_rng(1).random((30, 40, 3)) * 0.9
    z = np.full((30, 40), 0.5, np.float32)
    z[:, :5] = 1e10  # Cycles' background
    lum_p, depth_p = _ambient_source({"rgb": rgb, "z": z})
    color = np.round(linear_to_srgb(rgb) * 255).astype(np.uint8)
    lum_s, depth_s = _ambient_source({"color": color, "depth": np.where(z < 1e5, z, 0).astype(np.float32)})
    np.testing.assert_array_equal(depth_p, depth_s)
    assert np.all(depth_p[:, :5] == 0) and np.all(depth_p[:, 5:] == np.float32(0.5))
    np.testing.assert_allclose(lum_p, lum_s, atol=3e-3)  # 8-bit sRGB steps
    with pytest.raises(ValueError):
        _ambient_source({"normals": z})


def test_holes_and_wrong_depth_gather_at_silhouettes(rendered):
    """Issue 4: holes and mixed depth concentrate in a band around silhouettes."""
    import cv2

    from specdepth.scene.blender.render import boundaries

    from specdepth.sensor import visible_from

    d, left, right, gt, ids = rendered["matte"]
    raw, _, ir_k = _raw_and_measurable(d, left, right, gt, ids)
    k = d["camera"]["intrinsics"]
    color_k = Intrinsics(*(k[key] for key in ("width", "height", "fx", "fy", "cx", "cy")))
    seen = gt > 0  # by both imagers and the projector: occlusion and shadow are other rules
    for origin in (RIG.left_ir_in_color_m, RIG.right_ir_in_color_m, RIG.projector_in_color_m):
        seen &= visible_from(gt, color_k, ir_k, origin)
    seen[:4], seen[-4:], seen[:, :4], seen[:, -4:] = False, False, False, False
    edge = boundaries(gt, ids)
    band = (cv2.dilate(edge.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0) & seen
    away = seen & ~(cv2.dilate(edge.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0)
    bad = (raw == 0) | (np.abs(raw - gt) > 0.01)
    rate_band, rate_away = bad[band].mean(), bad[away].mean()
    print(f"stereo: missing or > 10 mm off in the 3-px silhouette band {rate_band:.3f}, away {rate_away:.3f}")
    # measured: 0.244 in the band, 0.028 away
    assert band.sum() > 300 and rate_band >= 3 * rate_away and rate_band > 0.1
