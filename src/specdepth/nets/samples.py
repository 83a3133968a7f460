"""Sample folders of ``specdepth generate`` as numpy arrays (read by
:func:`specdepth.scene.sample.read_sample`), the extra inputs and labels made from them (raw
D435 depth, object / raw-depth reliability / transparent masks), and their crop/resize to a
network's resolution — torch-free, so evaluation with ONNX Runtime runs on the core install.
:mod:`specdepth.nets.data` builds the training Dataset on top (see its docstring for the geometry).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError

#: The sample parts (:data:`specdepth.scene.sample.FILES`) each task needs; None: colour only.
NEEDS = {"normals": ("color", "normals"), "boundaries": ("color", "boundary"),
         "joint": ("color", "normals", "boundary"), None: ("color",)}
#: Network inputs: colour only, or colour + the raw D435 depth and its validity.
INPUTS = ("rgb", "rgbd")
#: Channels of each input layout: RGB, then (rgbd) raw depth / DEPTH_SCALE_M and validity.
INPUT_CHANNELS = {"rgb": 3, "rgbd": 5}
#: Metres of raw depth per unit of the depth input channel (no mean/std on the depth channels).
DEPTH_SCALE_M = 1.0
#: The labels an item can carry besides its task's targets (:func:`read_item`).
LABELS = ("object", "reliability", "transparent")
#: The sample parts each extra array of :func:`read_item` is made from.
EXTRA_NEEDS = {"raw_depth": ("raw_depth",), "mask": ("mask",), "object": ("mask",),
               "reliability": ("raw_depth", "depth"), "transparent": ("material_class",)}
#: Object crops never zoom in more than this over the largest crop of the frame.
MAX_OBJECT_ZOOM = 4.0


def extras(inputs: str = "rgb", labels: tuple[str, ...] | list[str] = (), mask: bool = False) -> tuple[str, ...]:
    """The extra arrays of :func:`read_item` for ``inputs`` (:data:`INPUTS`), ``labels`` (a
    subset of :data:`LABELS`) and, with ``mask``, the instance mask (for object crops).
    ValueError for an unknown input layout or label."""
    if inputs not in INPUTS:
        raise ValueError(f"unknown inputs {inputs!r}; known: {', '.join(INPUTS)}")
    unknown = [lab for lab in labels if lab not in LABELS]
    if unknown:
        raise ValueError(f"unknown labels {unknown}; known: {', '.join(LABELS)}")
    wanted = (("raw_depth",) if inputs == "rgbd" else ()) + (("mask",) if mask else ()) + tuple(labels)
    return tuple(dict.fromkeys(wanted))


def missing_extras(folder: str | Path, extra: tuple[str, ...] | list[str]) -> str | None:
    """None when ``folder`` has the files of the ``extra`` arrays (:func:`extras`), else one line
    naming the folder, the missing files and what to do."""
    from specdepth.scene.sample import CLASS_FILE, FILES, missing_files

    parts = dict.fromkeys(p for key in extra for p in EXTRA_NEEDS[key])
    if "material_class" in parts and not (Path(folder) / CLASS_FILE).is_file():
        del parts["material_class"]  # read_sample derives it from the mask and scene.json
        parts.update(dict.fromkeys(("mask", "scene")))
    missing = missing_files(folder, parts)
    if not missing:
        return None
    if FILES["raw_depth"] in missing:
        return (f"{folder}: missing {', '.join(missing)}; the raw-depth input and the reliability label "
                "need the simulated D435 depth: generate the samples with --sensor rules")
    return f"{folder}: missing {', '.join(missing)}, needed by {', '.join(extra)}"


def find_samples(root: str | Path, task: str | None = "joint", limit: int | None = None, inputs: str = "rgb",
                 labels: tuple[str, ...] | list[str] = ()) -> list[Path]:
    """Sample folders of dataset ``root`` in index order, each holding the files ``task`` needs
    (None: colour only), and those of ``inputs`` and ``labels`` (:func:`extras`).

    Raises InputError for a missing folder, no samples, or a sample that lacks a file."""
    from specdepth.scene.dataset import sample_folders
    from specdepth.scene.sample import FILES, missing_files

    folders = sample_folders(root, limit)
    extra = extras(inputs, labels)
    for folder in folders:
        missing = missing_files(folder, NEEDS[task])
        if missing:
            raise InputError(f"{folder}: missing {', '.join(missing)}; the {task or 'colour'} task needs "
                             f"{', '.join(FILES[p] for p in NEEDS[task])}")
        problem = missing_extras(folder, extra) if extra else None
        if problem:
            raise InputError(problem)
    return folders


def read_item(folder: Path, task: str | None, extra: tuple[str, ...] | list[str] = ()) -> dict[str, np.ndarray]:
    """The arrays of one sample that ``task`` needs, at the stored size: color uint8 (H, W, 3),
    normals float32 (H, W, 3), boundary bool (H, W); and the ``extra`` ones (:func:`extras`):

    - raw_depth float32 (H, W): the simulated D435 depth, metres, 0 = no depth;
    - mask uint8 (H, W): instance ids, 0 = table/background;
    - object bool (H, W): mask > 0;
    - reliability bool (H, W): raw depth missing or wrong
      (:func:`specdepth.metrics.reliability.reliability_labels`), and reliability_valid bool
      (H, W): where the truth has depth (the only pixels the label counts);
    - transparent bool (H, W): material_class == :data:`specdepth.truth.TRANSPARENT`.

    InputError naming the folder for a missing file (raw_depth.png: generate with --sensor rules)."""
    from specdepth.scene.sample import boundary_mask, read_sample

    extra = tuple(extra)
    problem = missing_extras(folder, extra) if extra else None
    if problem:
        raise InputError(problem)
    parts = tuple(dict.fromkeys(NEEDS[task] + tuple(p for key in extra for p in EXTRA_NEEDS[key])))
    sample = read_sample(folder, parts)
    item = {p: sample[p] for p in NEEDS[task]}
    if "boundary" in item:
        item["boundary"] = boundary_mask(item["boundary"])
    for key in extra:
        if key in ("raw_depth", "mask"):
            item[key] = sample[key]
        elif key == "object":
            item[key] = sample["mask"] > 0
        elif key == "reliability":
            from specdepth.metrics.reliability import reliability_labels

            labels = reliability_labels(sample["raw_depth"], sample["depth"])
            item["reliability"], item["reliability_valid"] = labels.unreliable, labels.counted
        elif key == "transparent":
            from specdepth.truth import TRANSPARENT

            item[key] = sample["material_class"] == TRANSPARENT
    return item


def depth_channels(raw_depth: np.ndarray) -> np.ndarray:
    """float32 (H, W, 2): the depth input channels of ``inputs="rgbd"`` from raw depth (H, W)
    metres (0 = no depth): raw / :data:`DEPTH_SCALE_M` (0 where missing), then validity (1
    where raw > 0).

    >>> depth_channels(np.array([[0.0, 0.5]], np.float32)).tolist()
    [[[0.0, 0.0], [0.5, 1.0]]]
    """
    raw = np.asarray(raw_depth, dtype=np.float32)
    valid = np.isfinite(raw) & (raw > 0)
    return np.stack([np.where(valid, raw / np.float32(DEPTH_SCALE_M), 0.0), valid], axis=-1).astype(np.float32)


def crop_box(height: int, width: int, size: tuple[int, int], rng: np.random.Generator | None) -> tuple[int, int, int, int]:
    """(top, left, crop_h, crop_w): the largest crop of aspect ratio size = (W, H); random
    position when ``rng`` is given, else centred."""
    tw, th = size
    scale = min(width / tw, height / th)
    cw, ch = min(width, round(tw * scale)), min(height, round(th * scale))
    if rng is None:
        return (height - ch) // 2, (width - cw) // 2, ch, cw
    return int(rng.integers(0, height - ch + 1)), int(rng.integers(0, width - cw + 1)), ch, cw


def object_crop_box(mask: np.ndarray, size: tuple[int, int], rng: np.random.Generator,
                    scale: tuple[float, float] = (1.5, 3.0),
                    max_zoom: float = MAX_OBJECT_ZOOM) -> tuple[int, int, int, int] | None:
    """(top, left, crop_h, crop_w): a crop of aspect ratio size = (W, H) around a random object
    of the instance mask (uint8 (H, W), 0 = table), or None when the mask has no object.

    The crop is the smallest one of that aspect holding the object's bounding box, times a
    factor drawn from ``scale``, at least 1 / ``max_zoom`` of the largest crop of the frame
    (:func:`crop_box`) and at most that crop; its centre is the box's, shifted at random as far
    as keeps the box inside, then the crop is moved into the frame (so it holds the whole box
    unless the box is larger than the largest crop). Pixels; draws from ``rng`` only."""
    ids = np.unique(mask)
    ids = ids[ids > 0]
    if ids.size == 0:
        return None
    rows, cols = np.nonzero(mask == ids[int(rng.integers(0, ids.size))])
    y0, y1, x0, x1 = int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1
    height, width = mask.shape[:2]
    tw, th = size
    full = min(width / tw, height / th)  # the largest crop is (tw, th) * full
    s = max((x1 - x0) / tw, (y1 - y0) / th) * float(rng.uniform(scale[0], scale[1]))
    s = min(max(s, full / max_zoom), full)
    cw, ch = max(1, min(width, round(tw * s))), max(1, min(height, round(th * s)))
    cy = (y0 + y1) / 2 + rng.uniform(-1, 1) * max(0.0, (ch - (y1 - y0)) / 2)
    cx = (x0 + x1) / 2 + rng.uniform(-1, 1) * max(0.0, (cw - (x1 - x0)) / 2)
    top = min(max(int(math.floor(cy - ch / 2 + 0.5)), 0), height - ch)
    left = min(max(int(math.floor(cx - cw / 2 + 0.5)), 0), width - cw)
    # rounding may leave a box edge half a pixel out: pull it in where the crop can hold the box
    if ch >= y1 - y0:
        top = min(max(top, y1 - ch), y0)
    if cw >= x1 - x0:
        left = min(max(left, x1 - cw), x0)
    return top, left, ch, cw


def _resize(arr: np.ndarray, size: tuple[int, int], kind: str) -> np.ndarray:
    h, w = arr.shape[:2]
    if (w, h) == tuple(size):
        return arr
    shrink = size[0] < w or size[1] < h
    if kind == "color":
        return cv2.resize(arr, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    if kind == "boundary":
        if shrink:  # any boundary pixel in the footprint
            return cv2.resize(arr.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0
        return cv2.resize(arr.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    # normals, depth, ids and labels: nearest neighbour, never blended
    if arr.dtype == bool:
        return cv2.resize(arr.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    return cv2.resize(arr, size, interpolation=cv2.INTER_NEAREST)


def geometry(item: dict[str, np.ndarray], size: tuple[int, int], rng: np.random.Generator | None,
             hflip: bool = False, box: tuple[int, int, int, int] | None = None) -> dict[str, np.ndarray]:
    """Crop to the aspect ratio of ``size`` = (W, H), resize, optionally mirror (left-right;
    normals' x negated). ``box`` = (top, left, crop_h, crop_w) replaces the crop of
    :func:`crop_box` (e.g. :func:`object_crop_box`). Colour is resized by area averaging
    (shrinking) or bilinear, boundary by "any boundary pixel in the footprint" (shrinking) or
    nearest, everything else (normals, raw_depth, mask, labels) by nearest neighbour."""
    h, w = item["color"].shape[:2]
    top, left, ch, cw = crop_box(h, w, size, rng) if box is None else box
    out = {}
    for key, arr in item.items():
        arr = _resize(arr[top : top + ch, left : left + cw], size, key)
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
