"""A connected RealSense camera (or a recording played as one) as a started ``rs.pipeline``.

:func:`open_camera` starts depth (z16) and colour (rgb8) streams and hands the pipeline to
:func:`specdepth.io.realsense.frames_from_pipeline`, the conversion ``.bag`` playback shares.
``playback=FILE`` plays a recording through the very same pipeline instead of a camera (real-time
pacing on, so the pipeline's syncer pairs frames as it does live): that is how the camera path is
tested without a camera.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from specdepth.errors import InputError
from specdepth.io.realsense import _import_rs, _one_line


@contextmanager
def open_camera(width: int = 848, height: int = 480, fps: int = 30, serial: str | None = None,
                playback: str | Path | None = None) -> Iterator[tuple[Any, Any]]:
    """Yield (pipeline, profile) of a started pipeline; stopped on exit.

    width, height, fps: the stream mode for both streams (a D435 does 848x480 and 1280x720 at
    30 fps for depth and colour; 848x480 is its best depth resolution). serial: which camera,
    when several are connected. playback: a recording to play instead (its own streams are used).
    """
    source = str(playback) if playback is not None else "RealSense camera"
    rs = _import_rs(source)
    config = rs.config()
    if playback is not None:
        if not Path(playback).is_file():
            raise InputError(f"{playback}: file not found; expected a RealSense recording (.bag)")
        config.enable_device_from_file(str(playback), repeat_playback=False)
    else:
        if not rs.context().query_devices():
            raise InputError("no RealSense camera found: connect one by USB 3 (or play a recording with --from-bag)")
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
    pipeline = rs.pipeline()
    try:
        profile = pipeline.start(config)
    except RuntimeError as err:
        raise InputError(f"{source}: cannot start the depth and colour streams ({_one_line(err)}); "
                         "check --width/--height/--fps against the camera's modes") from None
    try:
        yield pipeline, profile
    finally:
        pipeline.stop()
