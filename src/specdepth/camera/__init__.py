"""Pinhole camera intrinsics: reading, writing, scaling and back-projection."""

from specdepth.camera.intrinsics import Intrinsics, load_intrinsics, save_intrinsics

__all__ = ["Intrinsics", "load_intrinsics", "save_intrinsics"]
