"""Surface normals of a depth map, robust at holes and depth discontinuities.

Each pixel's tangents come from back-projected neighbours along the image axes: the central
difference where both neighbours are depth-continuous with the centre, the one-sided difference on
the continuous side where only one is, and no normal where neither is. Continuity means both have
depth and |z_neighbour - z| <= max_relative_jump * z, so a normal never mixes two surfaces. The
normal is cross(dP/du, dP/dv), normalised and turned towards the camera.

It is computed on (H, W) planes rather than on back-projected points: with P = z * r, a
difference along u is alpha_u * r + beta_u * (1 / fx, 0, 0) (alpha_u = z+ - z-,
beta_u = s+ z+ + s- z-, s = 1 where that neighbour is used; same along v), and the cross product
of the two, scaled by fx fy / (beta_u beta_v) > 0 and negated, is exactly
n ~ (fx g_u, fy g_v, -(1 + (u - cx) g_u + (v - cy) g_v)) with g = alpha / beta, and n . r = -1:
it faces the camera. The same normal, cheaper (derivation and cost: docs/depth/notes.md).
"""

from __future__ import annotations

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.geometry.backproject import check_depth

STRIP_PIXELS = 32768


def _slope(z: np.ndarray, has: np.ndarray, kz: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """g = alpha / beta along one image axis (0 = v/rows, 1 = u/columns), float32 (H, W), and
    whether the pixel had a depth-continuous neighbour on that axis, bool (H, W).

    ``kz`` is max_relative_jump * z: the largest step that stays on the centre pixel's surface.
    """
    lo = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1), slice(None))
    hi = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
    step = z[hi] - z[lo]
    jump = np.abs(step)
    both = has[hi] & has[lo]
    # The step is judged from each end with that end's own depth as the centre.
    next_ok = both & (jump <= kz[lo])  # pixel lo may use its next neighbour
    prev_ok = both & (jump <= kz[hi])  # pixel hi may use its previous neighbour
    # alpha = s+ (z+ - z) + s- (z - z-), beta = s+ z+ + s- z-; bool factors rather than
    # np.where, which is much slower on scattered masks (docs/depth/notes.md).
    alpha = np.zeros_like(z)
    beta = np.zeros_like(z)
    ok = np.zeros(z.shape, dtype=bool)
    np.multiply(step, next_ok, out=alpha[lo])
    alpha[hi] += step * prev_ok
    np.multiply(z[hi], next_ok, out=beta[lo])
    beta[hi] += z[lo] * prev_ok
    ok[lo] = next_ok
    ok[hi] |= prev_ok
    beta += ~ok  # beta is 0 exactly where no neighbour is usable, and alpha is 0 there too
    alpha /= beta
    return alpha, ok


def normals_from_depth(
    depth: np.ndarray, intrinsics: Intrinsics, max_relative_jump: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame unit normals of a depth map, pointing towards the camera (n . ray < 0).

    Args:
        depth: (H, W) planar depth in metres; 0 (or non-finite) = no depth.
        intrinsics: the camera of ``depth``.
        max_relative_jump: neighbours whose depth differs from the centre's by more than this
            fraction of the centre's depth are on another surface and are not used.

    Returns:
        (normals float32 (H, W, 3), valid bool (H, W)); invalid pixels (no depth, or no
        depth-continuous neighbour along u or along v) have normal (0, 0, 0).
    """
    if not max_relative_jump > 0:
        raise ValueError(f"max_relative_jump must be positive, got {max_relative_jump}")
    z = check_depth(depth, intrinsics)
    has = np.isfinite(z) & (z > 0)
    if not has.all():
        z = np.where(has, z, np.float32(0))
    kz = np.float32(max_relative_jump) * z
    normals = np.empty(z.shape + (3,), dtype=np.float32)
    valid = np.empty(z.shape, dtype=bool)
    u = (np.arange(intrinsics.width, dtype=np.float32) - np.float32(intrinsics.cx))[None, :]
    v = (np.arange(intrinsics.height, dtype=np.float32) - np.float32(intrinsics.cy))[:, None]
    fx, fy = np.float32(intrinsics.fx), np.float32(intrinsics.fy)
    # Strips of about 32k pixels (plus a one-row halo for the v differences) keep the ~40
    # temporaries in cache (faster than whole-image passes: docs/depth/notes.md).
    height = z.shape[0]
    rows = max(8, STRIP_PIXELS // z.shape[1])
    for r0 in range(0, height, rows):
        r1 = min(r0 + rows, height)
        a, b = max(r0 - 1, 0), min(r1 + 1, height)
        inner = slice(r0 - a, r1 - a)
        g_u, ok_u = _slope(z[r0:r1], has[r0:r1], kz[r0:r1], 1)
        g_v, ok_v = _slope(z[a:b], has[a:b], kz[a:b], 0)
        g_v, ok_v = g_v[inner], ok_v[inner]
        ok = has[r0:r1] & ok_u & ok_v
        nx = fx * g_u
        ny = fy * g_v
        nz = -(1 + u * g_u + v[r0:r1] * g_v)
        # |n| >= |n . r| / |r| = 1 / |r| > 0, so the division is always safe.
        inv = ok / np.sqrt(nx * nx + ny * ny + nz * nz)
        out = normals[r0:r1]
        np.multiply(nx, inv, out=out[..., 0])
        np.multiply(ny, inv, out=out[..., 1])
        np.multiply(nz, inv, out=out[..., 2])
        valid[r0:r1] = ok
    return normals, valid
