"""Camera intrinsics files: our JSON, Open3D's and RealSense's layouts, and YAML.

On disk the project writes ``{"width", "height", "fx", "fy", "cx", "cy"}`` (pixels). It also
reads Open3D's ``PinholeCameraIntrinsic`` JSON (``{"width", "height", "intrinsic_matrix": [9
values, column-major]}``) and RealSense names (``ppx``/``ppy`` for cx/cy), optionally nested
under a key such as ``"color_intrinsics"``; YAML files may give ClearGrasp's ``xres``/``yres``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.io.jsonfile import read_json, write_json


def intrinsics_from_dict(data: dict, source: str = "intrinsics") -> Intrinsics:
    """Parse any of the supported layouts (ours, Open3D, RealSense); ``source`` names the origin
    in error messages."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a JSON object with width, height, fx, fy, cx, cy")
    for key in ("color_intrinsics", "intrinsics", "color", "camera"):
        if key in data and isinstance(data[key], dict):
            data = data[key]
            break
    try:
        if "intrinsic_matrix" in data:  # Open3D: 3x3 stored column-major
            k = np.asarray(data["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T
            return Intrinsics(int(data["width"]), int(data["height"]), k[0, 0], k[1, 1], k[0, 2], k[1, 2])
        cx = data["cx"] if "cx" in data else data["ppx"]
        cy = data["cy"] if "cy" in data else data["ppy"]
        return Intrinsics(int(data["width"]), int(data["height"]), float(data["fx"]), float(data["fy"]), float(cx), float(cy))
    except KeyError as missing:
        raise InputError(
            f"{source}: missing key {missing}; expected {{\"width\", \"height\", \"fx\", \"fy\", \"cx\", \"cy\"}} "
            "(Open3D intrinsic_matrix and RealSense ppx/ppy are also accepted)"
        ) from None
    except (TypeError, ValueError) as bad:
        raise InputError(f"{source}: invalid intrinsics ({bad})") from None


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Read intrinsics from a JSON file in any supported layout, or a YAML file (``.yaml``/``.yml``,
    the same keys, or ClearGrasp's ``xres``/``yres`` for the size)."""
    if Path(path).suffix.lower() in (".yaml", ".yml"):
        return intrinsics_from_dict(_read_yaml(Path(path)), source=str(path))
    data = read_json(path, "a JSON file with width, height, fx, fy, cx, cy")
    return intrinsics_from_dict(data, source=str(path))


def _read_yaml(path: Path) -> dict:
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: file not found; expected camera intrinsics (JSON or YAML)") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise InputError(f"{path}: not a readable YAML file ({str(err).splitlines()[0]})") from None
    if isinstance(data, dict) and "width" not in data and {"xres", "yres"} <= data.keys():
        data = {**data, "width": data["xres"], "height": data["yres"]}  # ClearGrasp's layout
    return data


def save_intrinsics(intrinsics: Intrinsics, path: str | Path) -> None:
    """Write ``{"width", "height", "fx", "fy", "cx", "cy"}`` JSON (atomically)."""
    write_json(path, intrinsics.to_dict())
