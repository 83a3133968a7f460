"""The Intel RealSense D435's stereo rig, as the sensor models use it.

Frames and offsets (OpenCV axes: x right, y down, z forward; metres). The generator renders
the *colour* camera; the depth camera is the left IR imager. From the camera's own point of
view the D435 reads, left to right: colour, left IR, projector, right IR. A real D435 stores
``depth_to_color`` ≈ (+14.3, +0.6, +0.6) mm (``../shared/realdata/librealsense_d435_bag``), i.e.
the colour camera sits 14.3 mm to the left of the left imager; the right imager is one baseline
(50 mm) to the right of the left one; the projector lies between them (we take the midpoint:
Intel does not publish its position, and only its shadows depend on it).

Depth comes from disparity d = fx_ir · B / Z (pixels) over a fixed search of 126 disparities,
so nothing closer than fx_ir · B / 126 is measured; the matcher's subpixel error is ≈ 0.08 px
RMS, so σZ ≈ Z² · 0.08 / (fx_ir · B); depth is stored in 1 mm units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from specdepth.camera import Intrinsics

#: D435 colour stream focal length at 848x480, pixels (typical factory calibration; 69 deg HFOV).
D435_COLOR_FX_848 = 615.0
#: D435 depth (IR) focal length at 848x480, pixels (calibrated; DESIGN.md; 89 deg HFOV).
D435_DEPTH_FX_848 = 427.0
#: Depth (IR) focal length over colour focal length of a D435.
D435_IR_OVER_COLOR_FX = D435_DEPTH_FX_848 / D435_COLOR_FX_848
#: Camera presets that model the D435's colour stream (:mod:`specdepth.scene.presets`).
D435_COLOR_PRESETS = ("d435_424x240", "d435_848x480", "d435_1280x720")


@dataclass(frozen=True)
class D435Rig:
    """Geometry and matcher limits of a D435; every length in metres."""

    #: Distance between the two IR imagers' centres (right imager at +baseline_m in x).
    baseline_m: float = 0.050
    #: Left IR imager's centre in the colour camera frame (x right): 14.3 mm to the right.
    left_ir_in_color_m: tuple[float, float, float] = (0.0143, 0.0, 0.0)
    #: Projector centre along x from the left imager (between the imagers).
    projector_from_left_m: float = 0.025
    #: Disparity search range of the D435 ASIC, pixels (0 .. 125 are searched).
    disparity_search_px: int = 126
    #: Subpixel disparity noise of the matcher, pixels RMS.
    subpixel_rms_px: float = 0.08
    #: Depth unit of the raw stream (the 16-bit PNG step), metres.
    depth_unit_m: float = 0.001
    #: Farthest depth the D435 reports (its data sheet's ~10 m).
    max_range_m: float = 10.0

    @property
    def right_ir_in_color_m(self) -> np.ndarray:
        """Right IR imager's centre in the colour camera frame, metres, (3,)."""
        return np.asarray(self.left_ir_in_color_m) + np.array([self.baseline_m, 0.0, 0.0])

    @property
    def projector_in_color_m(self) -> np.ndarray:
        """Projector's centre in the colour camera frame, metres, (3,)."""
        return np.asarray(self.left_ir_in_color_m) + np.array([self.projector_from_left_m, 0.0, 0.0])

    def min_range_m(self, ir: Intrinsics) -> float:
        """Nearest measurable depth for IR intrinsics ``ir``: fx · B / (search - 1) metres."""
        return ir.fx * self.baseline_m / (self.disparity_search_px - 1)

    def depth_sigma_m(self, z_m, ir: Intrinsics):
        """Depth noise (1 sigma, metres) at depth ``z_m`` from the subpixel disparity noise."""
        z = np.asarray(z_m, dtype=np.float64)
        return z * z * self.subpixel_rms_px / (ir.fx * self.baseline_m)


def ir_intrinsics(color: Intrinsics, preset: str | None) -> Intrinsics:
    """Intrinsics of the IR imagers for a colour camera.

    For the D435 colour presets the IR imagers have the same pixel count and a wider view
    (fx × 427/615, centred), as on the real camera; for any other camera (``square256``,
    ``custom``) they copy the colour camera, so that the simulated depth covers the image."""
    if preset not in D435_COLOR_PRESETS:
        return color
    f = color.fx * D435_IR_OVER_COLOR_FX
    return Intrinsics(color.width, color.height, f, f, (color.width - 1) / 2.0, (color.height - 1) / 2.0)


def ir_intrinsics_of(camera: dict) -> Intrinsics:
    """IR intrinsics for a scene description's ``camera`` (its ``intrinsics`` and ``preset``)."""
    from specdepth.io.intrinsics import intrinsics_from_dict

    return ir_intrinsics(intrinsics_from_dict(camera["intrinsics"], "camera.intrinsics"), camera.get("preset"))
