"""Pinhole intrinsics in the OpenCV convention (x right, y down, z forward; pixel centres at
integer coordinates, the top-left pixel's centre at (0, 0)).

On disk the project writes ``{"width", "height", "fx", "fy", "cx", "cy"}`` (pixels). It also
reads Open3D's ``PinholeCameraIntrinsic`` JSON (``{"width", "height", "intrinsic_matrix": [9
values, column-major]}``) and RealSense names (``ppx``/``ppy`` for cx/cy), optionally nested
under a key such as ``"color_intrinsics"``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from specdepth.errors import InputError
from specdepth.jsonfile import read_json, write_json


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: image size in pixels, focal lengths and principal point in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not all(math.isfinite(v) for v in values) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be finite and positive, got fx={self.fx}, fy={self.fy}")

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the numpy shape of an image from this camera."""
        return (self.height, self.width)

    @property
    def matrix(self) -> np.ndarray:
        """3x3 camera matrix K (float64)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same camera resampled to ``width`` x ``height`` pixels.

        Pixel centres map as u' = (u + 0.5) * sx - 0.5, so cx' = (cx + 0.5) * sx - 0.5.
        """
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def rays(self) -> np.ndarray:
        """Per-pixel ray directions with z = 1: float64 (H, W, 3), ((u-cx)/fx, (v-cy)/fy, 1).

        A pixel with planar depth z back-projects to ``z * rays()[v, u]`` (metres).
        """
        u = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        rays = np.empty((self.height, self.width, 3), dtype=np.float64)
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays

    def to_dict(self) -> dict:
        return asdict(self)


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
