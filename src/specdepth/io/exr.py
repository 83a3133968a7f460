"""OpenEXR channels as float32 arrays (OpenEXR 3.x ``OpenEXR.File`` API)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import OpenEXR

from specdepth.errors import InputError
from specdepth.io.atomic import atomic_write


def read_exr(path: str | Path) -> dict[str, np.ndarray]:
    """Read every channel of every part of an EXR file: ``{name: float32 (H, W)}``.

    Half-float and integer channels are converted to float32. Names are as stored, e.g. ``"Z"``,
    ``"R"``, or ``"ViewLayer.Depth.Z"`` in a multi-layer file (Blender 5.0 writes one part per
    pass); a name already taken by an earlier part gets the prefix ``"part<i>."``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as exr:
            # Copy inside the block: the pixel buffers belong to the open file.
            channels = {}
            for i, part in enumerate(exr.parts):
                for name, ch in part.channels.items():
                    channels[name if name not in channels else f"part{i}.{name}"] = np.array(ch.pixels, dtype=np.float32)
    except (RuntimeError, ValueError, TypeError) as err:
        message = " ".join(str(err).split())
        raise InputError(f"{path}: not a readable OpenEXR file ({message})") from None
    if not channels:
        raise InputError(f"{path}: the EXR file has no channels")
    bad = [name for name, pixels in channels.items() if pixels.ndim != 2]
    if bad:
        raise InputError(f"{path}: EXR channels {bad} are not 2-D images; expected (H, W) channels")
    return channels


def write_exr(path: str | Path, channels: Mapping[str, np.ndarray]) -> None:
    """Write ``{name: (H, W) array}`` as a float32, ZIP-compressed, single-part scanline EXR.

    All channels must have the same (H, W) shape. The write is atomic.
    """
    if not channels:
        raise ValueError("write_exr needs at least one channel")
    arrays = {name: np.ascontiguousarray(values, dtype=np.float32) for name, values in channels.items()}
    shapes = {name: a.shape for name, a in arrays.items()}
    if any(len(s) != 2 for s in shapes.values()) or len(set(shapes.values())) != 1:
        raise ValueError(f"EXR channels must be 2-D arrays of one shape (H, W), got {shapes}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_write(path) as tmp:
        with OpenEXR.File(header, arrays) as exr:
            exr.write(str(tmp))
