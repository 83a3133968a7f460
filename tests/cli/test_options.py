"""The command-line vocabulary: every new spelling parses, every old one still does with one
deprecation line, one resolution parser, one check for a missing extra, and ``--help`` /
``--version`` without numpy."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from specdepth.cli import complete as complete_cli
from specdepth.cli.main import build_parser, main
from specdepth.cli.options import resolution
from specdepth.errors import InputError

# (old argv, new argv, attribute, value): both give the attribute that value
SPELLINGS = [
    (["complete", "--frames", "d", "-o", "o"], ["complete", "--data", "d", "-o", "o"], "data", Path("d")),
    (["capture", "--frames", "3", "-o", "o"], ["capture", "--count", "3", "-o", "o"], "count", 3),
    (["generate", "d", "--count", "1"], ["generate", "-o", "d", "--count", "1"], "output", Path("d")),
    (["sensor", "--scene-dir", "d"], ["sensor", "--data", "d"], "data", Path("d")),
    (["sensor", "--data", "d", "--overwrite"], ["sensor", "--data", "d", "--force"], "force", True),
    (["show", "d", "-o", "s.png"], ["show", "--data", "d", "-o", "s.png"], "data", Path("d")),
    (["show", "--data", "d", "--n", "4", "-o", "s.png"], ["show", "--data", "d", "--count", "4", "-o", "s.png"],
     "count", 4),
    (["train", "normals", "--max-samples", "5", "-o", "r"], ["train", "normals", "--count", "5", "-o", "r"],
     "count", 5),
    (["train", "material", "--max-samples", "5", "-o", "r"], ["train", "material", "--count", "5", "-o", "r"],
     "count", 5),
    (["eval-nets", "--weights", "w", "--json", "e.json"], ["eval-nets", "--weights", "w", "-o", "e.json"],
     "output", Path("e.json")),
    (["eval-nets", "--weights", "w", "--max-samples", "2"], ["eval-nets", "--weights", "w", "--count", "2"],
     "count", 2),
    (["evaluate", "--limit", "2", "-o", "r"], ["evaluate", "--count", "2", "-o", "r"], "count", 2),
    (["material", "--image", "p.png", "-o", "o"], ["material", "--color", "p.png", "-o", "o"], "color",
     Path("p.png")),
]


@pytest.mark.parametrize("old, new, dest, value", SPELLINGS, ids=[" ".join(s[0][:2]) for s in SPELLINGS])
def test_new_spelling_parses_and_old_one_warns_once(old, new, dest, value, capsys):
    assert getattr(build_parser().parse_args(new), dest) == value
    assert capsys.readouterr().err == ""
    assert getattr(build_parser().parse_args(old), dest) == value
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("specdepth: warning: ") and "deprecated" in err[0]
    assert next(w for w in new if w not in old) in err[0]  # it names the new spelling


@pytest.mark.parametrize("command, old", [("complete", "--frames"), ("capture", "--frames"), ("sensor", "--scene-dir"),
                                          ("sensor", "--overwrite"), ("show", "--n"), ("eval-nets", "--json"),
                                          ("eval-nets", "--max-samples"), ("evaluate", "--limit"),
                                          ("material", "--image"), ("train normals", "--max-samples")])
def test_old_spellings_are_left_out_of_help(command, old, capsys):
    with pytest.raises(SystemExit):
        main([*command.split(), "--help"])
    assert old not in capsys.readouterr().out


def test_old_spelling_runs_end_to_end_with_its_warning(tmp_path, capfd):
    """The deprecation line comes first; the command then does what the new spelling does."""
    assert main(["sensor", "--scene-dir", str(tmp_path / "missing")]) == 2
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 2 and "--scene-dir is deprecated" in err[0] and "use --data" in err[0]
    assert err[1].startswith("specdepth: error: ") and "missing" in err[1]
    assert main(["sensor", "--data", str(tmp_path / "missing")]) == 2
    assert len(capfd.readouterr().err.splitlines()) == 1


@pytest.mark.parametrize("argv, option", [(["generate", "--count", "1"], "-o/--output"),
                                          (["sensor"], "--data"), (["show", "-o", "s.png"], "--data"),
                                          (["material", "-o", "o"], "--color")])
def test_an_option_with_an_old_spelling_is_still_required(argv, option, capfd):
    assert main(argv) == 2
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 1 and f"{option} is required" in err[0]


@pytest.mark.parametrize("text, size", [("424x240", (424, 240)), ("256", (256, 256)), (" 64 X 32 ", (64, 32))])
def test_resolution_is_wxh_or_s(text, size):
    assert resolution(text) == size


@pytest.mark.parametrize("text", ["0", "x", "12x", "-3", "1.5", "64x0", "64x32x2", ""])
def test_bad_resolution_names_the_option(text):
    with pytest.raises(InputError, match="--size.*WxH or S"):
        resolution(text, "--size")


def test_one_resolution_parser_behind_every_resolution_option(tmp_path, capfd):
    assert main(["generate", "-o", str(tmp_path / "g"), "--count", "1", "--resolution", "64x"]) == 2
    assert "--resolution '64x'" in capfd.readouterr().err
    assert main(["eval-nets", "--weights", "w.onnx", "--cleargrasp", str(tmp_path), "--cleargrasp-size", "a"]) == 2
    assert "--cleargrasp-size 'a'" in capfd.readouterr().err


@pytest.mark.parametrize("module, extra, argv", [
    ("bpy", "render", ["generate", "-o", "{tmp}/g", "--count", "1"]),
    ("bpy", "render", ["material", "--color", "{tmp}/p.png", "-o", "{tmp}/m"]),
    ("torch", "train", ["train", "normals", "--data", "{tmp}", "-o", "{tmp}/r"]),
    ("torch", "train", ["train", "material", "--data", "{tmp}", "-o", "{tmp}/r"]),
    ("torch", "train", ["export-onnx", "--weights", "{tmp}/w.safetensors"]),
    ("pyrealsense2", "realsense", ["capture", "-o", "{tmp}/c"]),
    ("pyrealsense2", "realsense", ["complete", "--bag", "{tmp}/x.bag", "-o", "{tmp}/o"]),
])
def test_a_missing_extra_is_one_line_naming_it(module, extra, argv, tmp_path, monkeypatch, capfd):
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed: find_spec gives None
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 1 and f"pip install 'specdepth[{extra}]'" in err[0], err
    assert not list(tmp_path.iterdir())  # nothing written


def test_stereo_level_without_blender_names_the_extra(tmp_path, monkeypatch, capfd):
    from specdepth.scene.sample import REQUIRED_FILES

    sample = tmp_path / "000000"
    sample.mkdir()
    for name in (*REQUIRED_FILES, "scene.json"):
        (sample / name).write_text("{}")
    monkeypatch.setitem(sys.modules, "bpy", None)
    assert main(["sensor", "--data", str(tmp_path), "--level", "stereo"]) == 2
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 1 and "pip install 'specdepth[render]'" in err[0] and "--level rules" in err[0]


def test_help_and_version_import_nothing_heavy(tmp_path):
    """``--help`` of every command but generate and sensor (whose choices and defaults are the
    generator's and the sensor model's) imports neither numpy nor the rest."""
    script = (
        "import contextlib, io, json, sys\n"
        "from specdepth.cli.main import main\n"
        "heavy = ('numpy', 'numba', 'matplotlib', 'onnxruntime', 'cv2', 'scipy', 'rich', 'torch')\n"
        "found = {}\n"
        "for argv in json.loads(sys.argv[1]):\n"
        "    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "        main(argv)\n"
        "    found[' '.join(argv)] = sorted(m for m in heavy if m in sys.modules)\n"
        "print(json.dumps(found))\n")
    cases = [["--version"], ["--help"], *([c, "--help"] for c in ("complete", "capture", "demo", "show", "train",
                                                                   "export-onnx", "eval-nets", "evaluate", "material")),
             ["train", "normals", "--help"], ["train", "material", "--help"]]
    proc = subprocess.run([sys.executable, "-c", script, json.dumps(cases)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {" ".join(c): [] for c in cases}


def test_complete_checks_inputs_before_loading_the_networks(tmp_path, monkeypatch, capfd):
    def refuse(*args, **kwargs):
        raise AssertionError("the networks were loaded before the inputs were checked")

    monkeypatch.setattr(complete_cli, "load_guidance", refuse)
    monkeypatch.setattr(complete_cli, "compile_kernels", refuse)
    (tmp_path / "frames").mkdir()
    for argv in (["--color", str(tmp_path / "c.png"), "--depth", str(tmp_path / "d.png"),
                  "--intrinsics", str(tmp_path / "k.json")],
                 ["--bag", str(tmp_path / "missing.bag")],
                 ["--data", str(tmp_path / "frames")]):
        assert main(["complete", *argv, "-o", str(tmp_path / "out")]) == 2, argv
        assert len(capfd.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("cold", [True, False])
def test_compiling_the_kernels_is_said_once_when_the_cache_is_cold(cold, monkeypatch, capfd):
    from specdepth.depth import _kernels

    calls = []
    monkeypatch.setattr(_kernels, "cached", lambda: not cold)
    monkeypatch.setattr(_kernels, "warm_up", lambda: calls.append(1))
    complete_cli.compile_kernels()
    assert calls == [1]
    assert ("compiling the depth solver's kernels" in capfd.readouterr().err) is cold
