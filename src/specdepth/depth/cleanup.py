"""Incorrect depth pixel removal (thesis III.4), before depth completion.

Three steps, in this order, each switchable:

1. ``boundary``: remove depth on predicted depth boundaries. The boundary-probability map is
   binarised with Otsu's threshold (on the map scaled to uint8 0..255), or a fixed threshold.
2. ``normal_angle``: remove depth whose own normals (from the boundary-cleaned depth) disagree
   with the normals predicted from colour by more than 30 degrees: specular surfaces often get a
   wrong but smooth depth whose orientation betrays it. Pixels where either normal is missing
   are left alone.
3. ``opening``: morphological opening of the has-depth mask with a 5x5 disc removes the specks
   and thin slivers of depth the first two steps left behind.

Removed pixels get depth 0, the project's "no depth".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from specdepth.camera import Intrinsics
from specdepth.geometry.backproject import check_depth
from specdepth.geometry.normals import normals_from_depth

STEPS = ("boundary", "normal_angle", "opening")


@dataclass(frozen=True)
class CleanupConfig:
    """Settings of :func:`remove_wrong_depth` (thesis III.4 values by default).

    boundary_threshold: probability in [0, 1] above which a pixel is a boundary; None = Otsu's
    threshold of the map. max_normal_angle_deg: largest tolerated angle (degrees) between depth
    and predicted normals. opening_diameter_px: size of the elliptical structuring element.
    """

    remove_boundaries: bool = True
    boundary_threshold: float | None = None
    remove_normal_disagreement: bool = True
    max_normal_angle_deg: float = 30.0
    opening: bool = True
    opening_diameter_px: int = 5

    def __post_init__(self) -> None:
        if self.boundary_threshold is not None and not 0.0 <= self.boundary_threshold <= 1.0:
            raise ValueError(f"boundary_threshold must be in [0, 1] or None, got {self.boundary_threshold}")
        if not 0.0 < self.max_normal_angle_deg < 180.0:
            raise ValueError(f"max_normal_angle_deg must be in (0, 180), got {self.max_normal_angle_deg}")
        if int(self.opening_diameter_px) != self.opening_diameter_px or self.opening_diameter_px < 1:
            raise ValueError(f"opening_diameter_px must be a positive integer, got {self.opening_diameter_px}")


@dataclass
class CleanupResult:
    """Output of :func:`remove_wrong_depth`.

    depth: float32 (H, W) metres, 0 where removed or missing. removed: step name -> bool (H, W)
    mask of the pixels that step took depth from (all False for a step that is switched off).
    counts: step name -> number of those pixels. boundary_threshold: the probability threshold
    used by the boundary step (Otsu's or the configured one); None when the step is off.
    """

    depth: np.ndarray
    removed: dict[str, np.ndarray] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    boundary_threshold: float | None = None


def otsu_threshold(boundary_prob: np.ndarray) -> float:
    """Otsu's threshold of a probability map, as a probability in [0, 1].

    Computed by OpenCV on the map scaled to uint8 (0..255); a pixel is a boundary when its
    uint8 value is above ``255 * threshold``. A constant map has no two classes: its threshold is
    its own value, so nothing is above it.
    """
    return _otsu_level(_to_uint8(boundary_prob)) / 255.0


def _otsu_level(scaled: np.ndarray) -> int:
    lo, hi = int(scaled.min()), int(scaled.max())
    if lo == hi:
        return hi
    level, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    return int(level)


def _to_uint8(prob: np.ndarray) -> np.ndarray:
    """Probability map -> uint8 0..255, rounded; NaN counts as 0 ("not a boundary") and values
    outside [0, 1] are clipped."""
    scaled = np.asarray(prob, dtype=np.float32) * np.float32(255)
    np.clip(scaled, 0, 255, out=scaled)  # NaN stays NaN here
    scaled[np.isnan(scaled)] = 0
    return np.rint(scaled, out=scaled).astype(np.uint8)


def remove_wrong_depth(
    depth: np.ndarray,
    predicted_normals: np.ndarray | None,
    boundary_prob: np.ndarray | None,
    intrinsics: Intrinsics,
    config: CleanupConfig = CleanupConfig(),
) -> CleanupResult:
    """Remove boundary, normal-inconsistent and speckle depth (thesis III.4).

    Args:
        depth: (H, W) raw depth in metres, 0 (or non-finite, or negative) = no depth.
        predicted_normals: (H, W, 3) camera-frame normals predicted from colour, facing the
            camera; zero or non-finite vectors mean "no prediction". May be None when the normal
            step is off.
        boundary_prob: (H, W) boundary probability in [0, 1]. May be None when the boundary
            step is off.
        intrinsics: the camera of ``depth``.
        config: which steps run, and their parameters.

    Returns:
        :class:`CleanupResult` with the cleaned depth and what each step removed.
    """
    depth = check_depth(depth, intrinsics)
    shape = intrinsics.shape
    if config.remove_normal_disagreement:
        if predicted_normals is None:
            raise ValueError("predicted_normals is needed when remove_normal_disagreement is on")
        predicted_normals = np.asarray(predicted_normals)
        if predicted_normals.shape != shape + (3,):
            raise ValueError(f"predicted_normals must have shape {shape + (3,)} to match depth, got {predicted_normals.shape}")
    if config.remove_boundaries:
        if boundary_prob is None:
            raise ValueError("boundary_prob is needed when remove_boundaries is on")
        boundary_prob = np.asarray(boundary_prob)
        if boundary_prob.shape != shape:
            raise ValueError(f"boundary_prob must have shape {shape} to match depth, got {boundary_prob.shape}")

    out = depth.copy()
    out[~(np.isfinite(depth) & (depth > 0))] = 0  # NaN, inf and negative values: no depth
    removed = {step: np.zeros(shape, dtype=bool) for step in STEPS}
    threshold = None

    if config.remove_boundaries:
        if config.boundary_threshold is None:
            # Compare on the same uint8 scale as Otsu's level was found on.
            scaled = _to_uint8(boundary_prob)
            level = _otsu_level(scaled)
            threshold = level / 255.0
            boundary = scaled > level
        else:
            threshold = float(config.boundary_threshold)
            boundary = boundary_prob > threshold  # NaN compares False: not a boundary
        removed["boundary"] = boundary & (out > 0)
        out[removed["boundary"]] = 0

    if config.remove_normal_disagreement:
        normals, has_normal = normals_from_depth(out, intrinsics)
        pred = predicted_normals.astype(np.float32, copy=False)
        # Per-component planes: cheaper than einsum over (H, W, 3).
        dot = normals[..., 0] * pred[..., 0] + normals[..., 1] * pred[..., 1] + normals[..., 2] * pred[..., 2]
        length = np.sqrt(pred[..., 0] ** 2 + pred[..., 1] ** 2 + pred[..., 2] ** 2)
        has_pred = np.isfinite(length) & (length > 1e-6)  # NaN/inf or zero: no prediction
        # angle > max  <=>  n . p < cos(max) |p|  (n is unit)
        cos_max = np.float32(math.cos(math.radians(config.max_normal_angle_deg)))
        removed["normal_angle"] = has_normal & has_pred & (dot < cos_max * length)
        out[removed["normal_angle"]] = 0

    if config.opening:
        d = int(config.opening_diameter_px)
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))
        has_depth = (out > 0).astype(np.uint8)
        # OpenCV's default border leaves the image edge alone (it neither erodes nor dilates).
        opened = cv2.morphologyEx(has_depth, cv2.MORPH_OPEN, disc)
        removed["opening"] = (has_depth > 0) & (opened == 0)
        out[removed["opening"]] = 0

    counts = {step: int(mask.sum()) for step, mask in removed.items()}
    return CleanupResult(depth=out, removed=removed, counts=counts, boundary_threshold=threshold)
