"""Depth maps: planar z in metres, float32 (H, W), 0 = no depth (never NaN in files).

On disk:
- ``.png``: 16-bit single channel, metres = value * ``depth_scale`` (default 0.001: 1 unit = 1 mm,
  as RealSense and Open3D).
- ``.exr``: float metres in channel ``Z`` (also read: ``*.Z``, ``R``, ``Y``, or the only channel;
  ClearGrasp's three identical channels are accepted).
- ``.npy``: float metres as they stand; an integer array is taken as units * ``depth_scale``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io._readers import imread_unchanged, load_npy
from specdepth.io.atomic import atomic_write
from specdepth.io.exr import read_exr, write_exr

DEPTH_SUFFIXES = (".png", ".exr", ".npy")
_SCALE_HINT = "set the metres-per-unit scale with depth_scale / --depth-scale (default 0.001)"


def read_depth(path: str | Path, depth_scale: float = 0.001) -> np.ndarray:
    """Read a depth map as float32 (H, W) metres, 0 = no depth.

    ``depth_scale`` (metres per unit) applies to 16-bit PNGs and integer .npy files only.
    Raises InputError naming the file for unknown types, non-2-D data, NaN/inf or negative values.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".png":
        depth = _read_png(path, depth_scale)
    elif suffix == ".exr":
        depth = _pick_exr_channel(path, read_exr(path))
    elif suffix == ".npy":
        depth = _read_npy(path, depth_scale)
    else:
        raise InputError(f"{path}: unknown depth file type '{path.suffix}'; use a 16-bit .png, an .exr or a .npy file")
    return validate_depth(depth, str(path))


def validate_depth(depth: np.ndarray, source: str) -> np.ndarray:
    """Check a depth map read from ``source``; return it as C-contiguous float32 (H, W)."""
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise InputError(f"{source}: depth has shape {depth.shape}; expected a 2-D (H, W) image")
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    bad = ~np.isfinite(depth)
    if bad.any():
        raise InputError(f"{source}: depth has {int(bad.sum())} NaN/inf values; replace them with 0 for no depth")
    if (depth < 0).any():
        raise InputError(
            f"{source}: depth has {int((depth < 0).sum())} negative values (min {depth.min():g} m); "
            "depth must be >= 0 metres, 0 = no depth"
        )
    return depth


def _read_png(path: Path, depth_scale: float) -> np.ndarray:
    image = imread_unchanged(path, "a 16-bit single-channel depth PNG")
    if image.dtype != np.uint16:
        raise InputError(
            f"{path}: depth PNG is {8 * image.dtype.itemsize}-bit; depth must be a 16-bit single-channel PNG "
            f"(metres = value * scale; {_SCALE_HINT})"
        )
    if image.ndim != 2:
        raise InputError(f"{path}: depth PNG has {image.shape[2]} channels; depth must be a 16-bit single-channel PNG")
    return _units_to_metres(image, depth_scale)


def _read_npy(path: Path, depth_scale: float) -> np.ndarray:
    data = load_npy(path)
    if data.dtype.kind in "iu":
        return _units_to_metres(data, depth_scale)
    if data.dtype.kind != "f":
        raise InputError(f"{path}: depth array has type {data.dtype}; expected float metres or integer units")
    return data


def _units_to_metres(units: np.ndarray, depth_scale: float) -> np.ndarray:
    if not depth_scale > 0:
        raise ValueError(f"depth_scale must be positive metres per unit, got {depth_scale}")
    # float64 product, then one rounding to float32: unit * scale is as exact as float32 allows.
    return (units.astype(np.float64) * depth_scale).astype(np.float32)


def _pick_exr_channel(path: Path, channels: dict[str, np.ndarray]) -> np.ndarray:
    if "Z" in channels:
        return channels["Z"]
    layered = [name for name in channels if name.endswith(".Z")]  # Blender: "ViewLayer.Depth.Z"
    if len(layered) == 1:
        return channels[layered[0]]
    if {"R", "G", "B"} <= channels.keys():
        r, g, b = channels["R"], channels["G"], channels["B"]
        # ClearGrasp stores depth three times; an RGB picture would have differing channels.
        if not (np.array_equal(r, g, equal_nan=True) and np.array_equal(r, b, equal_nan=True)):
            raise InputError(f"{path}: EXR has different R, G, B channels (a colour image?); expected depth in channel Z")
        return r
    for name in ("R", "Y"):
        if name in channels:
            return channels[name]
    return next(iter(channels.values()))


def _checked_metres(depth_m: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W) metres, got shape {depth.shape}")
    if not np.isfinite(depth).all():
        raise ValueError("depth contains NaN/inf; files use 0 for no depth")
    if (depth < 0).any():
        raise ValueError(f"depth contains negative values (min {depth.min():g} m)")
    return depth


def write_depth_png(path: str | Path, depth_m: np.ndarray, depth_scale: float = 0.001) -> None:
    """Write float (H, W) metres as a 16-bit PNG of round(depth / depth_scale). Atomic.

    Raises ValueError for values above 65535 * depth_scale metres (65.535 m at 1 mm), NaN/inf or
    negative values.
    """
    depth = _checked_metres(depth_m)
    if not depth_scale > 0:
        raise ValueError(f"depth_scale must be positive metres per unit, got {depth_scale}")
    units = np.round(depth.astype(np.float64) / depth_scale)
    if units.size and units.max() > 65535:
        raise ValueError(
            f"depth up to {depth.max():g} m exceeds the 16-bit PNG range of {65535 * depth_scale:g} m "
            f"at depth_scale {depth_scale:g} m; use a larger depth_scale or write .exr/.npy"
        )
    with atomic_write(path) as tmp:
        if not cv2.imwrite(str(tmp), units.astype(np.uint16)):
            raise ValueError(f"{path}: OpenCV could not write the PNG")


def write_depth_exr(path: str | Path, depth_m: np.ndarray) -> None:
    """Write float (H, W) metres as float32 EXR, channel ``Z``. Atomic."""
    write_exr(path, {"Z": _checked_metres(depth_m)})


def write_depth_npy(path: str | Path, depth_m: np.ndarray) -> None:
    """Write float (H, W) metres as a float32 .npy. Atomic."""
    depth = _checked_metres(depth_m)
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.save(f, depth)


def write_depth(path: str | Path, depth_m: np.ndarray, depth_scale: float = 0.001) -> None:
    """Write depth in the format given by the extension (.png uses ``depth_scale``; .exr/.npy metres)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        write_depth_png(path, depth_m, depth_scale)
    elif suffix == ".exr":
        write_depth_exr(path, depth_m)
    elif suffix == ".npy":
        write_depth_npy(path, depth_m)
    else:
        raise ValueError(f"{path}: unknown depth file type '{Path(path).suffix}'; use .png, .exr or .npy")
