"""The pinhole camera model: intrinsics, scaling and back-projection rays (files: specdepth.io)."""

from specdepth.camera.intrinsics import Intrinsics

__all__ = ["Intrinsics"]
