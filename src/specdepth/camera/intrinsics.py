"""Pinhole intrinsics in the OpenCV convention (x right, y down, z forward; pixel centres at
integer coordinates, the top-left pixel's centre at (0, 0)). Reading and writing them:
:mod:`specdepth.io.intrinsics`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: image size in pixels, focal lengths and principal point in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not all(math.isfinite(v) for v in values) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be finite and positive, got fx={self.fx}, fy={self.fy}")

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the numpy shape of an image from this camera."""
        return (self.height, self.width)

    @property
    def matrix(self) -> np.ndarray:
        """3x3 camera matrix K (float64)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same camera resampled to ``width`` x ``height`` pixels.

        Pixel centres map as u' = (u + 0.5) * sx - 0.5, so cx' = (cx + 0.5) * sx - 0.5.
        """
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def rays(self) -> np.ndarray:
        """Per-pixel ray directions with z = 1: float64 (H, W, 3), ((u-cx)/fx, (v-cy)/fy, 1).

        A pixel with planar depth z back-projects to ``z * rays()[v, u]`` (metres).
        """
        u = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        rays = np.empty((self.height, self.width, 3), dtype=np.float64)
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays

    def to_dict(self) -> dict:
        return asdict(self)
