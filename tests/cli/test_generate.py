"""``specdepth generate`` with real, tiny Blender renders (32x32, 2 spp, 5 settle frames):
layout, resume, determinism across reruns and worker counts, one-line refusals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from specdepth.cli.main import main
from specdepth.scene.dataset import DATASET_FILE
from specdepth.scene.sample import BEHIND_FILE, SAMPLE_FILES, sample_files

pytest.importorskip("bpy")

from specdepth.io import read_normals  # noqa: E402
from specdepth.scene.blender.render import NORMAL_STEP  # noqa: E402

ARGS = ["--count", "3", "--seed", "5", "--resolution", "32x32", "--samples", "2", "--settle-frames", "5",
        "--no-denoise", "--transparent-fraction", "0.5"]
# Cycles' colour and normal passes vary by ~1 ulp between identical renders: colour is
# quantised to 8 bits and normals to NORMAL_STEP, so they come out identical, except that a
# value right at a rounding edge can land one step apart: normals are compared to one step.
EXACT = tuple(f for f in SAMPLE_FILES if f != "normals.exr")


def _generate(out, *extra):
    return main(["generate", "-o", str(out), *ARGS, *extra])


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("specdepth: error: "), err
    assert "Traceback" not in err
    return lines[0]


def _assert_same_samples(a, b, exact=EXACT):
    for i in range(3):
        name = f"{i:06d}"
        assert (a / name / BEHIND_FILE).exists() == (b / name / BEHIND_FILE).exists()
        for f in exact + ((BEHIND_FILE,) if (a / name / BEHIND_FILE).exists() else ()):
            assert (a / name / f).read_bytes() == (b / name / f).read_bytes(), f"{name}/{f} differs"
        na, nb = read_normals(a / name / "normals.exr"), read_normals(b / name / "normals.exr")
        np.testing.assert_allclose(na, nb, rtol=0, atol=1.01 * NORMAL_STEP)
        assert np.mean(na != nb) < 1e-3  # all but a rare rounding-edge value are identical


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """One worker, three samples; a pristine copy is kept for comparisons."""
    out = tmp_path_factory.mktemp("gen") / "ds"
    assert _generate(out) == 0
    # the new materials are part of what must resume and repeat byte for byte
    assert any((out / f"{i:06d}" / BEHIND_FILE).exists() for i in range(3))
    keep = out.parent / "first"
    shutil.copytree(out, keep)
    return out, keep


def test_first_run_writes_samples_and_dataset_json(first, capfd):
    out, _ = first
    names = sorted(p.name for p in out.iterdir())
    assert names == [".generate.lock", "000000", "000001", "000002", DATASET_FILE]
    for i in range(3):
        scene = json.loads((out / f"{i:06d}" / "scene.json").read_text())
        assert sorted(p.name for p in (out / f"{i:06d}").iterdir()) == sorted(sample_files(scene))
    meta = json.loads((out / DATASET_FILE).read_text())
    assert meta["count"] == 3 and meta["complete"] == 3 and meta["mixed"] is False
    s = meta["settings"]
    assert (s["mode"], s["seed"], s["resolution"], s["render_samples"], s["camera_preset"]) == \
        ("depth", 5, [32, 32], 2, "custom")


def test_rerun_renders_nothing_and_refilled_sample_is_identical(first, capfd):
    out, keep = first
    capfd.readouterr()
    assert _generate(out) == 0
    assert "rendered 0 new samples" in capfd.readouterr().err
    shutil.rmtree(out / "000001")
    (out / ".000001.tmp-0badc0de").mkdir()  # what a killed render leaves: ignored, then removed
    (out / ".000001.tmp-0badc0de" / "color.png").write_bytes(b"half")
    mtime = (out / "000000").stat().st_mtime_ns
    assert _generate(out) == 0
    err = capfd.readouterr().err
    assert "rendered 1 new samples" in err and "3 of 3 complete" in err
    assert not (out / ".000001.tmp-0badc0de").exists()
    assert (out / "000000").stat().st_mtime_ns == mtime  # untouched
    _assert_same_samples(out, keep)


def test_two_workers_match_one_worker(first, tmp_path, capfd):
    _, keep = first
    out = tmp_path / "two"
    assert _generate(out, "--workers", "2") == 0
    assert "rendered 3 new samples" in capfd.readouterr().err
    _assert_same_samples(out, keep)
    assert (out / DATASET_FILE).read_text() == (keep / DATASET_FILE).read_text()


def test_other_settings_refused_unless_force(first, tmp_path, capfd):
    _, keep = first
    out = tmp_path / "mixed"
    shutil.copytree(keep, out)
    before = (out / DATASET_FILE).read_bytes()
    capfd.readouterr()
    assert main(["generate", "-o", str(out), *ARGS, "--seed", "6", "--samples", "3"]) == 2
    line = _one_error_line(capfd.readouterr().err)
    assert "render_samples" in line and "seed" in line and "--force" in line
    assert (out / DATASET_FILE).read_bytes() == before
    # --force mixes: existing samples stay as they are, nothing to render for indices 0..2
    assert main(["generate", "-o", str(out), *ARGS, "--seed", "6", "--force"]) == 0
    assert "rendered 0 new samples" in capfd.readouterr().err
    meta = json.loads((out / DATASET_FILE).read_text())
    assert meta["mixed"] is True and meta["settings"]["seed"] == 6
    assert (out / "000000" / "color.png").read_bytes() == (keep / "000000" / "color.png").read_bytes()


@pytest.mark.parametrize("case", ["count0", "file", "ray", "no_textures", "empty_hdris", "not_a_dataset", "both_cameras",
                                  "transparent_above_1", "transparent_negative"])
def test_bad_input_is_one_line_exit_2(tmp_path, capfd, case):
    out = tmp_path / "ds"
    args = ["generate", "-o", str(out), *ARGS]
    if case == "count0":
        args += ["--count", "0"]
    elif case == "file":
        out.write_text("x")
    elif case == "ray":
        args += ["--ray", "127.0.0.1:1"]  # nothing listens there (or Ray is not installed)
    elif case == "no_textures":
        args += ["--textures", str(tmp_path / "missing")]
    elif case == "empty_hdris":
        (tmp_path / "empty").mkdir()
        args += ["--hdris", str(tmp_path / "empty")]
    elif case == "not_a_dataset":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    elif case == "both_cameras":
        args += ["--camera", "square256"]
    elif case.startswith("transparent"):
        args += ["--transparent-fraction", "1.5" if case == "transparent_above_1" else "-0.1"]
    assert main(args) == 2
    line = _one_error_line(capfd.readouterr().err)
    if case.startswith("transparent"):
        assert "--transparent-fraction" in line and "[0, 1]" in line
    if case == "file":
        assert out.read_text() == "x"
    elif case == "not_a_dataset":
        assert [p.name for p in out.iterdir()] == ["notes.txt"]
    else:
        assert not out.exists()
