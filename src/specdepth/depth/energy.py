"""Zhang & Funkhouser's depth-completion energy (thesis II.4, released ``depth2depth``).

One unknown per pixel, the planar depth d (metres). The released solver writes one
least-squares row per equation; the weights multiply residuals, so they act squared:

- data, for each observed pixel p:               lambda_D * c_p * (d_p - d0_p)
- smoothness, for each pixel p and 4-neighbour q (every edge twice): lambda_S * (d_q - d_p)
- normal, for each pixel p whose normal faces the camera (n_z < 0 in the OpenCV frame) and
  each 4-neighbour q:                             w_p * <P_q - P_p, N_p>
  with P = d * ray (ray = ((u - cx)/fx, (v - cy)/fy, 1)), tangent vectors not normalised (so the
  row is linear in depth), and w_p = lambda_N * fx * g_p * B_p, B_p = (1 - boundary_p) ** 3 by
  default (ClearGrasp's weighting of the boundary probability).

c_p (``data_confidence``, how far the raw depth is trusted) and g_p (``normal_confidence``, how
far the predicted normal is) are per-pixel factors in [0, 1], 1 when not given (depth2depth's
energy); c_p = 0 drops the pixel's data row. The energy stays quadratic in d.

``assemble_rows`` builds the tall A row by row as depth2depth does: it is the definition.
``assemble_stencil`` builds A^T A d = A^T b directly as a 5-point stencil (far cheaper), tested against it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import scipy.sparse as sp

from specdepth.camera import Intrinsics


@dataclass(frozen=True)
class CompletionWeights:
    """Weights of the energy, with depth2depth's meaning (they multiply residuals).

    data: lambda_D (per metre of depth error), smoothness: lambda_S, normal: lambda_N,
    boundary_exponent: k in B = (1 - boundary_probability) ** k.
    """

    data: float = 1000.0
    smoothness: float = 0.001
    normal: float = 1.0
    boundary_exponent: float = 3.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class StencilSystem:
    """Symmetric 5-point system A x = b on an H x W grid, all float64.

    diag (H, W); east (H, W): coupling of (v, u) with (v, u+1), last column 0;
    south (H, W): coupling of (v, u) with (v+1, u), last row 0; rhs (H, W).
    """

    diag: np.ndarray
    east: np.ndarray
    south: np.ndarray
    rhs: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.diag.shape

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """A @ x for x of shape (H, W) (numpy; the solver has a compiled twin)."""
        y = self.diag * x
        y[:, :-1] += self.east[:, :-1] * x[:, 1:]
        y[:, 1:] += self.east[:, :-1] * x[:, :-1]
        y[:-1, :] += self.south[:-1, :] * x[1:, :]
        y[1:, :] += self.south[:-1, :] * x[:-1, :]
        return y

    def to_csr(self) -> sp.csr_matrix:
        """The same matrix as scipy CSR, for the exact direct solve."""
        h, w = self.shape
        n = h * w
        idx = np.arange(n).reshape(h, w)
        rows = [idx.ravel(), idx[:, :-1].ravel(), idx[:, 1:].ravel(), idx[:-1, :].ravel(), idx[1:, :].ravel()]
        cols = [idx.ravel(), idx[:, 1:].ravel(), idx[:, :-1].ravel(), idx[1:, :].ravel(), idx[:-1, :].ravel()]
        vals = [self.diag.ravel(), self.east[:, :-1].ravel(), self.east[:, :-1].ravel(),
                self.south[:-1, :].ravel(), self.south[:-1, :].ravel()]
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _normal_weights(normals: np.ndarray, boundary: np.ndarray | None, intrinsics: Intrinsics,
                    weights: CompletionWeights, normal_confidence: np.ndarray | None = None) -> np.ndarray:
    """w_p = lambda_N * fx * g_p * (1 - boundary_p)^k, 0 where the normal does not face the camera."""
    w = np.full(normals.shape[:2], weights.normal * intrinsics.fx, dtype=np.float64)
    if normal_confidence is not None:
        w *= normal_confidence.astype(np.float32).astype(np.float64)  # as the kernel sees it
    if boundary is not None:
        w *= np.clip(1.0 - boundary.astype(np.float64), 0.0, 1.0) ** weights.boundary_exponent
    w[~(normals[..., 2] < 0)] = 0.0  # depth2depth skips normals not facing the camera
    return w


def _ray_dots(normals: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, ...]:
    """a_p = ray_p . N_p and the neighbour terms ray_q . N_p for q = east, west, south, north.

    Neighbour rays differ from ray_p by (1/fx, 0, 0) or (0, 1/fy, 0), hence the shifts."""
    n = normals.astype(np.float64)
    rays = intrinsics.rays()
    a_p = np.einsum("hwc,hwc->hw", rays, n)
    dx, dy = n[..., 0] / intrinsics.fx, n[..., 1] / intrinsics.fy
    return a_p, a_p + dx, a_p - dx, a_p + dy, a_p - dy


def _confidence(values: np.ndarray | None, shape: tuple[int, int], name: str) -> np.ndarray:
    """A per-pixel factor as the kernel takes it: float32 (H, W) in [0, 1] (ones when None)."""
    if values is None:
        return np.ones(shape, dtype=np.float32)
    values = np.asarray(values, dtype=np.float32)
    if values.shape != shape:
        raise ValueError(f"{name} must be {shape}, got {values.shape}")
    if not np.all((values >= 0) & (values <= 1)):  # NaN fails too
        raise ValueError(f"{name} must be in [0, 1] everywhere")
    return np.ascontiguousarray(values)


def _check_inputs(depth, normals, boundary, intrinsics) -> None:
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    if normals.shape != depth.shape + (3,):
        raise ValueError(f"normals must be {depth.shape + (3,)}, got {normals.shape}")
    if boundary is not None and boundary.shape != depth.shape:
        raise ValueError(f"boundary must be {depth.shape}, got {boundary.shape}")
    if intrinsics.shape != depth.shape:
        raise ValueError(f"intrinsics are for {intrinsics.width}x{intrinsics.height}, depth is "
                         f"{depth.shape[1]}x{depth.shape[0]}: scale them with Intrinsics.scaled()")


def assemble_stencil(depth: np.ndarray, normals: np.ndarray, boundary: np.ndarray | None,
                     intrinsics: Intrinsics, weights: CompletionWeights = CompletionWeights(),
                     data_confidence: np.ndarray | None = None,
                     normal_confidence: np.ndarray | None = None) -> StencilSystem:
    """Normal equations A^T A d = A^T b of the energy, built directly as a 5-point stencil
    (compiled; equal to ``assemble_rows``' A^T A, which the tests check).

    depth: (H, W) metres, 0 = unobserved; normals: (H, W, 3) camera frame; boundary: (H, W)
    probability in [0, 1] or None (no down-weighting); data_confidence, normal_confidence:
    (H, W) factors c_p, g_p in [0, 1] or None (all 1).
    """
    from specdepth.depth import _kernels  # numba compiles on first use; keep imports light

    _check_inputs(depth, normals, boundary, intrinsics)
    shape = depth.shape
    data_conf = _confidence(data_confidence, shape, "data_confidence")
    normal_conf = _confidence(normal_confidence, shape, "normal_confidence")
    diag, east, south, rhs = (np.empty(shape) for _ in range(4))
    _kernels.assemble(
        np.ascontiguousarray(depth, dtype=np.float32), np.ascontiguousarray(normals, dtype=np.float32),
        np.ascontiguousarray(boundary if boundary is not None else np.zeros(shape), dtype=np.float32),
        boundary is not None, data_conf, normal_conf, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy,
        weights.data, weights.smoothness, weights.normal, weights.boundary_exponent, diag, east, south, rhs)
    return StencilSystem(diag=diag, east=east, south=south, rhs=rhs)


def assemble_rows(depth: np.ndarray, normals: np.ndarray, boundary: np.ndarray | None,
                  intrinsics: Intrinsics, weights: CompletionWeights = CompletionWeights(),
                  data_confidence: np.ndarray | None = None, normal_confidence: np.ndarray | None = None
                  ) -> tuple[sp.csr_matrix, np.ndarray]:
    """The tall least-squares system (A, b) with one row per equation, as depth2depth builds it.

    Slow and memory-hungry (it is the formulation the released solver uses); kept as the
    reference the stencil is checked against, and to evaluate the energy ||A d - b||^2.
    """
    _check_inputs(depth, normals, boundary, intrinsics)
    h, wid = depth.shape
    idx = np.arange(h * wid).reshape(h, wid)
    rows, cols, vals, rhs = [], [], [], []
    n_rows = 0

    def add(p: np.ndarray, q: np.ndarray | None, cp: np.ndarray, cq: np.ndarray | None, b: np.ndarray) -> None:
        nonlocal n_rows
        r = np.arange(n_rows, n_rows + p.size)
        rows.append(r); cols.append(p); vals.append(cp)
        if q is not None:
            rows.append(r); cols.append(q); vals.append(cq)
        rhs.append(b)
        n_rows += p.size

    data_w = weights.data * _confidence(data_confidence, depth.shape, "data_confidence").ravel().astype(np.float64)
    observed = (depth.ravel() > 0) & (data_w > 0)
    p_obs = idx.ravel()[observed]
    add(p_obs, None, data_w[observed], None, data_w[observed] * depth.ravel()[observed].astype(np.float64))

    w = _normal_weights(normals, boundary, intrinsics, weights,
                        _confidence(normal_confidence, depth.shape, "normal_confidence"))
    a_p, a_e, a_w, a_s, a_n = _ray_dots(normals, intrinsics)
    shifts = {  # neighbour offset -> (slice of p, slice of q, a_q)
        "east": ((slice(None), slice(0, -1)), (slice(None), slice(1, None)), a_e),
        "west": ((slice(None), slice(1, None)), (slice(None), slice(0, -1)), a_w),
        "south": ((slice(0, -1), slice(None)), (slice(1, None), slice(None)), a_s),
        "north": ((slice(1, None), slice(None)), (slice(0, -1), slice(None)), a_n),
    }
    for sl_p, sl_q, a_q in shifts.values():
        p, q = idx[sl_p].ravel(), idx[sl_q].ravel()
        s = np.full(p.size, weights.smoothness)
        add(p, q, -s, s, np.zeros(p.size))
        wp = w[sl_p].ravel()
        keep = wp != 0
        add(p[keep], q[keep], -(wp * a_p[sl_p].ravel())[keep], (wp * a_q[sl_p].ravel())[keep], np.zeros(int(keep.sum())))
    a = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, h * wid))
    return a, np.concatenate(rhs)
