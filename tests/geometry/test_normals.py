import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.geometry.backproject import backproject
from specdepth.geometry.normals import normals_from_depth

K = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)


def angles_deg(a, b):
    """Angle between unit vectors; atan2 form, since arccos turns float32 rounding of |n| = 1
    into ~0.03 degrees."""
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def plane_depth(normal, offset, k=K):
    """Depth of the plane n . P = -offset (n faces the camera)."""
    return (-offset / (k.rays() @ normal)).astype(np.float32)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize(
    "normal", [unit([0, 0, -1]), unit([0.5, 0, -1]), unit([0, -0.8, -1]), unit([-0.6, 0.4, -1]), unit([0.9, 0.9, -1.2])]
)
def test_tilted_planes(normal):
    depth = plane_depth(normal, 0.5)
    assert depth.min() > 0
    n, valid = normals_from_depth(depth, K)
    assert n.dtype == np.float32 and n.shape == (120, 160, 3) and valid.dtype == bool
    assert valid.mean() > 0.95
    assert angles_deg(n[valid], normal).max() < 0.5


def test_sphere_interior_mean_error():
    centre, radius = np.array([0.02, -0.01, 0.6]), 0.15
    rays = K.rays()
    # nearest root of |t r - c|^2 = R^2 with t the planar depth (r has z = 1)
    a = np.sum(rays * rays, -1)
    b = -2 * rays @ centre
    c = centre @ centre - radius**2
    disc = b * b - 4 * a * c
    on_sphere = disc > 0
    t = np.where(on_sphere, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 1.0)  # background z = 1 m
    truth = (t[..., None] * rays - centre) / radius
    n, valid = normals_from_depth(t.astype(np.float32), K)
    from scipy.ndimage import binary_erosion

    interior = binary_erosion(on_sphere, iterations=2)
    assert valid[interior].all()
    assert angles_deg(n[interior], truth[interior]).mean() < 2.0


def test_depth_step_does_not_mix_surfaces():
    depth = np.full(K.shape, 0.5, np.float32)
    depth[:, 80:] = 0.6  # 20 % step, both sides fronto-parallel
    depth[60:, :] += 0.2  # and a horizontal step
    n, valid = normals_from_depth(depth, K)
    assert valid.all()
    assert angles_deg(n, np.array([0, 0, -1.0])).max() < 1.0


def test_holes_use_the_other_side_and_have_no_normal():
    normal = unit([0.4, -0.3, -1])
    depth = plane_depth(normal, 0.6)
    depth[30:50, 40:70] = 0  # a block hole
    depth[80, 100] = 0  # a one-pixel hole
    depth[:, 120] = 0  # a one-pixel-wide line
    depth[10, 10:13] = 0  # leaves (10, 13)..: fine; isolate one pixel below
    depth[100, 5] = 0
    depth[100, 7] = 0  # (100, 6) has no neighbour along u
    n, valid = normals_from_depth(depth, K)
    hole = depth == 0
    assert not valid[hole].any() and (n[hole] == 0).all()
    assert not valid[100, 6] and (n[100, 6] == 0).all()
    # pixels touching the holes still get the plane's normal from their other neighbours
    near = ~hole & np.zeros_like(hole)
    near[29, 40:70] = near[50, 40:70] = near[30:50, 39] = near[30:50, 70] = True
    near[79:82, 100] = True
    near[80, 99:102] = True
    near[:, 119] = near[:, 121] = True
    near &= ~hole
    assert valid[near].all()
    assert angles_deg(n[near], normal).max() < 0.5


def test_normals_face_the_camera_and_match_the_cross_product():
    v, u = np.mgrid[0:120, 0:160]
    depth = (0.7 + 0.05 * np.sin(u / 9.0) * np.cos(v / 7.0) + 0.001 * u).astype(np.float32)
    depth[40:45, 50:90] = 0
    n, valid = normals_from_depth(depth, K)
    assert valid.mean() > 0.95
    np.testing.assert_allclose(np.linalg.norm(n[valid], axis=-1), 1.0, atol=1e-5)
    assert (np.sum(n * K.rays(), -1)[valid] < 0).all()
    # the same normals as cross(dP/du, dP/dv) of back-projected central differences
    p = backproject(depth, K).astype(np.float64)[59:111, 9:151]  # far from the hole
    cross = -np.cross(p[1:-1, 2:] - p[1:-1, :-2], p[2:, 1:-1] - p[:-2, 1:-1])
    cross /= np.linalg.norm(cross, axis=-1, keepdims=True)
    assert angles_deg(n[60:110, 10:150], cross).max() < 0.01


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        normals_from_depth(np.ones((120, 161), np.float32), K)
    with pytest.raises(ValueError, match="max_relative_jump"):
        normals_from_depth(np.ones(K.shape, np.float32), K, max_relative_jump=0)
    depth = np.full(K.shape, 0.5, np.float32)
    depth[5, 5] = np.nan
    n, valid = normals_from_depth(depth, K)
    assert not valid[5, 5] and np.isfinite(n).all() and valid[5, 6]


def test_strips_give_the_same_result_as_one_pass(monkeypatch):
    import specdepth.geometry.normals as module

    v, u = np.mgrid[0:120, 0:160]
    depth = (0.6 + 0.03 * np.sin(u / 5.0 + v / 4.0)).astype(np.float32)
    depth[::7, ::5] = 0
    depth[50:70, :] += 0.2  # steps that cross strip edges
    whole = normals_from_depth(depth, K)
    monkeypatch.setattr(module, "STRIP_PIXELS", 160 * 9)  # 9-row strips, the last one short
    strips = normals_from_depth(depth, K)
    np.testing.assert_array_equal(strips[1], whole[1])
    np.testing.assert_allclose(strips[0], whole[0], atol=1e-6)
