"""Point clouds as binary little-endian PLY: float x, y, z (metres, OpenCV camera frame) and
optional uchar red, green, blue. Readable by Open3D, MeshLab and CloudCompare."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from specdepth.errors import InputError
from specdepth.io.atomic import atomic_write

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
    "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4",
    "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8",
}  # fmt: skip


def write_point_cloud_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Write float (N, 3) points in metres, with optional uint8 (N, 3) RGB colours. Atomic.

    One header and one contiguous structured-array write; N = 0 gives a valid empty cloud.
    """
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got shape {points.shape}")
    if not np.isfinite(points).all():
        raise ValueError("points contain NaN/inf; drop pixels without depth before writing")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.dtype != np.uint8 or colors.shape != points.shape:
            raise ValueError(f"colors must be uint8 (N, 3) like points {points.shape}, got {colors.dtype} {colors.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.empty(len(points), dtype=fields)
    vertices["x"], vertices["y"], vertices["z"] = points.T
    if colors is not None:
        vertices["red"], vertices["green"], vertices["blue"] = colors.T
    names = {"<f4": "float", "u1": "uchar"}
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment specdepth point cloud: metres, OpenCV camera frame (x right, y down, z forward)\n"
        f"element vertex {len(points)}\n"
        + "".join(f"property {names[t]} {name}\n" for name, t in fields)
        + "end_header\n"
    )
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        f.write(header.encode("ascii") + vertices.tobytes())


def read_point_cloud_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a binary little-endian PLY with one vertex element: float32 (N, 3) points and uint8
    (N, 3) colours (None when the file has none). Minimal: meant for the files we write."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise InputError(f"{path}: not a PLY file (no 'ply' / 'end_header' header)")
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fields, count, fmt = [], None, None
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            if count is not None or words[1] != "vertex":
                raise InputError(f"{path}: only PLY files with a single vertex element are supported")
            count = int(words[2])
        elif words[0] == "property" and len(words) == 3 and words[1] in _PLY_TYPES:
            fields.append((words[2], _PLY_TYPES[words[1]]))
        else:
            raise InputError(f"{path}: unsupported PLY header line '{line}'; expected the format specdepth writes")
    if fmt != "binary_little_endian" or count is None:
        raise InputError(f"{path}: PLY format {fmt}; only binary_little_endian vertex clouds are supported")
    names = [name for name, _ in fields]
    if not {"x", "y", "z"} <= set(names):
        raise InputError(f"{path}: PLY vertices have no x, y, z properties")
    dtype = np.dtype(fields)
    body = data[end + len(b"end_header\n") :]
    if len(body) < count * dtype.itemsize:
        raise InputError(f"{path}: PLY file is truncated ({len(body)} bytes for {count} vertices)")
    vertices = np.frombuffer(body, dtype=dtype, count=count)
    points = np.stack([vertices[c] for c in ("x", "y", "z")], axis=1).astype(np.float32)
    colors = None
    if {"red", "green", "blue"} <= set(names):
        colors = np.stack([vertices[c] for c in ("red", "green", "blue")], axis=1).astype(np.uint8)
    return points, colors
