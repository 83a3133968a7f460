"""Checks on user-given paths and arrays that turn into one-line InputErrors."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.errors import InputError


def prepare_output_dir(out_dir: Path, inputs: list[Path], outputs: tuple[str, ...]) -> Path:
    """Create ``out_dir`` if needed; refuse a file in its place and any output that would
    overwrite one of ``inputs``."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: the output folder is a file; pass a folder with -o")
    inputs_resolved = {p.resolve() for p in inputs}
    for name in outputs:
        if (out_dir / name).resolve() in inputs_resolved:
            raise InputError(f"{out_dir / name}: writing the output would overwrite an input; choose another -o folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"{out_dir}: cannot create the output folder ({err.strerror})") from None
    return out_dir


def check_same_size(reference: tuple[int, int], reference_path: Path, shape: tuple[int, ...], path: Path) -> None:
    if tuple(shape[:2]) != tuple(reference):
        raise InputError(f"{path}: size {shape[1]}x{shape[0]} differs from {reference_path} "
                         f"({reference[1]}x{reference[0]}); colour, depth, normals and boundaries must be aligned "
                         "and of one size")


def matching_intrinsics(intrinsics: Intrinsics, shape: tuple[int, int], path: Path, allow_scaling: bool) -> Intrinsics:
    """The intrinsics for an image of ``shape``; scaled only when the user allowed it."""
    if intrinsics.shape == tuple(shape):
        return intrinsics
    if not allow_scaling:
        raise InputError(f"{path}: intrinsics are for {intrinsics.width}x{intrinsics.height} but the depth is "
                         f"{shape[1]}x{shape[0]}; pass --scale-intrinsics to rescale them")
    return intrinsics.scaled(shape[1], shape[0])


def check_has_depth(depth: np.ndarray, path: Path) -> None:
    if not np.any(depth > 0):
        raise InputError(f"{path}: the depth map is empty (no pixel > 0); nothing to complete from")
