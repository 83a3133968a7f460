"""Sample folders of ``specdepth generate`` as numpy arrays (read by
:func:`specdepth.scene.sample.read_sample`), and their crop/resize to a network's resolution —
torch-free, so evaluation with ONNX Runtime runs on the core install. :mod:`specdepth.nets.data`
builds the training Dataset on top (see its docstring for the geometry).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError

#: The sample parts (:data:`specdepth.scene.sample.FILES`) each task needs; None: colour only.
NEEDS = {"normals": ("color", "normals"), "boundaries": ("color", "boundary"),
         "joint": ("color", "normals", "boundary"), None: ("color",)}


def find_samples(root: str | Path, task: str | None = "joint", limit: int | None = None) -> list[Path]:
    """Sample folders of dataset ``root`` in index order, each holding the files ``task`` needs
    (None: colour only).

    Raises InputError for a missing folder, no samples, or a sample that lacks a file."""
    from specdepth.scene.dataset import sample_folders
    from specdepth.scene.sample import FILES, missing_files

    folders = sample_folders(root, limit)
    for folder in folders:
        missing = missing_files(folder, NEEDS[task])
        if missing:
            raise InputError(f"{folder}: missing {', '.join(missing)}; the {task or 'colour'} task needs "
                             f"{', '.join(FILES[p] for p in NEEDS[task])}")
    return folders


def read_item(folder: Path, task: str | None) -> dict[str, np.ndarray]:
    """The arrays of one sample that ``task`` needs, at the stored size: color uint8 (H, W, 3),
    normals float32 (H, W, 3), boundary bool (H, W)."""
    from specdepth.scene.sample import boundary_mask, read_sample

    item = read_sample(folder, NEEDS[task])
    if "boundary" in item:
        item["boundary"] = boundary_mask(item["boundary"])
    return item


def crop_box(height: int, width: int, size: tuple[int, int], rng: np.random.Generator | None) -> tuple[int, int, int, int]:
    """(top, left, crop_h, crop_w): the largest crop of aspect ratio size = (W, H); random
    position when ``rng`` is given, else centred."""
    tw, th = size
    scale = min(width / tw, height / th)
    cw, ch = min(width, round(tw * scale)), min(height, round(th * scale))
    if rng is None:
        return (height - ch) // 2, (width - cw) // 2, ch, cw
    return int(rng.integers(0, height - ch + 1)), int(rng.integers(0, width - cw + 1)), ch, cw


def _resize(arr: np.ndarray, size: tuple[int, int], kind: str) -> np.ndarray:
    h, w = arr.shape[:2]
    if (w, h) == tuple(size):
        return arr
    shrink = size[0] < w or size[1] < h
    if kind == "color":
        return cv2.resize(arr, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    if kind == "normals":
        return cv2.resize(arr, size, interpolation=cv2.INTER_NEAREST)
    if shrink:  # boundary: any boundary pixel in the footprint
        return cv2.resize(arr.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0
    return cv2.resize(arr.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0


def geometry(item: dict[str, np.ndarray], size: tuple[int, int], rng: np.random.Generator | None,
             hflip: bool = False) -> dict[str, np.ndarray]:
    """Crop to the aspect ratio of ``size`` = (W, H), resize, optionally mirror (left-right;
    normals' x negated)."""
    h, w = item["color"].shape[:2]
    top, left, ch, cw = crop_box(h, w, size, rng)
    out = {}
    for key, arr in item.items():
        arr = _resize(arr[top : top + ch, left : left + cw], size, key if key != "boundary" else "boundary")
        if hflip:
            arr = arr[:, ::-1]
            if key == "normals":
                arr = arr * np.array([-1.0, 1.0, 1.0], dtype=np.float32)
        out[key] = np.ascontiguousarray(arr)
    return out


def dataset_summary(root: str | Path, samples: int) -> dict:
    """What a model card records about a training set: path, sample count and, when the folder
    has a dataset.json, its generator version and settings."""
    from specdepth.scene.dataset import read_dataset

    info = {"path": str(root), "samples": int(samples)}
    try:
        meta = read_dataset(root)
    except InputError:
        meta = None
    if meta:
        info["generator_version"] = meta.get("generator_version")
        info["settings"] = meta.get("settings")
    return info
