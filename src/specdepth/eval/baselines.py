"""What a user would otherwise do with a raw depth map: the classic hole fillers the pipeline is
compared with. Each takes raw depth (H, W) in metres, 0 = no depth, keeps every raw value as it
is (right or wrong: none of them knows which depth is wrong) and fills every hole; each returns
float32 (H, W) metres.

- :func:`telea_fill`: OpenCV's fast-marching inpainting (Telea 2004, [T04]; as [LGL12]) on
  uint16 millimetres (``cv2.inpaint`` on float32 metres returns garbage on OpenCV 4.11 here,
  DESIGN.md).
- :func:`nearest_fill`: each hole takes the depth of the nearest pixel with depth
  (:func:`specdepth.truth.fill_nearest`, exact Euclidean distance).
- :func:`joint_bilateral_fill`: colour-guided propagation, ``radius_px`` pixels a pass: a hole
  pixel on the front takes the mean of the known depths within ``radius_px``, weighted by a
  spatial Gaussian and a Gaussian of the CIELAB colour difference (a joint bilateral filter on
  known pixels, as Kopf et al.'s upsampling); one whose known neighbours all differ in colour
  waits a pass, so depth spreads along surfaces of one colour, not across colour edges.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from specdepth.truth import as_depth, fill_nearest

TELEA_RADIUS_PX = 5.0
JBF_RADIUS_PX = 3
JBF_SIGMA_SPACE_PX = 2.0
JBF_SIGMA_COLOR = 10.0  # CIELAB units (L in 0..100)
JBF_MIN_SIMILARITY = 0.1


def telea_fill(depth: np.ndarray, radius_px: float = TELEA_RADIUS_PX) -> np.ndarray:
    """OpenCV Telea inpainting of the holes (depth == 0), in uint16 millimetres (depths beyond
    65.535 m are clipped). ``radius_px``: the inpainting neighbourhood. float32 (H, W) metres."""
    z = as_depth(depth)
    holes = z == 0
    if not holes.any() or holes.all():
        return z.astype(np.float32)
    mm = np.clip(np.rint(z * 1000.0), 0, 65535).astype(np.uint16)
    filled = cv2.inpaint(mm, holes.astype(np.uint8), float(radius_px), cv2.INPAINT_TELEA)
    out = np.where(holes, filled.astype(np.float64) / 1000.0, z)  # raw pixels keep their exact value
    return out.astype(np.float32)


def nearest_fill(depth: np.ndarray) -> np.ndarray:
    """Each hole takes the depth of the nearest pixel with depth; float32 (H, W) metres."""
    return fill_nearest(as_depth(depth)).astype(np.float32)


def _disc_offsets(radius_px: int) -> list[tuple[int, int]]:
    r = int(radius_px)
    return [(dy, dx) for dy in range(-r, r + 1) for dx in range(-r, r + 1) if dy * dy + dx * dx <= r * r]


def joint_bilateral_fill(depth: np.ndarray, color: np.ndarray, radius_px: int = JBF_RADIUS_PX,
                         sigma_space_px: float = JBF_SIGMA_SPACE_PX, sigma_color: float = JBF_SIGMA_COLOR,
                         min_similarity: float = JBF_MIN_SIMILARITY) -> np.ndarray:
    """Colour-guided hole filling (see the module docstring).

    A front pixel is filled in a pass only when its known neighbours look like it: their mean
    colour weight (weighted by the spatial Gaussian) is at least ``min_similarity``; otherwise it
    waits for depth of its own colour to arrive. When no front pixel qualifies, the whole front
    is filled, so every pass makes progress.

    Args:
        depth: (H, W) metres, 0 = hole.
        color: uint8 (H, W, 3) RGB aligned with ``depth``: the guide.
        radius_px: window radius (pixels) and growth per pass.
        sigma_space_px: spatial Gaussian sigma, pixels.
        sigma_color: colour Gaussian sigma, CIELAB units.
        min_similarity: in [0, 1], see above.

    Returns:
        float32 (H, W) metres: raw depth where it was given, every hole filled (all zeros when
        ``depth`` has no depth at all).
    """
    z = as_depth(depth)
    if color.shape[:2] != z.shape or color.ndim != 3 or color.dtype != np.uint8:
        raise ValueError(f"color must be uint8 (H, W, 3) of the depth's size {z.shape}, got {color.dtype} {color.shape}")
    known = z > 0
    if known.all() or not known.any():
        return z.astype(np.float32)
    h, w = z.shape
    lab = cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2LAB).astype(np.float32)
    lab *= np.array([100.0 / 255.0, 1.0, 1.0], dtype=np.float32)  # 8-bit L is scaled to 0..255
    offsets = _disc_offsets(radius_px)
    space_w = {o: np.exp(-(o[0] ** 2 + o[1] ** 2) / (2.0 * sigma_space_px**2)) for o in offsets}
    disc = np.zeros((2 * radius_px + 1,) * 2, dtype=bool)
    for dy, dx in offsets:
        disc[dy + radius_px, dx + radius_px] = True
    while not known.all():
        front = ~known & ndimage.binary_dilation(known, structure=disc)
        ys, xs = np.nonzero(front)
        acc = np.zeros(ys.size)
        total = np.zeros(ys.size)
        spatial = np.zeros(ys.size)
        guide = lab[ys, xs]
        for dy, dx in offsets:
            yy, xx = ys + dy, xs + dx
            inside = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
            yy, xx = np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)
            ok = inside & known[yy, xx]
            diff = lab[yy, xx] - guide
            weight = space_w[(dy, dx)] * np.exp(-np.einsum("ij,ij->i", diff, diff) / (2.0 * sigma_color**2))
            weight = np.where(ok, weight + 1e-30, 0.0)  # a known neighbour always counts a little
            acc += weight * z[yy, xx]
            total += weight
            spatial += np.where(ok, space_w[(dy, dx)], 0.0)
        ready = total >= min_similarity * spatial
        if not ready.any():
            ready[:] = True
        ys, xs = ys[ready], xs[ready]
        z[ys, xs] = acc[ready] / total[ready]  # every front pixel has a known neighbour in its disc
        known[ys, xs] = True
    return z.astype(np.float32)
