"""``specdepth complete`` end to end on one small analytic frame, and every bad input of the
issue: exit code 2, one line on stderr naming the file, no traceback, no partial output.

The CLI runs in-process through ``specdepth.cli.main.main`` (stderr captured at the file
descriptor, so native OpenCV warnings would count as extra lines); one test runs the installed
console script in a subprocess.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from specdepth.io.intrinsics import save_intrinsics
from specdepth.cli.main import main
from specdepth.io import (read_color, read_depth, read_point_cloud_ply, write_boundaries_png, write_color,
                          write_depth_png, write_normals_exr)
from specdepth.pipeline.outputs import OUTPUT_FILES
from specdepth.scene.analytic import make_tabletop_scene

# 192x112, seed 72: every hole region is reached by observed depth (completed depth > 0 at every
# pixel) and a 419-pixel mirrored-depth (reflection) patch on a shiny box.
WIDTH, HEIGHT, SEED = 192, 112, 72


def rmse_mm(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return 1000.0 * float(np.sqrt(np.mean((a[mask].astype(np.float64) - b[mask]) ** 2)))


def write_frame(folder: Path, scene, depth_name: str = "depth.png", depth_scale: float = 0.001) -> dict[str, Path]:
    """The frame's input files, written with the project's writers."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {"color": folder / "color.png", "depth": folder / depth_name, "intrinsics": folder / "intrinsics.json",
             "normals": folder / "normals.exr", "boundaries": folder / "boundaries.png"}
    write_color(files["color"], scene.color)
    write_depth_png(files["depth"], scene.raw_depth, depth_scale)
    save_intrinsics(scene.intrinsics, files["intrinsics"])
    write_normals_exr(files["normals"], scene.normals)
    write_boundaries_png(files["boundaries"], scene.boundary)
    return files


def complete_argv(files: dict[str, Path], out: Path, *extra: str) -> list[str]:
    argv = ["complete"]
    for name in ("color", "depth", "intrinsics", "normals", "boundaries"):
        argv += [f"--{name}", str(files[name])]
    return argv + list(extra) + ["-o", str(out)]


def run_quiet(argv: list[str]) -> int:
    """main(argv) with its progress lines swallowed (for fixtures, which have no capfd)."""
    with contextlib.redirect_stderr(io.StringIO()):
        return main(argv)


def tmp_files(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if ".tmp-" in p.name]


def read_report(path: Path) -> dict:
    def reject(constant):  # strict JSON: no NaN / Infinity
        raise AssertionError(f"{path} holds {constant}")

    return json.loads(path.read_text(), parse_constant=reject)


@pytest.fixture(scope="module")
def scene():
    return make_tabletop_scene(WIDTH, HEIGHT, SEED)


@pytest.fixture(scope="module")
def frame_dir(tmp_path_factory, scene) -> Path:
    folder = tmp_path_factory.mktemp("frame")
    write_frame(folder, scene)
    return folder


@pytest.fixture
def frame(tmp_path, frame_dir) -> dict[str, Path]:
    """A private copy of the frame's files (a test may add or break files)."""
    folder = tmp_path / "in"
    shutil.copytree(frame_dir, folder)
    return {"color": folder / "color.png", "depth": folder / "depth.png", "intrinsics": folder / "intrinsics.json",
            "normals": folder / "normals.exr", "boundaries": folder / "boundaries.png"}


@pytest.fixture(scope="module")
def completed(tmp_path_factory, frame_dir) -> Path:
    """Output folder of a run with the given (exact) maps and the thesis's removal (multigrid),
    shared by several tests: with its maps given no network runs."""
    out = tmp_path_factory.mktemp("run") / "out"
    files = {n: frame_dir / f for n, f in (("color", "color.png"), ("depth", "depth.png"),
                                            ("intrinsics", "intrinsics.json"), ("normals", "normals.exr"),
                                            ("boundaries", "boundaries.png"))}
    assert run_quiet(complete_argv(files, out, "--removal", "thesis")) == 0
    return out


# --------------------------------------------------------------------------------------------
# End to end.


def test_writes_every_output_readable_by_the_project(completed, scene):
    assert set(OUTPUT_FILES) <= {p.name for p in completed.iterdir()}
    assert tmp_files(completed.parent) == []

    png = cv2.imread(str(completed / "depth_completed.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint16 and png.shape == (HEIGHT, WIDTH)
    npy = np.load(completed / "depth_completed.npy")
    assert npy.dtype == np.float32 and npy.shape == (HEIGHT, WIDTH)
    np.testing.assert_array_equal(read_depth(completed / "depth_completed.npy"), npy)
    # The mm PNG is the same depth, rounded to the millimetre.
    assert np.abs(read_depth(completed / "depth_completed.png") - npy).max() <= 0.0005 + 1e-6
    assert (npy > 0).all(), "the completed depth has pixels without depth"

    points, colors = read_point_cloud_ply(completed / "cloud.ply")
    assert len(points) == int(np.count_nonzero(npy > 0))
    assert colors is not None and colors.shape == points.shape
    np.testing.assert_allclose(points[:, 2], npy[npy > 0], rtol=1e-6)  # row-major pixel order

    figure = read_color(completed / "comparison.png")
    assert figure.shape[1] > 3 * figure.shape[0]  # colour | raw | cleaned | completed in one row

    cleaned = read_depth(completed / "depth_cleaned.png")
    assert cleaned.shape == (HEIGHT, WIDTH)
    assert np.all((cleaned == 0) | (np.abs(cleaned - scene.raw_depth) <= 0.0005 + 1e-6))  # only removes


def test_report_has_sizes_removal_solver_timings_coverage(completed, scene):
    report = read_report(completed / "report.json")
    assert {"timings", "solver", "removal", "coverage", "size", "inputs"} <= report.keys()
    assert report["size"] == {"width": WIDTH, "height": HEIGHT}
    solver = report["solver"]
    assert solver["method"] == "multigrid" and solver["converged"] is True
    assert solver["iterations"] > 0 and 0 <= solver["relative_scaled_residual"] < 1e-6
    timings = report["timings"]
    for key in ("read_inputs", "removal", "optimisation", "total", "write_outputs"):
        assert isinstance(timings[key], float) and timings[key] >= 0, key
    assert report["removal"]["kind"] == "thesis" and report["config"]["removal"] == "thesis"
    assert report["networks"] is None  # both maps given: no network ran
    removed = report["removal"]["pixels_removed"]
    assert set(removed) == {"boundary", "normal_angle", "opening"}
    cleaned = read_depth(completed / "depth_cleaned.png")
    # Every removed pixel is counted once: raw valid - cleaned valid (measured 4634 = 172 + 1932 + 2530).
    assert sum(removed.values()) == int(np.count_nonzero(scene.raw_depth > 0)) - int(np.count_nonzero(cleaned > 0))
    assert report["coverage"]["completed"] == 1.0
    assert report["coverage"]["cleaned"] < report["coverage"]["raw"] < 1.0


def test_completes_the_holes_close_to_the_truth(completed, scene):
    depth = np.load(completed / "depth_completed.npy")
    assert scene.hole_mask.sum() > 1000
    # measured 5.6 mm on the 3186 raw-hole pixels
    assert rmse_mm(depth, scene.depth, scene.hole_mask) < 25.0


def test_cleanup_removes_the_reflection_patch(completed, scene):
    reflection = scene.reflection_mask
    assert reflection.sum() > 100 and (scene.raw_depth[reflection] > 0).all()
    cleaned = read_depth(completed / "depth_cleaned.png")
    assert np.mean(cleaned[reflection] == 0) >= 0.9  # measured 1.00
    depth = np.load(completed / "depth_completed.npy")
    assert rmse_mm(depth, scene.depth, reflection) < 10.0  # measured 2.7 mm


def test_no_cleanup_keeps_the_wrong_depth(tmp_path, frame, scene, completed, capfd):
    out = tmp_path / "raw_only"
    assert main(complete_argv(frame, out, "--no-cleanup")) == 0
    report = read_report(out / "report.json")
    assert report["removal"] is None and report["config"]["removal"] == "none"
    cleaned = read_depth(out / "depth_cleaned.png")
    np.testing.assert_array_equal(cleaned, read_depth(frame["depth"]))  # nothing removed
    without = rmse_mm(np.load(out / "depth_completed.npy"), scene.depth, scene.reflection_mask)
    with_cleanup = rmse_mm(np.load(completed / "depth_completed.npy"), scene.depth, scene.reflection_mask)
    # measured: 121 mm without, 2.7 mm with cleanup
    assert without > 50.0 and without > 5 * with_cleanup


def test_depth_scale_reads_a_tenth_of_a_millimetre_png(tmp_path, scene, completed):
    files = write_frame(tmp_path / "in", scene, depth_name="depth_01mm.png", depth_scale=0.0001)
    raw = cv2.imread(str(files["depth"]), cv2.IMREAD_UNCHANGED)
    assert raw.max() > 1000 * scene.raw_depth.max()  # really 0.1 mm units
    out = tmp_path / "out"
    assert run_quiet(complete_argv(files, out, "--depth-scale", "0.0001", "--removal", "thesis")) == 0
    assert read_report(out / "report.json")["depth_scale_m_per_unit"] == 0.0001
    depth = np.load(out / "depth_completed.npy")
    assert np.abs(depth - np.load(completed / "depth_completed.npy")).max() < 0.001  # measured 0.0 mm


# --------------------------------------------------------------------------------------------
# Bad input: one line naming the file, exit 2, no traceback, no partial output.


def assert_one_line_error(rc: int, err: str, names: str | None) -> str:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert lines[0].startswith("specdepth: error:")
    if names is not None:
        assert names in lines[0]
    return lines[0]


def assert_no_output(out: Path, root: Path) -> None:
    assert not out.exists() or list(out.iterdir()) == []
    assert tmp_files(root) == []


def _missing_color(f, scene, d):
    return {"color": d / "colour_missing.png"}, []


def _garbage_depth(f, scene, d):
    (d / "garbage.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    return {"depth": d / "garbage.png"}, []


def _truncated_depth(f, scene, d):  # OpenCV warns on its own: must not add a line
    data = f["depth"].read_bytes()
    (d / "truncated.png").write_bytes(data[: len(data) // 2])
    return {"depth": d / "truncated.png"}, []


def _depth_is_a_folder(f, scene, d):
    (d / "depth_folder.png").mkdir()
    return {"depth": d / "depth_folder.png"}, []


def _color_other_size(f, scene, d):
    write_color(d / "small_color.png", scene.color[: HEIGHT - 8, : WIDTH - 16])
    return {"color": d / "small_color.png"}, []


def _nan_depth(f, scene, d):
    depth = scene.raw_depth.copy()
    depth[10, 20] = np.nan
    np.save(d / "nan_depth.npy", depth)
    return {"depth": d / "nan_depth.npy"}, []


def _inf_depth(f, scene, d):
    depth = scene.raw_depth.copy()
    depth[10, 20] = np.inf
    np.save(d / "inf_depth.npy", depth)
    return {"depth": d / "inf_depth.npy"}, []


def _negative_depth(f, scene, d):
    depth = scene.raw_depth.copy()
    depth[10, 20] = -0.25
    np.save(d / "negative_depth.npy", depth)
    return {"depth": d / "negative_depth.npy"}, []


def _eight_bit_depth(f, scene, d):
    assert cv2.imwrite(str(d / "depth8.png"), np.clip(scene.raw_depth * 200, 0, 255).astype(np.uint8))
    return {"depth": d / "depth8.png"}, []


def _normals_not_unit(f, scene, d):
    np.save(d / "long_normals.npy", 1.5 * scene.normals)
    return {"normals": d / "long_normals.npy"}, []


def _normals_two_channels(f, scene, d):
    np.save(d / "normals_hw2.npy", np.ascontiguousarray(scene.normals[..., :2]))
    return {"normals": d / "normals_hw2.npy"}, []


def _normals_other_size(f, scene, d):
    np.save(d / "normals_small.npy", np.ascontiguousarray(scene.normals[: HEIGHT // 2]))
    return {"normals": d / "normals_small.npy"}, []


def _empty_depth(f, scene, d):
    write_depth_png(d / "empty_depth.png", np.zeros((HEIGHT, WIDTH), np.float32))
    return {"depth": d / "empty_depth.png"}, []


def _garbage_intrinsics(f, scene, d):
    (d / "broken_intrinsics.json").write_text('{"width": 192, "fx": ')
    return {"intrinsics": d / "broken_intrinsics.json"}, []


BAD_INPUTS = {
    "missing colour": (_missing_color, "colour_missing.png"),
    "unreadable depth": (_garbage_depth, "garbage.png"),
    "truncated depth png": (_truncated_depth, "truncated.png"),
    "depth is a folder": (_depth_is_a_folder, "depth_folder.png"),
    "colour of another size": (_color_other_size, "small_color.png"),
    "nan depth": (_nan_depth, "nan_depth.npy"),
    "inf depth": (_inf_depth, "inf_depth.npy"),
    "negative depth": (_negative_depth, "negative_depth.npy"),
    "8-bit depth png": (_eight_bit_depth, "depth8.png"),
    "normals not unit length": (_normals_not_unit, "long_normals.npy"),
    "normals (H, W, 2)": (_normals_two_channels, "normals_hw2.npy"),
    "normals of another size": (_normals_other_size, "normals_small.npy"),
    "all-empty depth": (_empty_depth, "empty_depth.png"),
    "unreadable intrinsics": (_garbage_intrinsics, "broken_intrinsics.json"),
}
EXPECTED_WORDS = {  # a word of the problem each message must state
    "missing colour": "not found", "unreadable depth": "not a readable image",
    "truncated depth png": "not a readable image", "depth is a folder": "folder",
    "colour of another size": "differs", "nan depth": "NaN", "inf depth": "inf", "negative depth": "negative",
    "8-bit depth png": "8-bit", "normals not unit length": "unit length", "normals (H, W, 2)": "(H, W, 3)",
    "normals of another size": "differs", "all-empty depth": "empty", "unreadable intrinsics": "JSON",
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_is_one_line_naming_the_file(case, tmp_path, frame, scene, capfd):
    make, name = BAD_INPUTS[case]
    overrides, extra = make(frame, scene, frame["color"].parent)
    out = tmp_path / "out"
    capfd.readouterr()
    rc = main(complete_argv({**frame, **overrides}, out, *extra))
    line = assert_one_line_error(rc, capfd.readouterr().err, name)
    assert EXPECTED_WORDS[case] in line
    assert_no_output(out, tmp_path)


def test_intrinsics_of_another_resolution_offer_scaling(tmp_path, frame, scene, completed, capfd):
    # The same camera at twice the resolution: scaling back gives the frame's intrinsics exactly.
    big = frame["color"].parent / "intrinsics_384x224.json"
    save_intrinsics(scene.intrinsics.scaled(2 * WIDTH, 2 * HEIGHT), big)
    files, out = {**frame, "intrinsics": big}, tmp_path / "out"
    line = assert_one_line_error(main(complete_argv(files, out)), capfd.readouterr().err, big.name)
    assert "--scale-intrinsics" in line and "384x224" in line
    assert_no_output(out, tmp_path)

    assert main(complete_argv(files, out, "--scale-intrinsics", "--removal", "thesis")) == 0
    report = read_report(out / "report.json")
    for key, value in scene.intrinsics.to_dict().items():
        assert report["intrinsics"][key] == pytest.approx(value, abs=1e-9), key
    assert np.abs(np.load(out / "depth_completed.npy") - np.load(completed / "depth_completed.npy")).max() < 0.001


def test_output_folder_that_is_a_file(tmp_path, frame, capfd):
    out = tmp_path / "not_a_folder"
    out.write_bytes(b"keep me")
    assert_one_line_error(main(complete_argv(frame, out)), capfd.readouterr().err, out.name)
    assert out.read_bytes() == b"keep me"
    assert tmp_files(tmp_path) == []


def test_never_overwrites_an_input(tmp_path, frame, capfd):
    # The depth input is called like an output and -o is its own folder.
    folder = frame["depth"].parent
    depth = frame["depth"].rename(folder / "depth_completed.png")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    rc = main(complete_argv({**frame, "depth": depth}, folder))
    line = assert_one_line_error(rc, capfd.readouterr().err, "depth_completed.png")
    assert "overwrite an input" in line
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # nothing changed, nothing added
    assert tmp_files(tmp_path) == []


@pytest.mark.parametrize(("option", "value"), [("--depth-scale", "-0.001"), ("--depth-scale", "0"),
                                               ("--max-normal-angle", "200"), ("--opening-size", "0"),
                                               ("--boundary-threshold", "1.5"), ("--lambda-smooth", "0")])
def test_invalid_option_values(option, value, tmp_path, frame, capfd):
    out = tmp_path / "out"
    line = assert_one_line_error(main(complete_argv(frame, out, option, value)), capfd.readouterr().err, option)
    assert value.lstrip("-") in line or "positive" in line
    assert_no_output(out, tmp_path)


def test_argparse_errors_exit_2(tmp_path, frame, capfd):
    with pytest.raises(SystemExit) as exit_info:
        main(complete_argv(frame, tmp_path / "out", "--depth-scale", "mm"))
    assert exit_info.value.code == 2
    err = capfd.readouterr().err
    assert "--depth-scale" in err and "Traceback" not in err


def test_console_script_prints_one_line_without_traceback(tmp_path, frame):
    """The installed entry point, in a fresh process: an 8-bit depth PNG gives exit 2 and one line."""
    script = Path(sys.executable).with_name("specdepth")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "specdepth.cli.main"]
    depth8 = frame["depth"].with_name("depth_8bit.png")
    assert cv2.imwrite(str(depth8), np.full((HEIGHT, WIDTH), 100, np.uint8))
    out = tmp_path / "out"
    proc = subprocess.run(command + complete_argv({**frame, "depth": depth8}, out), capture_output=True, text=True,
                          timeout=120)
    line = assert_one_line_error(proc.returncode, proc.stderr, depth8.name)
    assert "16-bit" in line
    assert proc.stdout == ""
    assert_no_output(out, tmp_path)


def test_hole_region_no_observed_depth_reaches_is_written_as_no_depth(tmp_path):
    """Seed 0 at 160x96: the removal takes all the depth of two objects (837 px), enclosed by
    their boundaries. The solver leaves ~0 m there (measured 1.5e-5 m; -2e-5 m once crashed the
    PNG writer with a traceback); the outputs must stay writable and agree on which pixels have
    depth."""
    scene = make_tabletop_scene(160, 96, 0)
    out = tmp_path / "out"
    assert run_quiet(complete_argv(write_frame(tmp_path / "in", scene), out, "--removal", "thesis",
                                   "--no-island-fill")) == 0
    cleaned = read_depth(out / "depth_cleaned.png")
    unobserved = np.zeros(scene.depth.shape, bool)
    for i in np.unique(scene.object_mask[scene.object_mask > 0]):
        if not (cleaned[scene.object_mask == i] > 0).any():
            unobserved |= scene.object_mask == i
    assert unobserved.sum() > 100
    npy = np.load(out / "depth_completed.npy")
    png = cv2.imread(str(out / "depth_completed.png"), cv2.IMREAD_UNCHANGED)
    assert (npy >= 0).all()
    np.testing.assert_array_equal(png == 0, npy == 0)
    assert not (npy[~unobserved] == 0).any()  # only the unreachable region may be empty
    points, _ = read_point_cloud_ply(out / "cloud.ply")
    assert len(points) == int(np.count_nonzero(npy > 0)) and (points[:, 2] > 0).all()
    assert read_report(out / "report.json")["coverage"]["completed"] == pytest.approx(np.mean(npy > 0))
    # the default fills such regions from their surroundings instead: no pixel without depth
    filled = tmp_path / "filled"
    assert run_quiet(complete_argv(write_frame(tmp_path / "in2", scene), filled, "--removal", "thesis")) == 0
    depth = np.load(filled / "depth_completed.npy")
    assert (depth > 0).all() and read_report(filled / "report.json")["solver"]["unanchored_filled"] is True
    assert rmse_mm(depth, scene.depth, unobserved) < 0.2 * rmse_mm(npy, scene.depth, unobserved)


# --------------------------------------------------------------------------------------------
# --removal: weights without the learned removal's heads are one line (which heads, that
# --removal thesis works), exit 2, nothing written; the thesis's removal runs on them.


@pytest.fixture(scope="module")
def plain_weights(tmp_path_factory):
    """A random tiny joint network with normals and boundary only (no extra heads)."""
    pytest.importorskip("torch")
    pytest.importorskip("segmentation_models_pytorch")
    from specdepth.nets.models import build_model, save_weights

    model = build_model("joint", encoder="tu-resnet10t", decoder_channels=(16, 16, 8, 8, 8), seed=0, heads=()).eval()
    path = tmp_path_factory.mktemp("plain") / "joint-plain.safetensors"
    save_weights(model, path, {"input": {"mean": [0.5] * 3, "std": [0.25] * 3}}, half=False)
    return path


def test_weights_without_the_heads_say_which_and_what_works(tmp_path, plain_weights, capfd):
    files = write_frame(tmp_path / "in", make_tabletop_scene(96, 64, 1))
    argv = ["complete", "--color", str(files["color"]), "--depth", str(files["depth"]), "--intrinsics",
            str(files["intrinsics"]), "--weights", str(plain_weights)]
    out = tmp_path / "out"
    line = assert_one_line_error(main(argv + ["-o", str(out)]), capfd.readouterr().err, plain_weights.name)
    assert "confidence, reliability, transparent" in line and "--removal thesis" in line
    assert_no_output(out, tmp_path)
    assert main(argv + ["--removal", "thesis", "-o", str(out)]) == 0
    assert (out / "report.json").is_file()


def test_no_cleanup_contradicting_removal_is_refused(tmp_path, capfd):
    files = write_frame(tmp_path / "in", make_tabletop_scene(96, 64, 1))
    argv = ["complete", "--color", str(files["color"]), "--depth", str(files["depth"]), "--intrinsics",
            str(files["intrinsics"]), "--no-cleanup", "--removal", "thesis", "-o", str(tmp_path / "out")]
    line = assert_one_line_error(main(argv), capfd.readouterr().err, None)
    assert "--no-cleanup" in line and "--removal thesis" in line
