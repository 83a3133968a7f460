"""RealSense recordings played back through pyrealsense2, as :class:`RGBDFrame` objects.

Reads ROS-bag recordings (``.bag``; librealsense 2.56+ records ROS 2 ``.db3`` files, which play
back the same way). pyrealsense2 is the optional ``[realsense]`` extra, imported only when a
function here is called. Each frame: the depth sensor's raw z16 units * its depth scale (metres,
0 = no depth), colour as uint8 RGB whatever the stream format, and by default depth aligned to the
colour camera with ``rs.align`` (so the intrinsics are the colour stream's). The optional temporal
filter is the SDK's ``rs.temporal_filter`` (thesis III: it fills and steadies depth from the
previous frames; static scenes only); it runs on the raw depth before alignment, as the SDK
recommends, on every frame in order, warm-up and unselected frames included, so its history is
the same whichever frames are kept. Intrinsics carry no distortion model: the D435's streams
report zero coefficients (another camera's small lens distortion is ignored).

A live camera shares the conversion: start an ``rs.pipeline`` and pass it to
:func:`frames_from_pipeline`.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.io.frame import RGBDFrame

_POLL_MS = 50  # playback: how long one wait for a frame lasts before checking for the end
_STALL_MS = 10000  # playback: no frame for this long while still playing is an error, not a hang
# playback: after the file reports "stopped", wait this long for the SDK threads' last callbacks
# (a short grace loses the last frames on a loaded machine: docs/io/notes.md)
_END_GRACE_MS = 600
_QUEUE_FRAMES = 8  # frames read ahead of the conversion (bounds memory on long recordings)
_INSTALL_HINT = "install the realsense extra: pip install 'specdepth[realsense]' (and Debian's libusb-1.0-0)"


def _import_rs(source: object) -> Any:
    try:
        import pyrealsense2 as rs
    except (ImportError, OSError) as err:  # OSError: libusb-1.0 missing from the system
        reason = " ".join(str(err).split())
        raise InputError(f"{source}: reading RealSense data needs pyrealsense2 ({reason}); {_INSTALL_HINT}") from None
    return rs


def read_bag(
    path: str | Path,
    frames: int | Sequence[int] | None = None,
    align_to_color: bool = True,
    temporal_filter: bool = False,
    warmup_frames: int = 0,
) -> Iterator[RGBDFrame]:
    """Iterate over the RGB-D frames of a RealSense recording.

    frames: None for all frames; an int N for the first N frames after the warm-up; a list of
        frame indices (0 = the file's first depth + colour pair, warm-up frames counted). Indices
        past the end raise InputError once the file is exhausted.
    align_to_color: depth resampled onto the colour camera's pixels (intrinsics = colour's);
        False keeps depth in the depth camera (intrinsics = depth's) and colour unregistered.
    temporal_filter: apply ``rs.temporal_filter`` to every frame in order (see module notes).
    warmup_frames: skip this many frames first (the thesis skipped 20 to let auto-exposure
        settle); they still feed the temporal filter.

    Each depth frame is paired with the colour frame nearest in time (within one frame period of
    the slower stream); frames left without a partner are skipped. The file is opened now (a
    missing or invalid file, or one without depth and colour streams, raises InputError naming
    it) and played without real-time pacing, so no frame is dropped; iteration ends at the end
    of the file. The returned iterator is also a context manager; ``close()`` stops early.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found; expected a RealSense recording (.bag)")
    rs = _import_rs(path)
    _check_selection(frames, warmup_frames, path)
    playback = _BagPlayback(rs, path)
    try:
        frames_iter = _rgbd_frames(
            rs,
            playback.framesets(),
            playback.depth_scale,
            frames=frames,
            align_to_color=align_to_color,
            temporal_filter=temporal_filter,
            warmup_frames=warmup_frames,
            source=str(path),
        )
    except BaseException:
        playback.close()
        raise
    return _ClosingIterator(frames_iter, playback.close)


def frames_from_pipeline(
    pipeline: Any,
    profile: Any,
    *,
    frames: int | Sequence[int] | None = None,
    align_to_color: bool = True,
    temporal_filter: bool = False,
    warmup_frames: int = 0,
    source: str = "RealSense camera",
    timeout_ms: int = 5000,
) -> Iterator[RGBDFrame]:
    """Convert the framesets of a started ``rs.pipeline`` (``profile`` = what ``start`` returned).

    Meant for live cameras, whose framesets the pipeline's syncer pairs: runs until ``frames``
    are done, or for ever with frames=None; InputError when no frame arrives within
    ``timeout_ms``. (A playback pipeline also works and ends at the end of the file, but use
    :func:`read_bag` for files: without real-time pacing the pipeline's syncer can pair colour
    with the wrong depth frame.) ``frames``, ``align_to_color``, ``temporal_filter`` and
    ``warmup_frames`` as in :func:`read_bag`; ``source`` names the input in error messages.
    Framesets that lack depth or colour (the first ones of a live stream) are skipped and not
    counted. The caller owns the pipeline and stops it.
    """
    rs = _import_rs(source)
    _check_selection(frames, warmup_frames, source)
    device = profile.get_device()
    _depth_and_color_profiles(rs, profile.get_streams(), source)
    return _rgbd_frames(
        rs,
        _pipeline_framesets(rs, pipeline, device.as_playback() if device.is_playback() else None, timeout_ms, source),
        _depth_scale(rs, device, source),
        frames=frames,
        align_to_color=align_to_color,
        temporal_filter=temporal_filter,
        warmup_frames=warmup_frames,
        source=source,
    )


def bag_info(path: str | Path, count_frames: bool = False) -> dict:
    """Describe a recording without decoding it.

    Returns ``{"path", "device", "serial", "duration_s", "depth_scale", "streams", "frames"}``;
    each stream is ``{"stream", "index", "format", "fps", "width", "height", "intrinsics"}``
    (intrinsics as ``{"width", "height", "fx", "fy", "cx", "cy"}``, pixels). ``frames`` (the
    number of depth + colour pairs :func:`read_bag` yields) is None unless ``count_frames`` is
    set, which plays the file through (cost: reading every frame).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found; expected a RealSense recording (.bag)")
    rs = _import_rs(path)
    context = rs.context()
    device = _load_playback(rs, context, path)
    try:
        streams = []
        for sensor in device.query_sensors():
            for stream_profile in sensor.get_stream_profiles():
                entry = {
                    "stream": stream_profile.stream_type().name,
                    "index": stream_profile.stream_index(),
                    "format": stream_profile.format().name,
                    "fps": stream_profile.fps(),
                }
                if stream_profile.is_video_stream_profile():
                    video = stream_profile.as_video_stream_profile()
                    entry.update(
                        width=video.width(), height=video.height(), intrinsics=_intrinsics(video.get_intrinsics()).to_dict()
                    )
                streams.append(entry)
        try:
            depth_scale = _depth_scale(rs, device, path)
        except InputError:
            depth_scale = None
        info = {
            "path": str(path),
            "device": _camera_info(rs, device, "name"),
            "serial": _camera_info(rs, device, "serial_number"),
            "duration_s": device.as_playback().get_duration().total_seconds(),
            "depth_scale": depth_scale,
            "streams": streams,
            "frames": None,
        }
    finally:
        del device
        context.unload_device(str(path))
    if count_frames:
        info["frames"] = sum(1 for _ in read_bag(path, align_to_color=False))
    return info


def _load_playback(rs: Any, context: Any, path: Path) -> Any:
    try:
        device = context.load_device(str(path))
        device.as_playback()
    except RuntimeError as err:
        raise InputError(f"{path}: not a readable RealSense recording ({_one_line(err)})") from None
    return device


class _BagPlayback:
    """A recording's depth and colour sensors, started without real-time pacing.

    Why not ``rs.pipeline``: its syncer, fed as fast as the file can be read, sometimes pairs
    every colour frame with the last depth frame of the file (on short recordings).
    Reading the two sensors ourselves, with back-pressure (the playback waits while our queue is
    full) and pairing by timestamp, gives every pair exactly once and in order.
    """

    def __init__(self, rs: Any, path: Path) -> None:
        self._rs = rs
        self._path = path
        self._context = rs.context()
        self._device = _load_playback(rs, self._context, path)
        self._playback = self._device.as_playback()
        # Frames handed over by the SDK's threads. Blocking in the callback is what holds a
        # non-real-time playback back, but only once resume() has returned: resume() waits for
        # the reader, so a callback blocked before then would stall it.
        self._pending: deque[Any] = deque()
        self._room = threading.Condition()
        self._armed = False
        self._stopping = False
        self._started: list[Any] = []
        # Composes a (depth, colour) pair into one frameset, which align and the filters take.
        self._pair: tuple[Any, Any] | None = None
        self._composed = rs.frame_queue(2)
        self._composer = rs.processing_block(self._compose)
        self._composer.start(self._composed)
        try:
            # The first depth and the first colour stream, grouped by sensor (on some cameras,
            # e.g. the D405, one sensor gives both).
            chosen: dict[Any, Any] = {}
            per_sensor: list[tuple[Any, list[Any]]] = []
            for sensor in self._device.query_sensors():
                mine = []
                for stream_profile in sensor.get_stream_profiles():
                    kind = stream_profile.stream_type()
                    if kind in (rs.stream.depth, rs.stream.color) and kind not in chosen:
                        chosen[kind] = stream_profile
                        mine.append(stream_profile)
                if mine:
                    per_sensor.append((sensor, mine))
            _depth_and_color_profiles(rs, list(chosen.values()), path)
            self.depth_scale = _depth_scale(rs, self._device, path)
            self._playback.set_real_time(False)
            self._playback.pause()  # start both streams before the first frame is read
            for sensor, profiles in per_sensor:
                sensor.open(profiles)
                sensor.start(self._on_frame)
                self._started.append(sensor)
            self._playback.resume()
            with self._room:
                self._armed = True
        except RuntimeError as err:
            self.close()
            raise InputError(f"{path}: could not play the recording ({_one_line(err)})") from None
        except BaseException:
            self.close()
            raise

    def _on_frame(self, frame: Any) -> None:
        # Runs on an SDK thread; waiting here holds the (non-real-time) playback back.
        with self._room:
            while self._armed and not self._stopping and len(self._pending) >= _QUEUE_FRAMES:
                self._room.wait(_POLL_MS / 1000)
            if not self._stopping:
                self._pending.append(frame)
                self._room.notify_all()

    def _compose(self, frame: Any, source: Any) -> None:
        source.frame_ready(source.allocate_composite_frame(list(self._pair)))

    def _frames(self) -> Iterator[Any]:
        """Frames of both streams as read, until the playback stops and the queue is empty."""
        stopped_polls = idle_polls = 0
        while True:
            with self._room:
                if not self._pending:
                    self._room.wait(_POLL_MS / 1000)
                frame = self._pending.popleft() if self._pending else None
                self._room.notify_all()
            if frame is not None:
                stopped_polls = idle_polls = 0
                yield frame
            elif self._playback.current_status() == self._rs.playback_status.stopped:
                stopped_polls += 1
                if stopped_polls * _POLL_MS >= _END_GRACE_MS:  # the last callbacks may still be on their way
                    return
            else:
                idle_polls += 1
                if idle_polls * _POLL_MS >= _STALL_MS:
                    raise InputError(
                        f"{self._path}: playback stalled (no frame for {_STALL_MS / 1000:g} s); the file may be damaged"
                    )

    def framesets(self) -> Iterator[Any]:
        """(depth, colour) framesets in time order, each depth frame paired with the colour frame
        nearest in time, at most one frame period of the slower stream apart."""
        rs = self._rs
        pending: dict[Any, list[Any]] = {rs.stream.depth: [], rs.stream.color: []}
        ended = False
        frames = self._frames()
        while True:
            frame = next(frames, None)
            if frame is None:
                ended = True
            else:
                pending[frame.get_profile().stream_type()].append(frame)
            depth, color = pending[rs.stream.depth], pending[rs.stream.color]
            while depth and color:
                t_depth, t_color = depth[0].get_timestamp(), color[0].get_timestamp()
                earlier, later_time = (depth, t_color) if t_depth <= t_color else (color, t_depth)
                later = color if earlier is depth else depth
                if len(earlier) < 2 and not ended and len(later) <= _QUEUE_FRAMES:
                    break  # the earlier stream's next frame might be closer: wait (a little) for it
                gap = abs(earlier[0].get_timestamp() - later_time)
                if len(earlier) >= 2 and abs(earlier[1].get_timestamp() - later_time) <= gap:
                    earlier.pop(0)
                    continue
                period_ms = 1000.0 / max(1, min(depth[0].get_profile().fps(), color[0].get_profile().fps()))
                if abs(t_depth - t_color) <= period_ms:
                    yield self._frameset(depth.pop(0), color.pop(0))
                else:
                    earlier.pop(0)  # no partner for it
            if ended:
                return

    def _frameset(self, depth: Any, color: Any) -> Any:
        self._pair = (depth, color)
        self._composer.invoke(depth)
        ok, frameset = self._composed.try_wait_for_frame(1000)
        self._pair = None
        if not ok:
            raise InputError(f"{self._path}: could not pair depth and colour frames")
        return frameset.as_frameset()

    def close(self) -> None:
        with self._room:
            self._stopping = True
            self._room.notify_all()
        for sensor in self._started:
            try:
                sensor.stop()
                sensor.close()
            except RuntimeError:
                pass
        self._started = []
        with self._room:
            self._pending.clear()
        if self._device is not None:
            self._device = self._playback = None
            try:
                self._context.unload_device(str(self._path))
            except RuntimeError:
                pass


class _ClosingIterator(Iterator[RGBDFrame]):
    """Iterator that calls ``close`` once when exhausted, on error, when closed or collected."""

    def __init__(self, frames: Iterator[RGBDFrame], close: Any) -> None:
        self._frames = frames
        self._close = close

    def __iter__(self) -> "_ClosingIterator":
        return self

    def __next__(self) -> RGBDFrame:
        if self._close is None:
            raise StopIteration
        try:
            return next(self._frames)
        except BaseException:  # StopIteration included: release the file as soon as it is done
            self.close()
            raise

    def close(self) -> None:
        if self._close is not None:
            close, self._close = self._close, None
            getattr(self._frames, "close", lambda: None)()
            close()

    def __enter__(self) -> "_ClosingIterator":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def _rgbd_frames(
    rs: Any,
    framesets: Iterator[Any],
    depth_scale: float,
    *,
    frames: int | Sequence[int] | None,
    align_to_color: bool,
    temporal_filter: bool,
    warmup_frames: int,
    source: str,
) -> Iterator[RGBDFrame]:
    """The conversion shared by files and cameras: count, filter, select, align, convert."""
    align = rs.align(rs.stream.color) if align_to_color else None
    temporal = rs.temporal_filter() if temporal_filter else None
    wanted, last = _selection(frames, warmup_frames)
    if frames is not None and (frames == 0 or (not isinstance(frames, int) and len(frames) == 0)):
        return

    index = -1
    yielded: set[int] = set()
    while last is None or index < last:
        frameset = next(framesets, None)
        if frameset is None:
            break
        if not (frameset.get_depth_frame() and frameset.get_color_frame()):
            continue
        index += 1
        timestamp_ms = float(frameset.get_depth_frame().get_timestamp())
        if temporal is not None:
            # Process framesets, not lone depth frames: the filter passes colour through, and the
            # result can still be aligned.
            frameset = temporal.process(frameset).as_frameset()
        if not wanted(index):
            continue
        if align is not None:
            frameset = align.process(frameset)
        yielded.add(index)
        yield _to_rgbd(rs, frameset, depth_scale, index, timestamp_ms, source)

    if index < 0:
        raise InputError(f"{source}: the recording holds no frames with both depth and colour")
    if frames is not None and not isinstance(frames, int):
        missing = sorted(set(frames) - yielded)
        if missing:
            raise InputError(f"{source}: frames {missing} requested but the recording has only {index + 1} frames")


def _pipeline_framesets(rs: Any, pipeline: Any, playback: Any, timeout_ms: int, source: str) -> Iterator[Any]:
    while True:
        frameset = _next_frameset(rs, pipeline, playback, timeout_ms, source)
        if frameset is None:
            return
        yield frameset


def _check_selection(frames: int | Sequence[int] | None, warmup_frames: int, source: object) -> None:
    if not isinstance(warmup_frames, int) or warmup_frames < 0:
        raise InputError(f"{source}: warm-up frames must be a whole number >= 0, got {warmup_frames!r}")
    if frames is None:
        return
    if isinstance(frames, bool) or not (isinstance(frames, int) or all(isinstance(i, int) for i in frames)):
        raise InputError(f"{source}: frames must be a count or a list of frame indices, got {frames!r}")
    if isinstance(frames, int):
        if frames < 0:
            raise InputError(f"{source}: the number of frames must be >= 0, got {frames}")
        return
    early = sorted(i for i in frames if i < warmup_frames)
    if early:
        raise InputError(f"{source}: frames {early} fall inside the {warmup_frames} warm-up frames; choose later frames")


def _selection(frames: int | Sequence[int] | None, warmup_frames: int):
    """(is this index wanted?, last index needed or None for no end)."""
    if frames is None:
        return (lambda i: i >= warmup_frames), None
    if isinstance(frames, int):
        return (lambda i: warmup_frames <= i < warmup_frames + frames), warmup_frames + frames - 1
    chosen = set(frames)
    return chosen.__contains__, (max(chosen) if chosen else -1)


def _next_frameset(rs: Any, pipeline: Any, playback: Any, timeout_ms: int, source: str) -> Any:
    """The next frameset, or None at the end of a recording. Never blocks for ever."""
    if playback is None:
        ok, frameset = pipeline.try_wait_for_frames(timeout_ms)
        if not ok:
            raise InputError(f"{source}: no frames for {timeout_ms / 1000:g} s; check the camera's USB connection")
        return frameset
    waited = stopped_polls = 0
    while True:
        ok, frameset = pipeline.try_wait_for_frames(_POLL_MS)
        if ok:
            return frameset
        # Stopped means the reader reached the end; one more empty poll makes sure the last
        # frameset is not still on its way through the syncer.
        if playback.current_status() == rs.playback_status.stopped:
            stopped_polls += 1
            if stopped_polls >= 2:
                return None
        waited += _POLL_MS
        if waited >= timeout_ms:
            raise InputError(f"{source}: playback stalled (no frame for {timeout_ms / 1000:g} s); the file may be damaged")


def _depth_and_color_profiles(rs: Any, stream_profiles: Sequence[Any], source: object) -> tuple[Any, Any]:
    streams = {s.stream_type(): s for s in stream_profiles}
    missing = [name for name, kind in (("depth", rs.stream.depth), ("colour", rs.stream.color)) if kind not in streams]
    if missing:
        found = ", ".join(sorted(s.name for s in streams)) or "none"
        raise InputError(
            f"{source}: the recording has no {' or '.join(missing)} stream (streams: {found}); record depth and colour"
        )
    return streams[rs.stream.depth], streams[rs.stream.color]


def _depth_scale(rs: Any, device: Any, source: object) -> float:
    try:
        scale = device.first_depth_sensor().get_depth_scale()
    except RuntimeError as err:
        raise InputError(f"{source}: no depth sensor with a depth scale ({_one_line(err)})") from None
    # The SDK stores the scale as float32: report its shortest decimal (0.001, not 0.0010000000474974513).
    scale = float(str(np.float32(scale)))
    if not (math.isfinite(scale) and scale > 0):
        raise InputError(f"{source}: invalid depth scale {scale}")
    return scale


def _to_rgbd(rs: Any, frameset: Any, depth_scale: float, index: int, timestamp_ms: float, source: str) -> RGBDFrame:
    depth_frame = frameset.get_depth_frame()
    color_frame = frameset.get_color_frame()
    depth_format = depth_frame.get_profile().format()
    if depth_format != rs.format.z16:
        raise InputError(f"{source}: depth stream format {depth_format.name} is not supported; expected z16")
    width = depth_frame.get_width()
    units = _pixel_bytes(depth_frame).view("<u2")[:, :width]
    depth = (units.astype(np.float64) * depth_scale).astype(np.float32)
    color = pixels_to_rgb(
        _pixel_bytes(color_frame), color_frame.get_width(), color_frame.get_profile().format().name, source
    )
    intrinsics = _intrinsics(depth_frame.get_profile().as_video_stream_profile().get_intrinsics())
    return RGBDFrame(
        color=color,
        depth=depth,
        intrinsics=intrinsics,
        depth_scale=depth_scale,
        index=index,
        timestamp_ms=timestamp_ms,
    )


def _pixel_bytes(frame: Any) -> np.ndarray:
    """A video frame's bytes as uint8 (H, stride), copied so the SDK frame can be released."""
    data = np.frombuffer(frame.get_data(), dtype=np.uint8)
    height, stride = frame.get_height(), frame.get_stride_in_bytes()
    return data[: height * stride].reshape(height, stride).copy()


def pixels_to_rgb(pixels: np.ndarray, width: int, fmt: str, source: object = "colour stream") -> np.ndarray:
    """Colour-stream bytes, uint8 (H, >= width * bytes per pixel), to uint8 (H, width, 3) RGB.

    ``fmt`` is the SDK's format name: rgb8, bgr8, rgba8, bgra8, yuyv or uyvy.
    """
    height = pixels.shape[0]
    bytes_per_pixel = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "yuyv": 2, "uyvy": 2}.get(fmt)
    if bytes_per_pixel is None:
        raise InputError(f"{source}: colour format {fmt} is not supported; record rgb8, bgr8, rgba8, bgra8 or yuyv")
    image = np.ascontiguousarray(pixels[:, : width * bytes_per_pixel]).reshape(height, width, bytes_per_pixel)
    if fmt == "rgb8":
        return image
    if fmt == "bgr8":
        return np.ascontiguousarray(image[:, :, ::-1])
    if fmt == "rgba8":
        return np.ascontiguousarray(image[:, :, :3])
    if fmt == "bgra8":
        return np.ascontiguousarray(image[:, :, 2::-1])
    code = cv2.COLOR_YUV2RGB_YUYV if fmt == "yuyv" else cv2.COLOR_YUV2RGB_UYVY
    return cv2.cvtColor(image, code)


def _intrinsics(k: Any) -> Intrinsics:
    return Intrinsics(width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.ppx, cy=k.ppy)


def _camera_info(rs: Any, device: Any, name: str) -> str | None:
    info = getattr(rs.camera_info, name)
    return device.get_info(info) if device.supports(info) else None


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())
