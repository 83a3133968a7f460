"""The stencil assembly describes exactly depth2depth's energy (its tall least-squares rows)."""

import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.depth.energy import CompletionWeights, assemble_rows, assemble_stencil


def _random_inputs(seed=0, h=17, w=23):
    rng = np.random.default_rng(seed)
    k = Intrinsics(w, h, 30.0, 31.0, 11.2, 8.7)
    depth = rng.uniform(0.4, 1.2, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.4] = 0
    n = rng.normal(size=(h, w, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    n[..., 2] = -np.abs(n[..., 2])
    n[rng.random((h, w)) < 0.05, 2] *= -1  # some normals face away: depth2depth ignores them
    return depth, n.astype(np.float32), rng.random((h, w)).astype(np.float32), k


@pytest.mark.parametrize("use_boundary", [True, False])
@pytest.mark.parametrize("weights", [CompletionWeights(), CompletionWeights(10.0, 0.5, 2.0, 2.0)])
def test_stencil_equals_normal_equations_of_the_rows(use_boundary, weights):
    depth, normals, boundary, k = _random_inputs()
    b = boundary if use_boundary else None
    system = assemble_stencil(depth, normals, b, k, weights)
    a, rhs = assemble_rows(depth, normals, b, k, weights)
    ata = (a.T @ a).toarray()
    assert np.abs(system.to_csr().toarray() - ata).max() <= 1e-12 * np.abs(ata).max()
    np.testing.assert_allclose(system.rhs.ravel(), a.T @ rhs, rtol=1e-12)


def test_rows_have_depth2depth_counts_and_weights():
    depth, normals, boundary, k = _random_inputs(seed=1, h=5, w=6)
    a, rhs = assemble_rows(depth, normals, None, k)
    observed = int((depth > 0).sum())
    edges_twice = 2 * (5 * 5 + 4 * 6)  # every 4-neighbour pair, once from each end
    facing = int((normals[..., 2] < 0).sum())
    degree = np.full((5, 6), 4)
    degree[:, [0, -1]] -= 1
    degree[[0, -1], :] -= 1
    normal_rows = int(degree[normals[..., 2] < 0].sum())
    assert a.shape == (observed + edges_twice + normal_rows, 30)
    assert facing < 30
    # data rows carry lambda_D = 1000 on the observed depth
    np.testing.assert_allclose(rhs[:observed], 1000.0 * depth[depth > 0])


def test_planar_truth_zeroes_the_normal_rows():
    k = Intrinsics(20, 15, 25.0, 25.0, 9.5, 7.0)
    n0 = np.array([0.2, -0.5, -0.8])
    n0 /= np.linalg.norm(n0)
    depth = (-0.6 / (k.rays() @ n0)).astype(np.float64)  # the plane n0 . P = -0.6
    normals = np.broadcast_to(n0, (15, 20, 3)).astype(np.float32)
    a, rhs = assemble_rows(np.zeros_like(depth, dtype=np.float32), normals, None, k,
                           CompletionWeights(smoothness=1e-9))
    residual = a @ depth.ravel() - rhs
    assert np.abs(residual).max() < 1e-6  # only (tiny) smoothness rows are non-zero


def test_stencil_equals_the_rows_with_per_pixel_confidences():
    depth, normals, boundary, k = _random_inputs(seed=3)
    rng = np.random.default_rng(7)
    data_c = rng.random(depth.shape).astype(np.float32)
    data_c[rng.random(depth.shape) < 0.2] = 0.0  # dropped rows
    normal_c = rng.random(depth.shape).astype(np.float32)
    system = assemble_stencil(depth, normals, boundary, k, CompletionWeights(), data_c, normal_c)
    a, rhs = assemble_rows(depth, normals, boundary, k, CompletionWeights(), data_c, normal_c)
    ata = (a.T @ a).toarray()
    assert np.abs(system.to_csr().toarray() - ata).max() <= 1e-12 * np.abs(ata).max()
    np.testing.assert_allclose(system.rhs.ravel(), a.T @ rhs, rtol=1e-12)
    # a dropped pixel has no data row: the same system as no raw depth there
    unobserved = np.where(data_c > 0, depth, 0.0).astype(np.float32)
    same = assemble_stencil(unobserved, normals, boundary, k, CompletionWeights(), np.where(data_c > 0, data_c, 1.0),
                            normal_c)
    np.testing.assert_array_equal(same.diag, system.diag)
    np.testing.assert_array_equal(same.rhs, system.rhs)


def test_data_confidence_moves_the_minimiser_as_the_energy_says():
    """Two observed pixels a, b (no normal rows: the normals face away) joined by the smoothness
    edge, written twice: E = (l_D c_a)^2 (x_a - a)^2 + (l_D c_b)^2 (x_b - b)^2 + 2 l_S^2 (x_a - x_b)^2.
    Its minimiser solves [[p + s, -s], [-s, q + s]] x = [p a, q b] with p = (l_D c_a)^2,
    q = (l_D c_b)^2, s = 2 l_S^2; a low confidence on b pulls x_b towards a."""
    from specdepth.depth.complete import complete_depth

    k = Intrinsics(2, 1, 100.0, 100.0, 0.5, 0.0)
    depth = np.array([[1.0, 2.0]], np.float32)
    normals = np.zeros((1, 2, 3), np.float32)
    normals[..., 2] = 1.0  # facing away: no normal rows
    w = CompletionWeights(data=10.0, smoothness=3.0)
    for c_b in (1.0, 0.1, 0.01):
        p, q, s = (w.data * 1.0) ** 2, (w.data * c_b) ** 2, 2 * w.smoothness**2
        expected = np.linalg.solve([[p + s, -s], [-s, q + s]], [p * 1.0, q * 2.0])
        conf = np.array([[1.0, c_b]], np.float32)
        got = complete_depth(depth, normals, None, k, w, method="direct", data_confidence=conf).depth[0]
        np.testing.assert_allclose(got, expected, rtol=1e-5)
    # c_b = 1: both stay near their raw depth; c_b = 0.01: b is pulled almost all the way to a
    assert expected[1] < 1.05
    full = complete_depth(depth, normals, None, k, w, method="direct").depth[0]
    assert full[1] > 1.7


def test_normal_confidence_zero_removes_the_normal_rows():
    depth, normals, boundary, k = _random_inputs(seed=4)
    off = assemble_stencil(depth, normals, boundary, k, CompletionWeights(),
                           normal_confidence=np.zeros(depth.shape, np.float32))
    facing_away = normals.copy()
    facing_away[..., 2] = np.abs(facing_away[..., 2])
    none = assemble_stencil(depth, facing_away, boundary, k)
    np.testing.assert_allclose(off.diag, none.diag)
    np.testing.assert_allclose(off.east, none.east)


def test_confidences_out_of_range_are_rejected():
    depth, normals, boundary, k = _random_inputs(seed=5)
    with pytest.raises(ValueError, match="data_confidence must be in"):
        assemble_stencil(depth, normals, boundary, k, data_confidence=np.full(depth.shape, 1.5, np.float32))
    with pytest.raises(ValueError, match="normal_confidence must be"):
        assemble_stencil(depth, normals, boundary, k, normal_confidence=np.ones((2, 2), np.float32))
