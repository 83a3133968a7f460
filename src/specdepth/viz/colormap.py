"""Depth to colour with an explicit, shareable range (pixels without depth are black)."""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps

DEFAULT_CMAP = "turbo"


def depth_range(*depths: np.ndarray, percentiles: tuple[float, float] = (1.0, 99.0)) -> tuple[float, float]:
    """One (near, far) range in metres covering the valid pixels of all ``depths``, robust to
    outliers; used so every panel of a figure shares one colour scale."""
    values = np.concatenate([d[d > 0].ravel() for d in depths if d is not None])
    if values.size == 0:
        return 0.0, 1.0
    near, far = np.percentile(values, percentiles)
    if far - near < 1e-3:
        near, far = near - 0.01, far + 0.01
    return float(near), float(far)


def colorize_depth(depth: np.ndarray, near: float, far: float, cmap: str = DEFAULT_CMAP) -> np.ndarray:
    """uint8 (H, W, 3) RGB: depth (H, W) metres mapped linearly from ``near`` to ``far``
    through ``cmap``; pixels with no depth (0) are black."""
    t = np.clip((depth - near) / max(far - near, 1e-9), 0.0, 1.0)
    rgb = (colormaps[cmap](t)[..., :3] * 255.0 + 0.5).astype(np.uint8)
    rgb[~(depth > 0)] = 0
    return rgb
