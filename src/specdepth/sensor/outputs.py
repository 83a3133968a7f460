"""The files the sensor simulation adds to a sample folder.

- ``raw_depth.png``: uint16, 1 unit = ``rig.depth_unit_m`` (1 mm), 0 = no depth; planar depth
  in the colour camera frame (aligned to ``color.png``), as a D435 with depth-to-colour
  alignment would give it.
- ``raw_depth.json``: which level made it and with what (rig geometry, the level's parameters).
- ``ir_left.png``, ``ir_right.png``: uint8 IR images (stereo level, when kept).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.io.color import write_color
from specdepth.io.depth import write_depth_png
from specdepth.io.jsonfile import write_json
from specdepth.sensor.d435 import D435Rig

RAW_DEPTH_FILE = "raw_depth.png"  # the sample part "raw_depth" (specdepth.scene.sample)
SENSOR_FILES = (RAW_DEPTH_FILE, "raw_depth.json")
IR_FILES = ("ir_left.png", "ir_right.png")
LEVELS = ("rules", "stereo")


def write_raw_depth(path: str | Path, depth_m: np.ndarray, rig: D435Rig = D435Rig()) -> None:
    """Write raw depth as the camera would: uint16 PNG, 1 unit = ``rig.depth_unit_m`` (1 mm),
    0 = no depth. Atomic."""
    write_depth_png(path, depth_m, depth_scale=rig.depth_unit_m)


def write_sensor_outputs(folder: str | Path, raw_depth_m: np.ndarray, level: str, rig: D435Rig,
                         params=None, ir_pair: tuple[np.ndarray, np.ndarray] | None = None,
                         ir: Intrinsics | None = None) -> None:
    """Write ``raw_depth.png`` (+ ``raw_depth.json``, and the IR pair when given) into
    ``folder``; each file atomically. ``params``: the level's parameter dataclass; ``ir``: the
    IR imagers' intrinsics (recorded: on the D435 presets they differ from the colour camera's)."""
    folder = Path(folder)
    if ir_pair is not None:
        for name, image in zip(IR_FILES, ir_pair):
            write_color(folder / name, image)
    write_raw_depth(folder / RAW_DEPTH_FILE, raw_depth_m, rig)
    write_json(folder / "raw_depth.json", {
        "level": level, "depth_unit_m": rig.depth_unit_m, "frame": "colour camera (aligned to color.png)",
        "rig": asdict(rig), "params": asdict(params) if params is not None else None,
        "ir_intrinsics": ir.to_dict() if ir is not None else None,
        "valid_fraction": float(np.count_nonzero(raw_depth_m > 0) / raw_depth_m.size)})
