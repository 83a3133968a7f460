"""``specdepth generate --ray``: the same files as one local worker, resume, Ctrl-C, and one-line
refusals (Ray missing, a bad address). Real tiny renders (32x32, 2 spp, 5 settle frames) on a
local Ray instance of this machine."""

from __future__ import annotations

import importlib.util
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from specdepth.cli.main import main
from specdepth.errors import InputError
from specdepth.io import read_normals
from specdepth.scene.dataset import DATASET_FILE
from specdepth.scene.distributed import INSTALL_HINT, RenderActor, _actor_problem, import_ray
from specdepth.scene.sample import SAMPLE_FILES, sample_files

ARGS = ["--count", "3", "--seed", "5", "--resolution", "32x32", "--samples", "2", "--settle-frames", "5"]
EXACT = tuple(f for f in SAMPLE_FILES if f != "normals.exr")
needs_bpy = pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs Blender (bpy)")
needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray ([distributed])")


def _short_temp(prefix: str) -> str:
    """Ray's socket paths must stay under 108 bytes: a short folder, not pytest's tmp_path."""
    return tempfile.mkdtemp(prefix=prefix, dir="/tmp" if os.path.isdir("/tmp") else None)


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("specdepth: error: "), err
    assert "Traceback" not in err
    return lines[0]


def _assert_same_samples(a: Path, b: Path, indices=range(3)) -> None:
    for i in indices:
        name = f"{i:06d}"
        for f in EXACT:
            assert (a / name / f).read_bytes() == (b / name / f).read_bytes(), f"{name}/{f} differs"
        assert np.allclose(read_normals(a / name / "normals.exr"), read_normals(b / name / "normals.exr"),
                           rtol=0, atol=2e-4)


@pytest.fixture(autouse=True)
def _no_ray_address(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "ds"
    assert main(["generate", "-o", str(out), *ARGS, "--workers", "1"]) == 0
    return out


@pytest.fixture(scope="module")
def ray_auto(tmp_path_factory, one_worker):
    """The same command with ``--ray auto``: the command starts (and stops) its own quiet local
    Ray instance, with its temporary folder under the system temporary folder."""
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    out = tmp_path_factory.mktemp("ray") / "ds"
    temp = _short_temp("sdt")
    saved, tempfile.tempdir = tempfile.tempdir, temp
    try:
        code = main(["generate", "-o", str(out), *ARGS, "--ray", "auto", "--workers", "2"])
        left = os.listdir(temp)
    finally:
        tempfile.tempdir = saved
        shutil.rmtree(temp, ignore_errors=True)
    assert code == 0
    assert not ray.is_initialized()  # shut down again
    assert left == []  # Ray's session folder (sockets, logs) removed
    return out


@needs_bpy
@needs_ray
def test_ray_auto_gives_the_files_of_one_worker(one_worker, ray_auto):
    assert sorted(p.name for p in ray_auto.iterdir()) == [".generate.lock", "000000", "000001", "000002",
                                                          DATASET_FILE]
    _assert_same_samples(ray_auto, one_worker)
    assert (ray_auto / DATASET_FILE).read_text() == (one_worker / DATASET_FILE).read_text()


def test_missing_ray_is_one_line(monkeypatch, tmp_path, capfd):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(InputError, match=r"pip install 'specdepth\[distributed\]'"):
        import_ray()
    if importlib.util.find_spec("bpy") is None:
        return  # without Blender, generate refuses before it gets to Ray
    out = tmp_path / "ds"
    assert main(["generate", "-o", str(out), *ARGS, "--ray", "auto"]) == 2
    line = _one_error_line(capfd.readouterr().err)
    assert line.endswith(INSTALL_HINT) and not out.exists()


@needs_bpy
@needs_ray
@pytest.mark.parametrize("address", ["head-node", "127.0.0.1:1", "no-such-host.invalid:6379"])
def test_bad_address_is_one_line_and_creates_nothing(tmp_path, capfd, address):
    out = tmp_path / "ds"
    assert main(["generate", "-o", str(out), *ARGS, "--ray", address]) == 2
    line = _one_error_line(capfd.readouterr().err)
    assert address in line and not out.exists()


def test_a_worker_that_does_not_see_the_dataset_is_not_used(tmp_path):
    actor = object.__new__(RenderActor)  # ready() only, without Blender
    actor.out = str(tmp_path)
    problem = _actor_problem(actor.ready({"seed": 1}))
    assert "cannot read" in problem and "shares" in problem
    (tmp_path / DATASET_FILE).write_text(json.dumps({"settings": {"seed": 2}}))
    assert "another dataset" in _actor_problem(actor.ready({"seed": 1}))
    assert _actor_problem(actor.ready({"seed": 2})) is None
    assert "same specdepth" in _actor_problem(actor.ready({"seed": 2}) | {"generator_version": "old/1"})


@pytest.fixture(scope="module")
def ray_session():
    """A Ray instance started by the test process; the command uses it and leaves it running."""
    ray = pytest.importorskip("ray")
    temp = _short_temp("sdr")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temp, log_to_driver=False,
             logging_level=logging.ERROR, _node_ip_address="127.0.0.1")  # loopback only
    try:
        yield ray
    finally:
        ray.shutdown()
        shutil.rmtree(temp, ignore_errors=True)


@needs_bpy
@needs_ray
def test_resume_renders_only_the_missing_sample(ray_auto, ray_session, tmp_path, capfd):
    out = tmp_path / "ds"
    shutil.copytree(ray_auto, out)
    shutil.rmtree(out / "000001")
    mtimes = [(out / f"{i:06d}").stat().st_mtime_ns for i in (0, 2)]
    capfd.readouterr()
    assert main(["generate", "-o", str(out), *ARGS, "--ray", "auto"]) == 0
    err = capfd.readouterr().err
    assert "rendered 1 new samples" in err and "3 of 3 complete" in err
    assert ray_session.is_initialized()  # not the command's to shut down
    assert [(out / f"{i:06d}").stat().st_mtime_ns for i in (0, 2)] == mtimes  # untouched
    _assert_same_samples(out, ray_auto)


COUNT_CTRL_C = 200


@needs_bpy
@needs_ray
def test_ctrl_c_lets_renders_in_flight_finish_and_exits_130(tmp_path):
    """SIGINT to the whole process group, as a terminal's Ctrl-C: no new sample is started,
    the ones in flight are finished, and the exit code is 130."""
    out = tmp_path / "ds"
    # enough samples that the run is surely still going when the signal lands
    cmd = [sys.executable, "-m", "specdepth.cli.main", "generate", "-o", str(out), *ARGS, "--count", str(COUNT_CTRL_C),
           "--no-denoise", "--ray", "auto", "--workers", "2"]
    # A shell that runs its job in the background (as CI may) starts it with SIGINT ignored, and
    # a Python started that way never turns SIGINT into KeyboardInterrupt: give the child the
    # default disposition back, as a terminal's foreground job has it.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while not (out.is_dir() and any(p.name.startswith("0") for p in out.iterdir())):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "stopping:" in err and "specdepth: interrupted" in err
    names = sorted(p.name for p in out.iterdir())
    samples = [n for n in names if n.startswith("0")]
    assert 1 <= len(samples) < COUNT_CTRL_C
    assert not [n for n in names if ".tmp-" in n]  # the renders in flight were finished
    for n in samples:
        scene = json.loads((out / n / "scene.json").read_text())
        assert sorted(p.name for p in (out / n).iterdir()) == sorted(sample_files(scene))
    assert json.loads((out / DATASET_FILE).read_text())["complete"] == len(samples)
