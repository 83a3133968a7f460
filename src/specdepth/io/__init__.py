"""specdepth.io: readers and writers for every file the project touches.

Units and layouts follow the conventions in :mod:`specdepth`: depth float32 (H, W) metres with
0 = no depth; normals float32 (H, W, 3) unit vectors, OpenCV camera frame, towards the camera;
boundaries float32 (H, W) in [0, 1]; colour uint8 (H, W, 3) RGB. Readers raise
:class:`specdepth.errors.InputError` naming the file; writers are atomic (see :func:`atomic_write`)
and raise ValueError for data that breaks the conventions.
RealSense playback (:func:`read_bag`) needs the optional ``[realsense]`` extra.
"""

from specdepth.io.atomic import atomic_write
from specdepth.io.boundaries import read_boundaries, write_boundaries_png
from specdepth.io.color import read_color, write_color
from specdepth.io.depth import read_depth, write_depth, write_depth_exr, write_depth_npy, write_depth_png
from specdepth.io.exr import read_exr, write_exr
from specdepth.io.frame import RGBDFrame
from specdepth.io.normals import normals_to_rgb, read_normals, write_normals_exr, write_normals_npy, write_normals_png
from specdepth.io.ply import read_point_cloud_ply, write_point_cloud_ply
from specdepth.io.realsense import bag_info, frames_from_pipeline, read_bag

__all__ = [
    "RGBDFrame",
    "atomic_write",
    "bag_info",
    "frames_from_pipeline",
    "normals_to_rgb",
    "read_bag",
    "read_boundaries",
    "read_color",
    "read_depth",
    "read_exr",
    "read_normals",
    "read_point_cloud_ply",
    "write_boundaries_png",
    "write_color",
    "write_depth",
    "write_depth_exr",
    "write_depth_npy",
    "write_depth_png",
    "write_exr",
    "write_normals_exr",
    "write_normals_npy",
    "write_normals_png",
    "write_point_cloud_ply",
]
