"""Fixtures shared by several test folders, and the markers of every test: ``blender``, ``ray``
and ``torch`` are read from what a test, its module, its fixtures and the helpers they call import
(``import x``, ``pytest.importorskip("x")``, ``importlib.util.find_spec("x")``); ``slow`` comes
from the list SLOW below. ``make test-fast`` deselects all four."""

import ast
import functools
import gc
import inspect
import itertools
import re
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
# top-level module -> the marker of a test that needs it
MARKER_OF = {"bpy": "blender", "ray": "ray", "torch": "torch", "torchvision": "torch", "timm": "torch",
             "segmentation_models_pytorch": "torch"}
MARKERS = {"blender", "ray", "torch", "slow"}  # pyproject.toml registers them
# "folder/file::test" (or "...::test[id]" for one parameter set): tests of none of the other three
# markers that take more than about 4 s on a loaded 2-core machine (`pytest --durations=0`);
# tests/test_markers.py checks that each still exists
SLOW = {
    "cli/test_demo.py::test_demo_corrects_the_bundled_frames_and_beats_the_baselines",
    "eval/test_runner.py::test_suite_writes_the_report_and_resumes",
    "cli/test_evaluate.py::test_evaluate_runs_and_resumes",
    "depth/test_complete.py::test_isolated_object_in_a_large_hole_is_not_left_behind",
    "depth/test_complete.py::test_multigrid_matches_exact_minimiser[4-large_hole-False]",
    "cli/test_bag_capture.py::test_bag_frame_is_corrected_with_predicted_guidance",
    "cli/test_bag_capture.py::test_bag_all_frames_and_warmup",
    "cli/test_bag_capture.py::test_capture_through_the_camera_pipeline_then_batch",
    "cli/test_bag_capture.py::test_real_d435_bag",
    "nets/test_train_network_script.py::test_train_eval_export_then_a_rerun_redoes_nothing",
}


def _needed(node: ast.AST) -> tuple[set[str], set[str]]:
    """(markers, names): the markers of the modules that ``node`` imports, imports or skips on,
    or looks up with find_spec, and every name it mentions."""
    markers, names = set(), set()
    for n in ast.walk(node):
        if isinstance(n, ast.Import):
            markers |= {MARKER_OF.get(a.name.split(".")[0]) for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            markers.add(MARKER_OF.get(n.module.split(".")[0]))
        elif isinstance(n, ast.Call) and n.args and isinstance(n.args[0], ast.Constant) and isinstance(n.args[0].value, str):
            called = n.func.attr if isinstance(n.func, ast.Attribute) else getattr(n.func, "id", None)
            if called in ("importorskip", "find_spec"):
                markers.add(MARKER_OF.get(n.args[0].value.split(".")[0]))
        elif isinstance(n, ast.Name):
            names.add(n.id)
    markers.discard(None)
    return markers, names


@functools.cache
def _parsed(path: Path) -> tuple[frozenset[str], dict[str, set[str]], dict[str, ast.AST]]:
    """(markers of the whole module, markers of its module-level names such as
    ``needs_bpy = pytest.mark.skipif(find_spec("bpy") is None, ...)``, its functions by name)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    module, named = set(), {}
    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        markers, _ = _needed(stmt)
        targets = [t.id for t in getattr(stmt, "targets", [getattr(stmt, "target", None)]) if isinstance(t, ast.Name)]
        if isinstance(stmt, (ast.Import, ast.ImportFrom)) or "pytestmark" in targets or \
                any(getattr(n, "attr", getattr(n, "id", None)) == "importorskip" for n in ast.walk(stmt)):
            module |= markers
        else:
            named |= {t: markers for t in targets}
    functions = {n.name: n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    return frozenset(module), named, functions


def _function_markers(path: Path, name: str, seen: frozenset = frozenset()) -> set[str]:
    """Markers of function ``name`` of ``path`` and of the functions of that file it mentions."""
    _, named, functions = _parsed(path)
    if name not in functions:
        return set()
    markers, names = _needed(functions[name])
    for other in names - seen - {name}:
        markers |= named.get(other, set())
        if other in functions:
            markers |= _function_markers(path, other, seen | {name})
    return markers


def _markers(item: pytest.Function) -> set[str]:
    path = Path(item.path)
    markers = set(_parsed(path)[0]) | _function_markers(path, item.function.__name__)
    for defs in item._fixtureinfo.name2fixturedefs.values():
        for fixture in defs:
            source = Path(inspect.getsourcefile(fixture.func) or "")
            if source.is_relative_to(TESTS):
                markers |= _function_markers(source, fixture.func.__name__)
    where = path.relative_to(TESTS).as_posix()
    if {f"{where}::{item.originalname}", f"{where}::{item.name}"} & SLOW:
        markers.add("slow")
    return markers


def pytest_ignore_collect(collection_path, config):
    """Under ``-m`` with these markers only, a test module whose every test the expression
    deselects is not imported at all (a module-level torch or bpy import costs seconds)."""
    expr = config.getoption("markexpr")
    names = set(re.findall(r"[^\s()]+", expr or "")) - {"and", "or", "not"}
    if not expr or not names <= MARKERS or not (collection_path.name.startswith("test_")
                                                 and collection_path.suffix == ".py"):
        return None
    try:
        from _pytest.mark.expression import Expression  # pytest's own -m parser
    except ImportError:
        return None
    module = set(_parsed(Path(collection_path))[0])
    rest = sorted(MARKERS - module)
    if module and not any(Expression.compile(expr).evaluate(lambda name, **_: name in module | set(extra))
                          for n in range(len(rest) + 1) for extra in itertools.combinations(rest, n)):
        return True
    return None


def pytest_collection_modifyitems(items):
    for item in items:
        if isinstance(item, pytest.Function) and Path(item.path).is_relative_to(TESTS):
            for marker in sorted(_markers(item)):
                item.add_marker(marker)


@pytest.fixture(scope="session")
def one_torch_thread():
    """One intra-op thread: on this shared 2-core machine two OpenMP threads that wait for each
    other while other jobs hold a core made training steps 3x slower, not faster. Does nothing
    without torch."""
    try:
        import torch
    except ImportError:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def _torch_tests_use_one_thread(request):
    if request.node.get_closest_marker("torch"):
        request.getfixturevalue("one_torch_thread")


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
