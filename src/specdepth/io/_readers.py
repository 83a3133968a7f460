"""Shared reading helpers (images via OpenCV, .npy arrays) whose errors name the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError

_CV_LOG_LEVEL_ERROR = 2  # cv2.utils.logging.LOG_LEVEL_ERROR (not exported by every build)


def _check_file(path: Path) -> None:
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a file")
    if not path.is_file():
        raise InputError(f"{path}: file not found")


def imread_unchanged(path: Path, what: str) -> np.ndarray:
    """Decode ``path`` as stored (bit depth and channels kept; colour order BGR[A]).

    Returns uint8 or uint16 (H, W) or (H, W, C). EXIF orientation is ignored on purpose: the
    stored pixel grid is the one that matches the depth map and the intrinsics.
    """
    _check_file(path)
    # imdecode instead of imread: imread fails silently on some non-ASCII paths.
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as err:
        raise InputError(f"{path}: cannot read the file ({err.strerror or err})") from None
    # OpenCV logs its own warning line for truncated/corrupt files; the InputError says it once.
    log_level = cv2.getLogLevel()
    cv2.setLogLevel(_CV_LOG_LEVEL_ERROR)
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    finally:
        cv2.setLogLevel(log_level)
    if image is None:
        raise InputError(f"{path}: not a readable image; expected {what}")
    return image


def collapse_identical_channels(image: np.ndarray, path: Path, what: str) -> np.ndarray:
    """(H, W, 3|4) whose colour channels are equal (alpha ignored) → (H, W); (H, W) unchanged."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[..., 0]
    if image.ndim == 3 and image.shape[2] in (3, 4):
        first = image[..., 0]
        if np.array_equal(first, image[..., 1]) and np.array_equal(first, image[..., 2]):
            return first
    raise InputError(f"{path}: image has {image.shape[2]} different channels; expected {what}")


def load_npy(path: Path) -> np.ndarray:
    """np.load without pickles; InputError naming the file when missing or unreadable."""
    _check_file(path)
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        message = " ".join(str(err).split())
        raise InputError(f"{path}: not a readable .npy array ({message})") from None
