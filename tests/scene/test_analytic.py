import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.geometry.normals import normals_from_depth
from specdepth.scene.analytic import make_solver_case, make_tabletop_scene

ARRAYS = ("color", "depth", "normals", "boundary", "object_mask", "specular_mask", "raw_depth", "hole_mask", "wrong_mask")


@pytest.fixture(scope="module")
def scenes():
    return [make_tabletop_scene(424, 240, seed=s) for s in (0, 1, 2)]


def test_same_seed_same_arrays_other_seed_other_arrays(scenes):
    again = make_tabletop_scene(424, 240, seed=0)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(again, name), getattr(scenes[0], name), err_msg=name)
    for name in ("color", "depth", "raw_depth", "object_mask"):
        assert not np.array_equal(getattr(scenes[0], name), getattr(scenes[1], name)), name


def test_types_shapes_and_ranges(scenes):
    s = scenes[0]
    k = s.intrinsics
    assert (k.width, k.height) == (424, 240)
    assert k.fx == pytest.approx(427 / 848 * 424) and k.cx == pytest.approx(211.5) and k.cy == pytest.approx(119.5)
    assert s.color.dtype == np.uint8 and s.color.shape == (240, 424, 3)
    assert s.depth.dtype == np.float32 and s.raw_depth.dtype == np.float32 and s.normals.dtype == np.float32
    assert s.object_mask.dtype == np.int32 and s.specular_mask.dtype == bool
    for scene in scenes:
        assert scene.depth.min() > 0.15 and scene.depth.max() < 2.0
        table = scene.depth[scene.object_mask == 0]
        assert 0.2 < np.median(table) < 1.0
        kinds = {o["kind"] for o in scene.objects}
        assert {"sphere", "box", "cylinder"} <= kinds
        assert set(np.unique(scene.object_mask)) >= {0, 1, 2, 3}
        assert scene.color.std() > 20  # a textured, shaded picture, not a flat fill
    custom = Intrinsics(200, 100, 150.0, 150.0, 99.5, 49.5)
    assert make_tabletop_scene(seed=0, intrinsics=custom).depth.shape == (100, 200)


def test_normals_unit_facing_and_consistent_with_depth(scenes):
    for s in scenes:
        n = s.normals
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
        assert (np.sum(n * s.intrinsics.rays(), -1) < 0).all()
        est, valid = normals_from_depth(s.depth, s.intrinsics)
        cos = np.clip(np.sum(est[valid] * n[valid], -1), -1, 1)
        assert np.median(np.degrees(np.arccos(cos))) < 1.0


def test_boundaries_lie_on_silhouettes(scenes):
    for s in scenes:
        b = s.boundary > 0
        assert s.boundary.dtype == np.float32 and set(np.unique(s.boundary)) <= {0.0, 1.0}
        om = s.object_mask
        change = np.zeros_like(b)
        for axis in (0, 1):
            diff = np.diff(om, axis=axis) != 0
            lo = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
            hi = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
            change[lo] |= diff
            change[hi] |= diff
        assert b.sum() > 100
        assert (b & change).sum() >= 0.9 * b.sum()
        # every object's silhouette shows up somewhere
        for i in range(1, len(s.objects) + 1):
            if (om == i).sum() > 50:
                assert (b & (om == i)).any()


def test_raw_depth_failures(scenes):
    for s in scenes:
        n_px = s.depth.size
        has = s.raw_depth > 0
        assert (s.hole_mask == (~has & (s.depth > 0))).all()
        assert (s.wrong_mask == (has & (np.abs(s.raw_depth - s.depth) > 0.01))).all()
        assert 0.003 < s.hole_mask.mean() < 0.2
        assert 0.001 < s.wrong_mask.mean() < 0.15
        # holes sit at silhouettes and on highlights of shiny objects
        assert s.highlight_mask.any() and not has[s.highlight_mask].any()
        assert (s.highlight_mask <= s.specular_mask).all()
        assert not has[s.boundary > 0].all()
        # the mirrored patch: on a mirror (a shiny box), behind the truth by far more than the noise
        patch = s.reflection_mask
        mirrors = [i for i, o in enumerate(s.objects, start=1) if o["material"]["finish"] == "mirror"]
        assert patch.sum() > 50 and (patch <= np.isin(s.object_mask, mirrors)).all()
        err = (s.raw_depth - s.depth)[patch]
        assert np.median(err) > 0.01 and (s.wrong_mask & patch).sum() > 0.5 * patch.sum()
        # away from all that, the raw depth is right to a few mm (noise + 1 mm steps)
        clean = has & ~s.wrong_mask
        assert np.median(np.abs(s.raw_depth - s.depth)[clean]) < 0.004
        np.testing.assert_allclose(s.raw_depth[has] * 1000, np.rint(s.raw_depth[has] * 1000), atol=1e-3)
        assert s.hole_mask.sum() + has.sum() == n_px


@pytest.mark.parametrize("kind", ["holes", "large_hole", "sparse"])
def test_solver_cases(kind):
    case = make_solver_case(kind, 212, 120, seed=3)
    observed, normals, boundary, truth, k = case
    assert observed.shape == truth.shape == (120, 212) and normals.shape == (120, 212, 3) and k.width == 212
    known = observed > 0
    np.testing.assert_array_equal(observed[known], truth[known])
    fraction = known.mean()
    expected = {"holes": (0.7, 0.995), "large_hole": (0.55, 0.65), "sparse": (0.045, 0.055)}[kind]
    assert expected[0] < fraction < expected[1]
    if kind == "holes":
        assert not known[case.scene.reflection_mask].any()
    with pytest.raises(ValueError, match="kind"):
        make_solver_case("nope", 64, 48)


def test_noise_has_the_d435_sigma(scenes):
    from scipy.ndimage import binary_dilation

    from specdepth.sensor.d435 import D435Rig

    for s in scenes:
        far = ~binary_dilation(s.object_mask > 0, iterations=10) & (s.raw_depth > 0)
        z = (s.raw_depth - s.depth)[far] / D435Rig().depth_sigma_m(s.depth[far], s.intrinsics)
        robust_std = 1.4826 * np.median(np.abs(z - np.median(z)))
        assert 0.85 < robust_std < 1.2
