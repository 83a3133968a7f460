"""The material network's input: a square crop around the object, masked and full (thesis IV.3).

One function, :func:`prepare_input`, used both in training (with a random generator: crop jitter
and mirroring) and at inference (``rng=None``: the centred, deterministic crop), so that the
network sees the same kind of input in both.

The crop is the object's mask bounding box, made square and enlarged by ``margin`` on each side
(``side = max(box h, box w) * (1 + 2 * margin)``), centred on the box; parts outside the photo
are filled by replicating the border (the full channels) and count as "not object" (the mask).
It is resized to ``size`` x ``size`` (area averaging when shrinking, bilinear when enlarging).

Channels, float32 in [0, 1] (sRGB-encoded colour / 255, before the network's normalisation):

- 3 inputs: colour x mask (the masked image; background 0);
- 6 inputs: colour x mask, then the full colour crop (the object's surroundings show the light).
"""

from __future__ import annotations

import cv2
import numpy as np

from specdepth.nets.config import DEFAULT_MARGIN, DEFAULT_SIZE  # noqa: F401 (the defaults of this module)
from specdepth.nets.config import MATERIAL_INPUTS as INPUT_CHANNELS

#: training jitter: margin drawn from this range, centre shifted by up to this fraction of the side
MARGIN_RANGE = (0.05, 0.35)
SHIFT_FRACTION = 0.08


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(top, left, bottom, right) of the True pixels of ``mask`` (bottom/right exclusive).

    Raises ValueError for an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        raise ValueError("the mask is empty")
    return int(rows[0]), int(cols[0]), int(rows[-1]) + 1, int(cols[-1]) + 1


def crop_square(mask: np.ndarray, margin: float = DEFAULT_MARGIN, shift: tuple[float, float] = (0.0, 0.0)
                ) -> tuple[int, int, int]:
    """(top, left, side) of the square crop around ``mask``'s box (may extend past the image).

    ``shift`` = (dy, dx) moves the centre by that fraction of the side."""
    top, left, bottom, right = mask_box(mask)
    side = max(2, int(round(max(bottom - top, right - left) * (1.0 + 2.0 * margin))))
    cy = (top + bottom) / 2.0 + shift[0] * side
    cx = (left + right) / 2.0 + shift[1] * side
    return int(round(cy - side / 2.0)), int(round(cx - side / 2.0)), side


def _cut(image: np.ndarray, top: int, left: int, side: int, border: int) -> np.ndarray:
    h, w = image.shape[:2]
    pad_t, pad_l = max(0, -top), max(0, -left)
    pad_b, pad_r = max(0, top + side - h), max(0, left + side - w)
    if pad_t or pad_l or pad_b or pad_r:
        image = cv2.copyMakeBorder(image, pad_t, pad_b, pad_l, pad_r, border, value=0)
        top, left = top + pad_t, left + pad_l
    return image[top : top + side, left : left + side]


def _resize(image: np.ndarray, size: int) -> np.ndarray:
    side = image.shape[0]
    if side == size:
        return image
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA if side > size else cv2.INTER_LINEAR)


def prepare_input(color: np.ndarray, mask: np.ndarray, channels: int = 6, size: int = DEFAULT_SIZE,
                  margin: float = DEFAULT_MARGIN, rng: np.random.Generator | None = None) -> np.ndarray:
    """float32 (size, size, channels) network input in [0, 1]; see the module docstring.

    Args:
        color: uint8 (H, W, 3) RGB photo (sRGB).
        mask: (H, W) bool (or 0/non-0), True on the object; must not be empty.
        channels: 3 (masked image) or 6 (masked image + full crop).
        rng: training augmentation (margin in :data:`MARGIN_RANGE`, centre jitter, mirror); None
            for the deterministic crop with ``margin``.

    >>> color = np.full((40, 60, 3), 200, np.uint8); mask = np.zeros((40, 60), bool); mask[10:30, 20:40] = True
    >>> x = prepare_input(color, mask, 6, size=32)
    >>> x.shape, round(float(x[16, 16, 0]) * 255), float(x[0, 0, 0]), round(float(x[0, 0, 3]) * 255)
    ((32, 32, 6), 200, 0.0, 200)
    """
    if channels not in INPUT_CHANNELS:
        raise ValueError(f"channels must be 3 or 6, got {channels}")
    color = np.asarray(color)
    mask = np.asarray(mask).astype(bool)
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        raise ValueError(f"color must be uint8 (H, W, 3) RGB, got {color.dtype} {color.shape}")
    if mask.shape != color.shape[:2]:
        raise ValueError(f"mask is {mask.shape[1]}x{mask.shape[0]} but the image is {color.shape[1]}x{color.shape[0]}")
    flip = False
    if rng is not None:
        margin = float(rng.uniform(*MARGIN_RANGE))
        shift = tuple(float(v) for v in rng.uniform(-SHIFT_FRACTION, SHIFT_FRACTION, 2))
        flip = bool(rng.random() < 0.5)
    else:
        shift = (0.0, 0.0)
    top, left, side = crop_square(mask, margin, shift)
    rgb = _resize(_cut(color, top, left, side, cv2.BORDER_REPLICATE), size).astype(np.float32) / 255.0
    m = _resize(_cut(mask.astype(np.float32), top, left, side, cv2.BORDER_CONSTANT), size)
    m = (m >= 0.5).astype(np.float32)[..., None]
    parts = [rgb * m] if channels == 3 else [rgb * m, rgb]
    x = np.concatenate(parts, axis=2)
    if flip:
        x = x[:, ::-1]
    return np.ascontiguousarray(x, dtype=np.float32)


def crop_preview(color: np.ndarray, mask: np.ndarray, size: int, margin: float = DEFAULT_MARGIN) -> np.ndarray:
    """uint8 (size, size, 3): the full-colour crop the network sees, for the preview sheet."""
    top, left, side = crop_square(np.asarray(mask).astype(bool), margin)
    return np.ascontiguousarray(_resize(_cut(color, top, left, side, cv2.BORDER_REPLICATE), size))
