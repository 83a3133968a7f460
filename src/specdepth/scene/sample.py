"""One rendered sample folder (``OUT/<6-digit index>/``): its files, and reading them back.

Blender-free: what the renderer writes (:mod:`specdepth.scene.blender.render`) and what
``specdepth show`` and the tests read."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.io import read_color, read_depth, read_normals
from specdepth.jsonfile import read_json
from specdepth.scene.material_class import TRANSPARENT, class_map, material_class

#: The files a sample needs to be read (every generator version writes them).
REQUIRED_FILES = ("color.png", "depth.exr", "normals.exr", "mask.png", "boundary.png", "camera.json", "scene.json")
#: Written from generator version 6 on: every sample's material classes, and the depth behind
#: the transparent objects when it has some. Older samples lack them (read_sample derives them).
CLASS_FILE = "material_class.png"
BEHIND_FILE = "depth_behind.exr"
#: The files every sample the generator writes now has.
SAMPLE_FILES = REQUIRED_FILES + (CLASS_FILE,)


def sample_files(scene: dict) -> tuple[str, ...]:
    """The files the generator writes for the scene description ``scene`` (sensor outputs
    aside): :data:`SAMPLE_FILES`, and :data:`BEHIND_FILE` when it has transparent objects."""
    glass = any(material_class(o["material"]) == TRANSPARENT for o in scene.get("objects", ()))
    return SAMPLE_FILES + ((BEHIND_FILE,) if glass else ())


def _read_uint8_png(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not readable as an image")
    return image if image.ndim == 2 else image[..., 0]


def read_sample(folder: str | Path) -> dict:
    """Every file of a sample: color uint8 (H, W, 3), depth float32 (H, W) metres, normals
    float32 (H, W, 3), mask and boundary as stored (uint8 (H, W): instance ids; 255 on
    boundaries), camera and scene as parsed JSON; material_class uint8 (H, W)
    (:mod:`specdepth.scene.material_class`; from the mask and scene.json for samples made before
    the file existed) and depth_behind float32 (H, W) metres (the depth with the transparent
    objects hidden; the depth itself when the sample has none)."""
    folder = Path(folder)
    sample = {
        "color": read_color(folder / "color.png"),
        "depth": read_depth(folder / "depth.exr"),
        "normals": read_normals(folder / "normals.exr"),
        "mask": _read_uint8_png(folder / "mask.png"),
        "boundary": _read_uint8_png(folder / "boundary.png"),
        "camera": read_json(folder / "camera.json", "a sample's camera.json"),
        "scene": read_json(folder / "scene.json", "a sample's scene.json"),
    }
    classes = folder / CLASS_FILE
    sample["material_class"] = (_read_uint8_png(classes) if classes.is_file()
                                else class_map(sample["mask"], sample["scene"]))
    behind = folder / BEHIND_FILE
    sample["depth_behind"] = read_depth(behind) if behind.is_file() else sample["depth"].copy()
    return sample
