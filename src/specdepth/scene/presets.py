"""Camera presets for the scene generator: each returns :class:`~specdepth.camera.Intrinsics`.

All presets are ideal pinholes (fx = fy, no distortion) with the principal point at the image
centre, which in the OpenCV pixel convention (top-left pixel centre at (0, 0)) is
``((width - 1) / 2, (height - 1) / 2)``. FOVs below are edge-to-edge: HFOV = 2 atan(W / (2 fx)).

- ``square256``: the thesis's 256x256 renders (III.2). The thesis does not state a lens, so we
  take Blender's default camera (50 mm lens, 36 mm sensor): fx = 256 * 50 / 36 = 355.6 px,
  HFOV = VFOV = 2 atan(18 / 50) = 39.6 deg. A close-range table scene fills it well at 0.3-0.8 m.
- ``d435_424x240``, ``d435_848x480``, ``d435_1280x720``: the RealSense D435 *colour* stream,
  fx = fy = 615 px at 848x480 (HFOV 69.2 deg, VFOV 42.6 deg, the colour camera's nominal
  69 x 42 deg), scaled to the other sizes. We chose the colour camera, not the depth camera
  (calibrated fx ~ 427 px at 848x480, ~ 89 deg HFOV), because the generator renders the colour
  image that the networks see, and RealSense users align depth to colour; the stereo-IR
  simulation (the ``sensor`` layer) should use :data:`specdepth.sensor.d435.D435_DEPTH_FX_848` for its IR views.
"""

from __future__ import annotations

import math

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.sensor.d435 import D435_COLOR_FX_848

#: Blender's default camera: 50 mm lens on a 36 mm wide sensor.
BLENDER_DEFAULT_LENS_MM = 50.0
BLENDER_DEFAULT_SENSOR_MM = 36.0


def _centred(width: int, height: int, f: float) -> Intrinsics:
    return Intrinsics(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def _square256() -> Intrinsics:
    return _centred(256, 256, 256 * BLENDER_DEFAULT_LENS_MM / BLENDER_DEFAULT_SENSOR_MM)


def _d435(width: int, height: int) -> Intrinsics:
    # Focal length scales with the image width (the D435 modes keep the 16:9 sensor crop).
    return _centred(width, height, D435_COLOR_FX_848 * width / 848.0)


PRESETS = {
    "square256": _square256,
    "d435_424x240": lambda: _d435(424, 240),
    "d435_848x480": lambda: _d435(848, 480),
    "d435_1280x720": lambda: _d435(1280, 720),
}
PRESET_NAMES = tuple(PRESETS)


def preset(name: str) -> Intrinsics:
    """Intrinsics of the named preset; an unknown name raises InputError listing the valid ones."""
    try:
        return PRESETS[name]()
    except (KeyError, TypeError):
        raise InputError(
            f"unknown camera preset {name!r}; choose one of {', '.join(PRESET_NAMES)} "
            "(or custom(width, height, fov_deg))"
        ) from None


def custom(width: int, height: int, fov_deg: float) -> Intrinsics:
    """Centred pinhole of ``width`` x ``height`` pixels with horizontal FOV ``fov_deg`` degrees."""
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise InputError(f"custom camera: width and height must be positive integers, got {width}x{height}")
    if not (isinstance(fov_deg, (int, float)) and 0.0 < fov_deg < 180.0):
        raise InputError(f"custom camera: fov_deg must be in (0, 180) degrees, got {fov_deg}")
    return _centred(width, height, width / (2.0 * math.tan(math.radians(fov_deg) / 2.0)))


def fov_deg(k: Intrinsics) -> tuple[float, float]:
    """(horizontal, vertical) edge-to-edge field of view of ``k`` in degrees."""
    return (
        math.degrees(2.0 * math.atan(k.width / (2.0 * k.fx))),
        math.degrees(2.0 * math.atan(k.height / (2.0 * k.fy))),
    )
