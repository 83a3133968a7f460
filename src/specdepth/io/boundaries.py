"""Depth-boundary maps: float32 (H, W) in [0, 1], the probability that a pixel lies on a depth
boundary (1 = boundary).

On disk: PNG, 8-bit (/255) or 16-bit (/65535), one channel (or three identical ones); .npy float
in [0, 1] or bool; EXR (the only channel, or Y, or R).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io._readers import collapse_identical_channels, imread_unchanged, load_npy
from specdepth.io.atomic import atomic_write
from specdepth.io.exr import read_exr


def read_boundaries(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Read a boundary map as float32 (H, W) in [0, 1]; ``shape`` = (H, W) it must match, if given.

    Raises InputError naming the file for unknown types, a wrong shape, non-finite or
    out-of-range values.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".png":
        image = collapse_identical_channels(imread_unchanged(path, "a grey PNG"), path, "a single-channel grey PNG")
        prob = image.astype(np.float32) / (65535.0 if image.dtype == np.uint16 else 255.0)
    elif suffix == ".npy":
        prob = load_npy(path)
        if prob.dtype.kind not in "biuf":
            raise InputError(f"{path}: boundary array has type {prob.dtype}; expected float in [0, 1] or bool")
    elif suffix == ".exr":
        channels = read_exr(path)
        name = next((n for n in ("Y", "R") if n in channels), next(iter(channels)))
        prob = channels[name]
    else:
        raise InputError(f"{path}: unknown boundary file type '{path.suffix}'; use .png, .npy or .exr")
    return validate_boundaries(prob, str(path), shape)


def validate_boundaries(prob: np.ndarray, source: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Check a boundary map read from ``source``; return C-contiguous float32 (H, W)."""
    prob = np.asarray(prob)
    if prob.ndim == 3 and prob.shape[2] == 1:
        prob = prob[..., 0]
    if prob.ndim != 2:
        raise InputError(f"{source}: boundaries have shape {prob.shape}; expected a 2-D (H, W) map")
    if shape is not None and prob.shape != tuple(shape):
        raise InputError(f"{source}: boundaries are {prob.shape[1]}x{prob.shape[0]}; expected (H, W) = {tuple(shape)}")
    prob = np.ascontiguousarray(prob, dtype=np.float32)
    if not np.isfinite(prob).all():
        raise InputError(f"{source}: boundaries contain NaN/inf; expected probabilities in [0, 1]")
    if prob.size and (prob.min() < 0 or prob.max() > 1):
        raise InputError(
            f"{source}: boundary values span {prob.min():g}..{prob.max():g}; expected probabilities in [0, 1] "
            "(scale them to [0, 1])"
        )
    return prob


def write_boundaries_png(path: str | Path, prob: np.ndarray) -> None:
    """Write a [0, 1] (H, W) boundary map as an 8-bit PNG of round(prob * 255). Atomic."""
    prob = np.asarray(prob, dtype=np.float32)
    if prob.ndim != 2:
        raise ValueError(f"boundaries must be (H, W), got shape {prob.shape}")
    if not np.isfinite(prob).all() or (prob.size and (prob.min() < 0 or prob.max() > 1)):
        raise ValueError("boundaries must be finite probabilities in [0, 1]")
    with atomic_write(path) as tmp:
        if not cv2.imwrite(str(tmp), np.round(prob * 255.0).astype(np.uint8)):
            raise ValueError(f"{path}: OpenCV could not write the PNG")
