"""One RGB-D frame as it comes from a recording or a camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from specdepth.camera import Intrinsics


@dataclass
class RGBDFrame:
    """Colour and depth of one instant.

    color: uint8 (Hc, Wc, 3) RGB.
    depth: float32 (H, W) planar depth in metres, 0 = no depth.
    intrinsics: the camera of ``depth`` (H, W). When depth is aligned to colour these are the
        colour camera's and Hc, Wc = H, W; otherwise the depth camera's, and colour keeps its own
        resolution and viewpoint.
    depth_scale: metres per raw depth unit of the source (0.001 for a D435 by default).
    index: position of the frame in the recording / stream, from 0 (warm-up frames counted).
    timestamp_ms: the depth frame's timestamp in milliseconds, in the source's clock.
    """

    color: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    depth_scale: float
    index: int
    timestamp_ms: float

    def __post_init__(self) -> None:
        if self.color.dtype != np.uint8 or self.color.ndim != 3 or self.color.shape[2] != 3:
            raise ValueError(f"color must be uint8 (H, W, 3), got {self.color.dtype} {self.color.shape}")
        if self.depth.dtype != np.float32 or self.depth.ndim != 2:
            raise ValueError(f"depth must be float32 (H, W), got {self.depth.dtype} {self.depth.shape}")
        if self.depth.shape != self.intrinsics.shape:
            raise ValueError(f"depth {self.depth.shape} does not match the intrinsics' {self.intrinsics.shape}")

