"""Fixtures shared by several test folders."""

import gc
from pathlib import Path

import numpy as np
import pytest


def write_recording(path, depth_frames, color_frames=None, depth_scale=0.001, color_format="rgb8", fps=(30, 30),
                    camera=(8, 6, 10.0, 10.0, 3.5, 2.5)):
    """Record ``[(timestamp_ms, image), ...]`` per stream with a software device; returns the
    path written. librealsense 2.56+ writes ROS 2 .db3 files only (it refuses a .bag name).
    camera: (width, height, fx, fy, cx, cy) of both streams (identity extrinsics)."""
    rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 is not importable (install specdepth[realsense])")
    W, H, fx, fy, cx, cy = camera

    def intrinsics():
        k = rs.intrinsics()
        k.width, k.height, k.ppx, k.ppy, k.fx, k.fy = W, H, cx, cy, fx, fy
        k.model, k.coeffs = rs.distortion.none, [0.0] * 5
        return k

    def add_stream(sensor, kind, uid, rate, bpp, fmt):
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid, stream.width, stream.height = kind, 0, uid, W, H
        stream.fps, stream.bpp, stream.fmt, stream.intrinsics = rate, bpp, fmt, intrinsics()
        return sensor.add_video_stream(stream)

    device = rs.software_device()
    depth_sensor = device.add_sensor("Depth")
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_scale)
    depth_profile = add_stream(depth_sensor, rs.stream.depth, 0, fps[0], 2, rs.format.z16)
    events = [(t, 0, depth_sensor, depth_profile, image, 2) for t, image in depth_frames]
    if color_frames is not None:
        color_sensor = device.add_sensor("Color")
        bpp = {"rgb8": 3, "bgr8": 3, "rgba8": 4}[color_format]
        color_profile = add_stream(color_sensor, rs.stream.color, 1, fps[1], bpp, getattr(rs.format, color_format))
        # same intrinsics, identity extrinsics: alignment maps every pixel onto itself
        identity = rs.extrinsics()
        identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        depth_profile.register_extrinsics_to(color_profile, identity)
        events += [(t, 1, color_sensor, color_profile, image, bpp) for t, image in color_frames]
    try:
        recorder = rs.recorder(str(path), device)
    except RuntimeError as err:
        if ".db3" not in str(err):
            raise
        path = Path(path).with_suffix(".db3")
        recorder = rs.recorder(str(path), device)
    recording = recorder.query_sensors()
    queue = rs.frame_queue(1000, True)
    for sensor in recording:
        sensor.open(sensor.get_stream_profiles()[0])
        sensor.start(queue)
    numbers = [0, 0]
    for t, stream, sensor, profile, image, bpp in sorted(events, key=lambda e: (e[0], e[1])):
        frame = rs.software_video_frame()
        frame.pixels = np.ascontiguousarray(image)
        frame.bpp, frame.stride = bpp, W * bpp
        frame.timestamp, frame.frame_number = t, numbers[stream]
        frame.domain = rs.timestamp_domain.hardware_clock
        frame.profile = profile.as_video_stream_profile()
        if stream == 0:
            frame.depth_units = depth_scale
        sensor.on_video_frame(frame)
        numbers[stream] += 1
    for sensor in recording:
        sensor.stop()
        sensor.close()
    del recording, recorder, queue, events
    gc.collect()  # the file is finalised when the recorder is destroyed
    return path


@pytest.fixture(scope="session")
def record_realsense():
    """``record_realsense(path, depth_frames, color_frames=None, ...)`` writes a RealSense
    recording with a software device (see :func:`write_recording`); skips without pyrealsense2."""
    return write_recording
