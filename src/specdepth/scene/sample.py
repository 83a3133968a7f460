"""One sample folder (``OUT/<6-digit index>/``): the names of its files, one reader, one writer.

The generator writes samples with :func:`write_sample`; the networks, the evaluation, the sensor
model and ``specdepth show`` read them with :func:`read_sample`. Blender-free. One file a part
(:data:`FILES`), read as: color uint8 (H, W, 3) sRGB; depth, depth_behind float32 (H, W)
planar metres, 0 = background; normals float32 (H, W, 3), OpenCV camera frame, towards the
camera; mask uint8 (H, W) instance ids (material mode: 255 = the object); boundary uint8 (H, W),
255 on depth boundaries (:func:`boundary_mask`); material_class uint8 (H, W)
(:mod:`specdepth.truth`); camera, scene, material: parsed JSON; raw_depth float32
(H, W) metres, 0 = no depth: the simulated D435 (:mod:`specdepth.sensor.outputs`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io import read_color, read_depth, read_normals
from specdepth.io.jsonfile import read_json
from specdepth.truth import TRANSPARENT, class_map, material_class
from specdepth.sensor.outputs import RAW_DEPTH_FILE

#: Written from generator version 6 on: every sample's material classes, and the depth behind
#: the transparent objects when it has some. Older samples lack them (read_sample derives them).
CLASS_FILE = "material_class.png"
BEHIND_FILE = "depth_behind.exr"
#: Part name -> file name, in the order the writer writes them.
FILES = {"color": "color.png", "depth": "depth.exr", "normals": "normals.exr", "mask": "mask.png",
         "boundary": "boundary.png", "material_class": CLASS_FILE, "depth_behind": BEHIND_FILE,
         "camera": "camera.json", "scene": "scene.json", "material": "material.json", "raw_depth": RAW_DEPTH_FILE}
#: What :func:`read_sample` reads by default: the ground truth of every sample.
GROUND_TRUTH = ("color", "depth", "normals", "mask", "boundary", "camera", "scene", "material_class", "depth_behind")
#: The files a sample needs to be read (every generator version writes them).
REQUIRED_FILES = tuple(FILES[p] for p in ("color", "depth", "normals", "mask", "boundary", "camera", "scene"))
#: The files every sample the generator writes now has.
SAMPLE_FILES = REQUIRED_FILES + (CLASS_FILE,)
_IMAGES = ("color", "mask", "material_class")  # 8-bit PNGs
_JSON = ("camera", "scene", "material")


def sample_files(scene: dict) -> tuple[str, ...]:
    """The files the generator writes for the scene description ``scene`` (sensor outputs
    aside): :data:`SAMPLE_FILES`, and :data:`BEHIND_FILE` when it has transparent objects."""
    glass = any(material_class(o["material"]) == TRANSPARENT for o in scene.get("objects", ()))
    return SAMPLE_FILES + ((BEHIND_FILE,) if glass else ())


def missing_files(folder: str | Path, parts: Iterable[str]) -> list[str]:
    """The file names of ``parts`` that ``folder`` lacks, in the order of ``parts``."""
    return [FILES[p] for p in parts if not (Path(folder) / FILES[p]).is_file()]


def boundary_mask(stored: np.ndarray) -> np.ndarray:
    """bool (H, W): a stored boundary image (``read_sample``'s "boundary") read as value >= half
    the range (8 or 16 bit): 255 = boundary."""
    top = 65535 if stored.dtype == np.uint16 else 255
    return stored >= (top + 1) // 2


def _read_gray_png(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not readable as an image")
    return image if image.ndim == 2 else image[..., 0]


def _read_file(folder: Path, part: str):
    path = folder / FILES[part]
    if part in _JSON:
        return read_json(path, f"a sample's {FILES[part]}")
    if part == "color":
        return read_color(path)
    if part == "normals":
        return read_normals(path)
    if part in ("depth", "depth_behind", "raw_depth"):
        return read_depth(path)  # raw_depth.png: uint16 millimetres
    return _read_gray_png(path)  # mask, boundary, material_class


def read_sample(folder: str | Path, parts: Iterable[str] = GROUND_TRUTH) -> dict:
    """The ``parts`` of a sample folder (keys of :data:`FILES`, as the module docstring reads
    them), in the order asked. Samples made before material_class.png existed get it from the
    mask and scene.json; depth_behind is the depth itself when the sample has none (no
    transparent objects). InputError for a missing or unreadable file, or images of two sizes."""
    folder = Path(folder)
    parts = tuple(parts)
    unknown = [p for p in parts if p not in FILES]
    if unknown:
        raise ValueError(f"unknown sample parts {unknown}; known: {', '.join(FILES)}")
    got: dict = {}

    def get(part: str):
        if part not in got:
            if part == "material_class" and not (folder / CLASS_FILE).is_file():
                got[part] = class_map(get("mask"), get("scene"))
            elif part == "depth_behind" and not (folder / BEHIND_FILE).is_file():
                got[part] = get("depth").copy()
            else:
                got[part] = _read_file(folder, part)
        return got[part]

    sample = {part: get(part) for part in parts}
    images = [p for p in got if isinstance(got[p], np.ndarray)]
    for part in images[1:]:
        (h, w), (rh, rw) = got[part].shape[:2], got[images[0]].shape[:2]
        if (h, w) != (rh, rw):
            raise InputError(f"{folder / FILES[part]}: size {w}x{h} differs from {FILES[images[0]]} ({rw}x{rh}); "
                             "the sample's files must be aligned and of one size")
    return sample


def write_sample(folder: str | Path, sample: Mapping) -> None:
    """Write the parts of ``sample`` (keys of :data:`FILES`, arrays as :func:`read_sample` gives
    them; boundary may also be bool or a [0, 1] map) into the existing ``folder``, each file
    atomically. scene.json is the canonical description text (sorted keys), the other JSON
    files indented strict JSON."""
    from specdepth.io import atomic_write, write_boundaries_png, write_color, write_depth_exr, write_normals_exr
    from specdepth.io.jsonfile import write_json
    from specdepth.scene.description import description_to_json
    from specdepth.sensor.outputs import write_raw_depth

    folder = Path(folder)
    unknown = [p for p in sample if p not in FILES]
    if unknown:
        raise ValueError(f"unknown sample parts {unknown}; known: {', '.join(FILES)}")
    for part in (p for p in FILES if p in sample):
        value, path = sample[part], folder / FILES[part]
        if part in _IMAGES:
            write_color(path, value)
        elif part in ("depth", "depth_behind"):
            write_depth_exr(path, value)
        elif part == "normals":
            write_normals_exr(path, value)
        elif part == "boundary":
            value = np.asarray(value)
            write_boundaries_png(path, value / 255.0 if value.dtype == np.uint8 else value.astype(np.float32))
        elif part == "raw_depth":
            write_raw_depth(path, value)
        elif part == "scene":
            with atomic_write(path) as tmp:
                Path(tmp).write_text(description_to_json(value))
        else:
            write_json(path, value)
