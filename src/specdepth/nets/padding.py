"""Padding an image to a network's stride and cutting the result back (numpy only).

The networks need H and W that are multiples of their stride (32 for U-Net). Any other size is
padded by reflection (``numpy.pad(mode="reflect")``: the border pixel is not repeated), split as
evenly as possible between the two sides (the extra pixel goes bottom/right), and the output is
cut back with :func:`unpad`. A side of 1 pixel cannot be reflected and is padded by repetition.
"""

from __future__ import annotations

import numpy as np

Pads = tuple[int, int, int, int]  # (top, bottom, left, right), pixels


def pad_amounts(height: int, width: int, multiple: int) -> Pads:
    """(top, bottom, left, right) padding that makes (height, width) multiples of ``multiple``."""
    if multiple < 1:
        raise ValueError(f"multiple must be >= 1, got {multiple}")
    if height < 1 or width < 1:
        raise ValueError(f"the image is empty ({width}x{height})")
    ph = -height % multiple
    pw = -width % multiple
    return ph // 2, ph - ph // 2, pw // 2, pw - pw // 2


def pad_to_multiple(image: np.ndarray, multiple: int) -> tuple[np.ndarray, Pads]:
    """Pad (H, W) or (H, W, C) ``image`` by reflection to multiples of ``multiple``.

    Returns:
        (padded image of the same dtype, pads) with pads as :func:`pad_amounts`.

    >>> padded, pads = pad_to_multiple(np.zeros((37, 50, 3), np.uint8), 32)
    >>> padded.shape, pads
    ((64, 64, 3), (13, 14, 7, 7))
    """
    image = np.asarray(image)
    if image.ndim not in (2, 3):
        raise ValueError(f"image must be (H, W) or (H, W, C), got shape {image.shape}")
    pads = pad_amounts(image.shape[0], image.shape[1], multiple)
    top, bottom, left, right = pads
    if not any(pads):
        return image, pads
    width = [(top, bottom), (left, right)] + [(0, 0)] * (image.ndim - 2)
    mode = "reflect" if min(image.shape[:2]) > 1 else "edge"
    return np.pad(image, width, mode=mode), pads


def unpad(array: np.ndarray, pads: Pads, channels_first: bool = False) -> np.ndarray:
    """Cut ``pads`` (from :func:`pad_to_multiple`) off an (H, W, ...) array, or off the last two
    axes of a (..., H, W) array when ``channels_first``."""
    top, bottom, left, right = pads
    rows = slice(top, array.shape[-2 if channels_first else 0] - bottom)
    cols = slice(left, array.shape[-1 if channels_first else 1] - right)
    return array[..., rows, cols] if channels_first else array[rows, cols]
