"""Move a depth map to another viewpoint of the same orientation (a stereo rig's cameras and
projector share their axes), with a z-buffer; and test what another viewpoint can see.

Each source pixel is splatted as its footprint: the square it covers in the target image
(side fx_dst / fx_src · z_src / z_dst pixels, at least the nearest pixel), so up-sampling and
near surfaces leave no pinholes. This is what RealSense's own depth-to-colour alignment does
with pixel corners. Units: metres; frames: OpenCV axes.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from specdepth.camera import Intrinsics

_OPTS = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)


@nb.njit(**_OPTS)
def _to_target(u, v, z, sfx, sfy, scx, scy, ox, oy, oz, dfx, dfy, dcx, dcy):
    """Source pixel (u, v) at depth z -> (depth, u, v) in the target camera (depth <= 1e-6:
    behind it)."""
    zt = z - oz
    if zt <= 1e-6:
        return zt, 0.0, 0.0
    return zt, dfx * ((u - scx) / sfx * z - ox) / zt + dcx, dfy * ((v - scy) / sfy * z - oy) / zt + dcy


@nb.njit(**_OPTS)
def _splat(depth, sfx, sfy, scx, scy, ox, oy, oz, dfx, dfy, dcx, dcy, out):
    h, w = depth.shape
    dh, dw = out.shape
    for v in range(h):
        for u in range(w):
            z = depth[v, u]
            if z <= 0.0:
                continue
            zt, ut, vt = _to_target(u, v, z, sfx, sfy, scx, scy, ox, oy, oz, dfx, dfy, dcx, dcy)
            if zt <= 1e-6:
                continue
            hx = 0.5 * dfx / sfx * z / zt
            hy = 0.5 * dfy / sfy * z / zt
            u0 = max(int(np.ceil(ut - hx)), 0)
            u1 = min(int(np.floor(ut + hx)), dw - 1)
            v0 = max(int(np.ceil(vt - hy)), 0)
            v1 = min(int(np.floor(vt + hy)), dh - 1)
            if u0 > u1 or v0 > v1:  # footprint between pixel centres: take the nearest
                u0 = u1 = int(np.floor(ut + 0.5))
                v0 = v1 = int(np.floor(vt + 0.5))
                if u0 < 0 or u0 >= dw or v0 < 0 or v0 >= dh:
                    continue
            for vv in range(v0, v1 + 1):
                for uu in range(u0, u1 + 1):
                    if out[vv, uu] == 0.0 or zt < out[vv, uu]:
                        out[vv, uu] = zt


@nb.njit(**_OPTS)
def _visible(depth, sfx, sfy, scx, scy, ox, oy, oz, dfx, dfy, dcx, dcy, zbuf, rel_tol, abs_tol, out):
    h, w = depth.shape
    dh, dw = zbuf.shape
    for v in range(h):
        for u in range(w):
            z = depth[v, u]
            out[v, u] = False
            if z <= 0.0:
                continue
            zt, uf, vf = _to_target(u, v, z, sfx, sfy, scx, scy, ox, oy, oz, dfx, dfy, dcx, dcy)
            if zt <= 1e-6:
                continue
            ut = int(np.floor(uf + 0.5))
            vt = int(np.floor(vf + 0.5))
            if ut < 0 or ut >= dw or vt < 0 or vt >= dh:
                continue
            front = zbuf[vt, ut]
            out[v, u] = front > 0.0 and zt <= front * (1.0 + rel_tol) + abs_tol


def _args(k: Intrinsics):
    return float(k.fx), float(k.fy), float(k.cx), float(k.cy)


def warp_depth(depth: np.ndarray, source: Intrinsics, target: Intrinsics, target_origin_m) -> np.ndarray:
    """``depth`` seen from another camera with the same axes.

    Args:
        depth: float32 (H, W) planar depth of the source camera, metres, 0 = none.
        source: intrinsics of ``depth``.
        target: intrinsics of the new camera.
        target_origin_m: (3,) the new camera's centre in the source frame, metres.

    Returns:
        float32 (target.height, target.width) planar depth in the target frame, 0 = nothing
        lands there; where several surfaces land, the nearest.
    """
    out = np.zeros(target.shape, dtype=np.float32)
    o = np.asarray(target_origin_m, dtype=np.float64)
    _splat(np.ascontiguousarray(depth, dtype=np.float32), *_args(source), o[0], o[1], o[2], *_args(target), out)
    return out


def visible_from(depth: np.ndarray, source: Intrinsics, viewer: Intrinsics, viewer_origin_m,
                 rel_tol: float = 0.01, abs_tol_m: float = 0.002) -> np.ndarray:
    """bool (H, W): which source pixels' surface points a viewer (a camera, or a projector
    modelled as one) at ``viewer_origin_m`` (source frame, same axes) sees: inside its image
    and not behind another surface by more than ``rel_tol`` · z + ``abs_tol_m``."""
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    zbuf = warp_depth(depth, source, viewer, viewer_origin_m)
    out = np.zeros(depth.shape, dtype=np.bool_)
    o = np.asarray(viewer_origin_m, dtype=np.float64)
    _visible(depth, *_args(source), o[0], o[1], o[2], *_args(viewer), zbuf, float(rel_tol), float(abs_tol_m), out)
    return out
