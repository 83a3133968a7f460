"""Depth map -> 3-D points in the camera frame (OpenCV: x right, y down, z forward; metres).

A pixel (u, v) with planar depth z back-projects to z * ((u - cx) / fx, (v - cy) / fy, 1),
the same ray as :meth:`specdepth.camera.Intrinsics.rays`.
"""

from __future__ import annotations

import numpy as np

from specdepth.camera import Intrinsics


def check_depth(depth: np.ndarray, intrinsics: Intrinsics, name: str = "depth") -> np.ndarray:
    """``depth`` as float32 (H, W); ValueError when its shape is not the camera's (H, W)."""
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.shape != intrinsics.shape:
        raise ValueError(
            f"{name} must have shape (H, W) = {intrinsics.shape} to match the intrinsics "
            f"({intrinsics.width}x{intrinsics.height}), got {depth.shape}"
        )
    return depth.astype(np.float32, copy=False)


def backproject(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points of every pixel.

    Args:
        depth: (H, W) planar depth in metres; 0 = no depth (gives the point (0, 0, 0)).
        intrinsics: the camera of ``depth`` (H, W must match).

    Returns:
        float32 (H, W, 3) points in metres, OpenCV camera frame.
    """
    depth = check_depth(depth, intrinsics)
    # Broadcast two 1-D ray components instead of building the (H, W, 3) float64 ray image.
    x = ((np.arange(intrinsics.width, dtype=np.float64) - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    y = ((np.arange(intrinsics.height, dtype=np.float64) - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    points = np.empty(depth.shape + (3,), dtype=np.float32)
    np.multiply(depth, x[None, :], out=points[..., 0])
    np.multiply(depth, y[:, None], out=points[..., 1])
    points[..., 2] = depth
    return points


def point_cloud(
    depth: np.ndarray, intrinsics: Intrinsics, color: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (and their colours) of the pixels that have depth (finite and > 0).

    Args:
        depth: (H, W) planar depth in metres.
        intrinsics: the camera of ``depth``.
        color: optional uint8 (H, W, 3) image registered to ``depth``.

    Returns:
        (points float32 (N, 3) metres, colors uint8 (N, 3) or None), in row-major pixel order.
    """
    depth = check_depth(depth, intrinsics)
    if color is not None:
        color = np.asarray(color)
        if color.shape != intrinsics.shape + (3,):
            raise ValueError(f"color must have shape {intrinsics.shape + (3,)} to match depth, got {color.shape}")
    has_depth = np.isfinite(depth) & (depth > 0)
    points = backproject(np.where(has_depth, depth, 0), intrinsics)[has_depth]
    colors = None if color is None else np.ascontiguousarray(color[has_depth]).astype(np.uint8, copy=False)
    return points, colors
