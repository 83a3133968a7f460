"""Surface normals: float32 (H, W, 3) unit vectors in the OpenCV camera frame (x right, y down,
z forward), pointing towards the camera (n . ray < 0). All-zero vectors mean "no normal".

On disk: float32 EXR (channels R, G, B; also read: X, Y, Z) or .npy (H, W, 3). PNG is for viewing
only: 8-bit (n + 1) / 2 * 255, zero vectors black.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io._readers import imread_unchanged, load_npy
from specdepth.io.atomic import atomic_write
from specdepth.io.exr import read_exr, write_exr

UNIT_TOLERANCE = 0.05  # |length - 1| allowed for a stored normal (float16 EXRs reach ~1e-3)


def read_normals(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Read normals as float32 (H, W, 3); ``shape`` = (H, W) they must match, if given.

    PNGs (for viewing, not for measurement) are decoded as n = 2 v / max - 1 and renormalised;
    black pixels decode to zero vectors. Raises InputError naming the file for a wrong shape,
    non-finite values, or non-zero vectors whose length is off 1 by more than 0.05.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".exr":
        normals = _from_exr(path, read_exr(path))
    elif suffix == ".npy":
        normals = load_npy(path)
        if normals.dtype.kind != "f":
            raise InputError(f"{path}: normals array has type {normals.dtype}; expected float32 (H, W, 3)")
    elif suffix == ".png":
        normals = _from_png(path)
    else:
        raise InputError(f"{path}: unknown normals file type '{path.suffix}'; use .exr or .npy (or .png for viewing)")
    return validate_normals(normals, str(path), shape)


def validate_normals(normals: np.ndarray, source: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Check normals read from ``source``; return C-contiguous float32 (H, W, 3)."""
    normals = np.asarray(normals)
    if normals.ndim != 3 or normals.shape[2] != 3:
        raise InputError(f"{source}: normals have shape {normals.shape}; expected (H, W, 3)")
    if shape is not None and normals.shape[:2] != tuple(shape):
        raise InputError(
            f"{source}: normals are {normals.shape[1]}x{normals.shape[0]}; expected (H, W, 3) = "
            f"({shape[0]}, {shape[1]}, 3) to match the other inputs"
        )
    normals = np.ascontiguousarray(normals, dtype=np.float32)
    if not np.isfinite(normals).all():
        raise InputError(f"{source}: normals contain NaN/inf; use (0, 0, 0) for no normal")
    length = np.linalg.norm(normals, axis=2)
    off = (np.abs(length - 1.0) > UNIT_TOLERANCE) & (length > 0)
    if off.any():
        raise InputError(
            f"{source}: {int(off.sum())} normals are not unit length; normalise them (lengths "
            f"{length[off].min():.3g}-{length[off].max():.3g}; (0, 0, 0) means no normal)"
        )
    return normals


def _from_exr(path: Path, channels: dict[str, np.ndarray]) -> np.ndarray:
    for names in (("R", "G", "B"), ("X", "Y", "Z")):
        if set(names) <= channels.keys():
            return np.stack([channels[n] for n in names], axis=2)
        # Multi-layer files name them "<layer>.X" etc. (Blender: "ViewLayer.Normal.X").
        layers = {n.rsplit(".", 1)[0] for n in channels if "." in n and n.rsplit(".", 1)[1] == names[0]}
        layers = [layer for layer in layers if all(f"{layer}.{n}" in channels for n in names)]
        if len(layers) == 1:
            return np.stack([channels[f"{layers[0]}.{n}"] for n in names], axis=2)
    raise InputError(f"{path}: EXR channels {sorted(channels)}; expected normals in R, G, B or X, Y, Z")


def _from_png(path: Path) -> np.ndarray:
    image = imread_unchanged(path, "normals as a 3-channel PNG")
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise InputError(f"{path}: normals PNG must have 3 colour channels; expected (H, W, 3)")
    top = 65535.0 if image.dtype == np.uint16 else 255.0
    rgb = image[:, :, 2::-1].astype(np.float32)  # OpenCV decodes BGR(A)
    n = 2.0 * rgb / top - 1.0
    length = np.linalg.norm(n, axis=2, keepdims=True)
    # A quantised unit vector decodes within ~0.01 of length 1; much shorter or longer ones
    # (black = (-1, -1, -1), length 1.73) are the writer's "no normal".
    valid = np.abs(length - 1.0) < 0.5
    return np.where(valid, n / np.maximum(length, 1e-12), 0.0).astype(np.float32)


def _checked(normals: np.ndarray) -> np.ndarray:
    normals = np.asarray(normals, dtype=np.float32)
    if normals.ndim != 3 or normals.shape[2] != 3:
        raise ValueError(f"normals must be (H, W, 3), got shape {normals.shape}")
    if not np.isfinite(normals).all():
        raise ValueError("normals contain NaN/inf; use (0, 0, 0) for no normal")
    return normals


def write_normals_exr(path: str | Path, normals: np.ndarray) -> None:
    """Write float (H, W, 3) normals as float32 EXR channels R, G, B (= x, y, z). Atomic."""
    n = _checked(normals)
    write_exr(path, {"R": n[..., 0], "G": n[..., 1], "B": n[..., 2]})


def write_normals_npy(path: str | Path, normals: np.ndarray) -> None:
    """Write float (H, W, 3) normals as a float32 .npy. Atomic."""
    n = _checked(normals)
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.save(f, n)


def normals_to_rgb(normals: np.ndarray) -> np.ndarray:
    """The picture of normals: float (H, W, 3) -> uint8 RGB round((n + 1) / 2 * 255), zero vectors black."""
    n = np.asarray(normals, dtype=np.float32)
    rgb = np.round((np.clip(n, -1.0, 1.0) + 1.0) * 127.5).astype(np.uint8)
    rgb[~n.any(axis=2)] = 0
    return rgb


def write_normals_png(path: str | Path, normals: np.ndarray) -> None:
    """Write normals for viewing (:func:`normals_to_rgb`). Atomic."""
    rgb = normals_to_rgb(_checked(normals))
    with atomic_write(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(rgb[:, :, ::-1])):
            raise ValueError(f"{path}: OpenCV could not write the PNG")
