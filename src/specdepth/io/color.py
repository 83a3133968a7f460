"""Colour images: uint8 (H, W, 3) RGB in memory; PNG or JPEG on disk."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io._readers import imread_unchanged
from specdepth.io.atomic import atomic_write


def read_color(path: str | Path) -> np.ndarray:
    """Read a PNG/JPEG colour image as uint8 (H, W, 3) RGB.

    Greyscale is replicated to 3 channels, alpha is dropped, 16-bit images are scaled to 8 bits
    (v / 257, rounded, so 65535 → 255).
    """
    path = Path(path)
    image = imread_unchanged(path, "a PNG or JPEG colour image")
    if image.dtype == np.uint16:
        image = np.round(image / 257.0).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise InputError(f"{path}: colour image has pixel type {image.dtype}; expected 8- or 16-bit PNG/JPEG")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.shape[2] == 1:
        return np.repeat(image, 3, axis=2)
    # OpenCV decodes to BGR(A): reorder to RGB and drop alpha.
    return np.ascontiguousarray(image[:, :, 2::-1])


def write_color(path: str | Path, rgb: np.ndarray, jpeg_quality: int = 95) -> None:
    """Write uint8 (H, W, 3) RGB (or (H, W) grey) as PNG or JPEG, chosen by the extension. Atomic."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or not (rgb.ndim == 2 or (rgb.ndim == 3 and rgb.shape[2] == 3)):
        raise ValueError(f"colour must be uint8 (H, W, 3) RGB or (H, W), got {rgb.dtype} {rgb.shape}")
    bgr = rgb if rgb.ndim == 2 else np.ascontiguousarray(rgb[:, :, ::-1])
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if Path(path).suffix.lower() in (".jpg", ".jpeg") else []
    with atomic_write(path) as tmp:
        if not cv2.imwrite(str(tmp), bgr, params):
            raise ValueError(f"{path}: OpenCV could not write this image type; use .png or .jpg")
