"""``specdepth sensor``: (re)simulate the D435's raw depth of existing samples.

``--data`` is a whole dataset (``OUT`` with ``dataset.json``) or one sample folder of it
(``OUT/000012``). Writes ``raw_depth.png`` (uint16 mm, aligned to ``color.png``) and
``raw_depth.json`` into each sample folder (:mod:`specdepth.sensor.outputs`); ``--keep-ir``
keeps the stereo level's ``ir_left.png`` / ``ir_right.png``. The sample's own files are never
changed. A sample that already has ``raw_depth.png`` is skipped unless ``--force``, so an
interrupted dataset run continues where it stopped.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from specdepth.cli.options import deprecated, required
from specdepth.extras import require_extra
from specdepth.errors import InputError

_SAMPLE_RE = re.compile(r"^\d{6}$")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sensor", help="simulate a RealSense D435's raw depth for generated samples",
        description="Simulate what a RealSense D435 would have measured in rendered samples (issue 4): "
                    "'rules' works from the ground-truth passes (fast, no Blender); 'stereo' rebuilds the scene in "
                    "Blender, renders the two IR views under the dot projector and stereo-matches them. Writes "
                    "raw_depth.png (uint16, 1 unit = 1 mm, 0 = no depth, aligned to color.png) and raw_depth.json "
                    "into each sample folder.", arguments=_arguments)
    p.set_defaults(run=run)


def _arguments(p: argparse.ArgumentParser) -> None:
    from specdepth.sensor.outputs import LEVELS

    data = p.add_argument("--data", type=Path, default=None, metavar="DIR",
                          help="a dataset folder (all its samples) or one sample folder of it (OUT/000012)")
    deprecated(p, data, "--scene-dir")
    p.add_argument("--level", choices=LEVELS, default="rules", help="simulation level (default rules)")
    p.add_argument("--keep-ir", action="store_true", help="also write ir_left.png and ir_right.png (stereo level)")
    force = p.add_argument("--force", action="store_true", help="replace existing raw_depth.png files")
    deprecated(p, force, "--overwrite")


def sample_folders(path: Path) -> list[Path]:
    """The sample folders under ``path``: itself if it is one, else its 6-digit sub-folders."""
    from specdepth.scene.sample import REQUIRED_FILES

    if not path.exists():
        raise InputError(f"{path}: no such folder; give a sample folder (OUT/000012) or a dataset folder")
    if not path.is_dir():
        raise InputError(f"{path}: is a file; give a sample folder (OUT/000012) or a dataset folder")
    if (path / "scene.json").is_file():
        folders = [path]
    else:
        folders = sorted(path / n for n in os.listdir(path) if _SAMPLE_RE.match(n) and (path / n).is_dir())
        if not folders:
            raise InputError(f"{path}: neither a sample folder (no scene.json) nor a dataset with sample folders")
    for folder in folders:
        missing = [name for name in REQUIRED_FILES if not (folder / name).is_file()]
        if missing:
            raise InputError(f"{folder}: not a complete sample (missing {', '.join(missing)}); "
                             "make samples with `specdepth generate`")
    return folders


def _simulate_rules(folder: Path, keep_ir: bool) -> None:
    from specdepth.scene.sample import read_sample
    from specdepth.sensor import D435Rig
    from specdepth.sensor.d435 import ir_intrinsics_of
    from specdepth.sensor.outputs import write_sensor_outputs
    from specdepth.sensor.rules import RulesParams, simulate_rules

    rig, params = D435Rig(), RulesParams()
    sample = read_sample(folder)
    write_sensor_outputs(folder, simulate_rules(sample, rig, params), "rules", rig, params,
                         ir=ir_intrinsics_of(sample["scene"]["camera"]))


def _stereo_backend():
    require_extra("render", "--level stereo (IR views rendered in Blender)", instead="use --level rules")
    from specdepth.scene.blender.render import resimulate_stereo

    return resimulate_stereo


def run(args: argparse.Namespace) -> int:
    from specdepth.cli.console import console

    required(args, "data", "--data")
    if args.keep_ir and args.level != "stereo":
        raise InputError("--keep-ir needs --level stereo (only the stereo level renders IR images)")
    folders = sample_folders(args.data)
    from specdepth.scene.sample import missing_files

    todo = [f for f in folders if args.force or missing_files(f, ("raw_depth",))]
    simulate = _stereo_backend() if args.level == "stereo" else _simulate_rules
    console.print(f"{args.level} level: {len(folders)} sample(s) in [bold]{args.data}[/bold], "
                  f"{len(folders) - len(todo)} already simulated, {len(todo)} to do")
    if not todo:
        return 0
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    t0 = time.perf_counter()
    with Progress(TextColumn(f"[bold]{args.level}[/bold]"), BarColumn(), MofNCompleteColumn(), TextColumn("ETA"),
                  TimeRemainingColumn(), console=console, transient=False) as progress:
        task = progress.add_task("sensor", total=len(todo))
        for folder in todo:
            if args.level == "stereo":
                _quiet_call(simulate, folder, args.keep_ir)
            else:
                simulate(folder, args.keep_ir)
            progress.advance(task)
    console.print(f"wrote raw_depth.png for {len(todo)} sample(s) in {time.perf_counter() - t0:.1f} s")
    return 0


def _quiet_call(fn, *args):
    """Run ``fn`` with the process's stdout sent to /dev/null (Blender prints render lines)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        return fn(*args)
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
