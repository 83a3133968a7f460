"""The wheel on its own: ``python -m build --wheel`` of the source tree, installed by pip into a
fresh venv with the core dependencies only (no PyTorch, Blender, Ray or pyrealsense2); there
``specdepth --version`` answers and ``specdepth demo`` corrects the bundled frames with the shipped
ONNX networks, better than the raw depth. pip takes the core dependencies from its cache or PyPI."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import specdepth
from specdepth.pipeline.outputs import OUTPUT_FILES

ROOT = Path(__file__).resolve().parents[2]
EXTRAS_ONLY = ("torch", "torchvision", "timm", "segmentation_models_pytorch", "bpy", "ray", "pyrealsense2")

pytestmark = pytest.mark.slow


def _run(args: list, cwd: Path, env: dict) -> str:
    done = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True)
    assert done.returncode == 0, f"{' '.join(map(str, args))} exited {done.returncode}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout + done.stderr


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """(folder, venv bin folder, environment) of a fresh venv holding only the built wheel and
    what pip installs for it; removed afterwards (1.2 GB with the build)."""
    tmp = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    source = tmp / "source"  # what the sdist holds: build writes build/ and *.egg-info here, not in the repository
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    shutil.copytree(ROOT / "src", source / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", tmp / "dist", source], tmp, env)
    (wheel,) = (tmp / "dist").glob("specdepth-*.whl")
    _run([sys.executable, "-m", "venv", tmp / "venv"], tmp, env)
    bin_dir = tmp / "venv" / "bin"
    # --no-compile: byte-compiling every installed module would double the install's time
    _run([bin_dir / "python", "-m", "pip", "install", "--quiet", "--no-compile", wheel], tmp, env)
    yield tmp, bin_dir, env
    shutil.rmtree(tmp, ignore_errors=True)


def test_the_core_install_has_no_extra_and_starts(venv):
    tmp, bin_dir, env = venv
    code = ("import importlib.util, sys; found = [m for m in sys.argv[1:] if importlib.util.find_spec(m)]; "
            "assert not found, found")
    _run([bin_dir / "python", "-c", code, *EXTRAS_ONLY], tmp, env)
    assert _run([bin_dir / "specdepth", "--version"], tmp, env).strip() == f"specdepth {specdepth.__version__}"
    assert "demo" in _run([bin_dir / "specdepth", "--help"], tmp, env)


def test_demo_runs_from_the_wheel_and_beats_the_raw_depth(venv):
    tmp, bin_dir, env = venv
    printed = _run([bin_dir / "specdepth", "demo", "-o", "demo"], tmp, env)
    out = tmp / "demo"
    assert "specdepth" in printed and "Telea" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == ["000000", "000001", "000002"]
    for frame in metrics["frames"]:
        assert set(OUTPUT_FILES) <= {p.name for p in (out / frame).iterdir()}
    assert (out / "demo_comparison.png").stat().st_size > 0
    mean = metrics["mean_over_frames"]
    rmse = {m: mean[m]["objects"]["rmse"] for m in ("raw", "telea", "zhang_funkhouser", "completed")}
    assert rmse["completed"] < min(rmse["raw"], rmse["telea"], rmse["zhang_funkhouser"]), rmse
    assert mean["completed"]["all"]["coverage"] == 1.0 > mean["raw"]["all"]["coverage"]
