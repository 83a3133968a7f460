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
