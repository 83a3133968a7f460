"""The sRGB transfer function (IEC 61966-2-1), both ways. Linear RGB is Blender's working
space and what material values are stored in; sRGB is what 8-bit images hold."""

from __future__ import annotations

import numpy as np

#: Rec. 601 luma weights of gamma-encoded R'G'B' (Y' of the Y'CbCr a camera streams and JPEG
#: stores).
REC601_LUMA = (0.299, 0.587, 0.114)


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear values in [0, 1] (float64 array)."""
    c = np.asarray(srgb, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear values -> sRGB-encoded values in [0, 1] (clipped first; float64 array)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def linear_to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear values -> 8-bit sRGB code values (:func:`linear_to_srgb`, times 255, rounded; uint8)."""
    return np.round(linear_to_srgb(linear) * 255.0).astype(np.uint8)
