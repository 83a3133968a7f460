"""Batch input: a folder of frame folders, each with a colour image, a raw depth and intrinsics.

The names looked for cover the generator's samples (``color.png``, ``raw_depth.png``,
``camera.json``), the demo's inputs (``depth_raw.png``, ``intrinsics.json``) and plain captures
(``depth.png``). A frame folder without its own intrinsics uses the one given for the batch."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.io.intrinsics import load_intrinsics
from specdepth.cli.checks import check_has_depth, check_same_size, matching_intrinsics
from specdepth.errors import InputError
from specdepth.io import read_color, read_depth

COLOR_NAMES = ("color.png", "color.jpg", "rgb.png", "rgb.jpg")
#: Raw depth only: a generator sample also holds the true depth.exr, which must never be read as input.
DEPTH_NAMES = ("raw_depth.png", "depth_raw.png", "depth.png", "depth.npy")
INTRINSICS_NAMES = ("camera.json", "intrinsics.json")


@dataclass(frozen=True)
class FrameFolder:
    name: str
    color: Path
    depth: Path
    intrinsics: Path

    def paths(self) -> list[Path]:
        return [self.color, self.depth, self.intrinsics]


def _first(folder: Path, names: tuple[str, ...]) -> Path | None:
    return next((folder / n for n in names if (folder / n).is_file()), None)


def frame_folders(root: Path, intrinsics: Path | None = None) -> list[FrameFolder]:
    """The frame folders under ``root`` in name order; InputError when there is none or one lacks
    a colour image, a depth or (with no batch ``intrinsics``) its intrinsics."""
    if not root.is_dir():
        raise InputError(f"{root}: not a folder; --data takes a folder of frame folders")
    if intrinsics is not None and not intrinsics.is_file():
        raise InputError(f"{intrinsics}: file not found; expected camera intrinsics (JSON or YAML)")
    folders = []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        color, depth = _first(sub, COLOR_NAMES), _first(sub, DEPTH_NAMES)
        if color is None and depth is None:
            continue  # not a frame folder (e.g. a figures folder)
        camera = _first(sub, INTRINSICS_NAMES) or intrinsics
        for found, what, names in ((color, "colour image", COLOR_NAMES), (depth, "raw depth", DEPTH_NAMES),
                                   (camera, "intrinsics", INTRINSICS_NAMES)):
            if found is None:
                hint = " (or pass --intrinsics for the whole batch)" if what == "intrinsics" else ""
                raise InputError(f"{sub}: no {what} found; expected one of {', '.join(names)}{hint}")
        folders.append(FrameFolder(sub.name, color, depth, camera))
    if not folders:
        raise InputError(f"{root}: no frame folders found (sub-folders with {COLOR_NAMES[0]} and "
                         f"{DEPTH_NAMES[0]} or {DEPTH_NAMES[2]})")
    return folders


def read_folder_frame(folder: FrameFolder, depth_scale: float,
                      scale_intrinsics: bool) -> tuple[np.ndarray, np.ndarray, Intrinsics, dict]:
    """(colour uint8 (H, W, 3), depth float32 (H, W) metres, intrinsics, report inputs)."""
    depth = read_depth(folder.depth, depth_scale)
    color = read_color(folder.color)
    check_same_size(depth.shape, folder.depth, color.shape, folder.color)
    intrinsics = matching_intrinsics(load_intrinsics(folder.intrinsics), depth.shape, folder.intrinsics,
                                     scale_intrinsics)
    check_has_depth(depth, folder.depth)
    report = {"inputs": {"color": str(folder.color), "depth": str(folder.depth),
                         "intrinsics": str(folder.intrinsics)}, "depth_scale_m_per_unit": depth_scale}
    return color, depth, intrinsics, report
