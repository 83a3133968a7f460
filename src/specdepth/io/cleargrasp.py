"""ClearGrasp's real D435 folders (``../shared/realdata/cleargrasp_d435``): its file names and readers.

Per frame N: ``N-transparent-rgb-img.jpg`` (colour), ``N-transparent-depth-img.exr`` (raw D435
depth), ``N-opaque-depth-img.exr`` (truth: the same scene with painted copies of the glasses),
``N-mask.png`` (the glasses), ``N-normals.exr``; one ``camera_intrinsics.yaml`` per folder. Depth
EXRs hold metres in R, G and B. ``N-normals.exr`` stores R, G, B = (x right, y up, z towards the
viewer) — OpenGL-like camera axes — and (-1, -1, -1) where there is no normal; checked against
normals computed from the frames' truth depth, (R, -G, -B) agrees with them (median 8-20 degrees
on the noisy real depth; every other axis order or sign is worse, flipping x alone by 45-110
degrees on x-facing surfaces). :func:`read_cleargrasp_normals` converts to the project's OpenCV
convention.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io.exr import read_exr

COLOR, RAW, TRUTH, MASK, NORMALS = ("transparent-rgb-img.jpg", "transparent-depth-img.exr", "opaque-depth-img.exr",
                                    "mask.png", "normals.exr")
INTRINSICS_FILE = "camera_intrinsics.yaml"
_FRAME_RE = re.compile(r"^(\d+)-transparent-rgb-img\.jpg$")


def frame_path(root: str | Path, name: str, part: str) -> Path:
    """The file ``part`` (:data:`COLOR`, :data:`RAW`, ...) of frame ``name``: ``root/name-part``."""
    return Path(root) / f"{name}-{part}"


def frame_names(root: str | Path, what: str) -> list[str]:
    """The names N of every ``N-transparent-rgb-img.jpg`` in ``root``, in name order. InputError
    when ``root`` is not a folder (``what`` says what to pass instead, for the message)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: {'not a folder' if root.exists() else 'folder not found'}; pass {what}")
    return sorted(m.group(1) for m in map(_FRAME_RE.match, (p.name for p in root.iterdir())) if m)


def read_cleargrasp_depth(path: str | Path) -> np.ndarray:
    """A ClearGrasp depth EXR (metres in R, G and B, or one channel) as float32 (H, W) metres;
    NaN, inf and negative values (the opaque truth has NaN where the scan missed) become 0."""
    channels = read_exr(path)
    depth = next((channels[c] for c in ("R", "Z", "Y") if c in channels), None)
    if depth is None and len(channels) == 1:
        depth = next(iter(channels.values()))
    if depth is None or np.asarray(depth).ndim != 2:
        raise InputError(f"{path}: EXR channels {sorted(channels)}; expected ClearGrasp depth in R, G, B (metres)")
    depth = np.asarray(depth, dtype=np.float32)
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)


def read_cleargrasp_normals(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """ClearGrasp ``N-normals.exr`` -> (float32 (H, W, 3) OpenCV-frame unit normals towards the
    camera, bool (H, W) valid). Stored (x, y up, z towards the viewer) becomes (x, -y, -z);
    (-1, -1, -1) (stored where there is no normal) becomes (0, 0, 0), invalid."""
    channels = read_exr(path)
    if not {"R", "G", "B"} <= channels.keys():
        raise InputError(f"{path}: EXR channels {sorted(channels)}; expected ClearGrasp normals in R, G, B")
    n = np.stack([channels["R"], -channels["G"], -channels["B"]], axis=2).astype(np.float32)
    length = np.linalg.norm(n, axis=2)
    valid = np.isfinite(length) & (np.abs(length - 1.0) < 0.1)
    n = np.where(valid[..., None], n / np.where(valid, length, 1.0)[..., None], 0.0).astype(np.float32)
    return n, valid


def read_cleargrasp_mask(path: str | Path) -> np.ndarray:
    """bool (H, W): ``N-mask.png``, the transparent objects (value > 127)."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not readable as an image")
    return (image if image.ndim == 2 else image[..., 0]) > 127
