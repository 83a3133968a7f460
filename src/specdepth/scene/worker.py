"""What one render process does before and while it renders, whoever started it.

``specdepth generate`` renders in worker processes: spawned ``multiprocessing`` processes on one
machine (:mod:`specdepth.cli.render_pool`) or Ray actors on a cluster
(:mod:`specdepth.scene.distributed`). Both prepare the same way: Blender's console output goes
to /dev/null, Blender's script folders are dropped from ``sys.path`` (see below), ``bpy`` is
imported once, and then each index is rendered with
``render_sample(sampler(seed, index, settings), sample_dir(out, index))``.
"""

from __future__ import annotations

import os
import re
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from specdepth.scene.dataset import SAMPLER_MODES, sample_dir
from specdepth.scene.settings import SamplingSettings

# Blender adds its script folders (holding a pure-Python ``bpy`` package) to sys.path; a spawned
# child inherits a parent's sys.path, and that package would shadow the real ``bpy`` module.
BLENDER_SCRIPTS = re.compile(r"[\\/](bpy|blender)[\\/]\d+\.\d+[\\/]scripts([\\/]|$)")

#: One rendered index: ("done", seconds) | ("skip", None) (the sample folder exists) |
#: ("fail", traceback text).
Outcome = tuple[str, object]


def silence_output() -> None:
    """Send this process's stdout and stderr (file descriptors 1 and 2) to /dev/null: Blender
    prints "Fra:" and "Saved:" lines for every render."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)


def load_renderer(mode: str, out: str | Path, seed: int,
                  settings: SamplingSettings) -> Callable[[int], Outcome]:
    """Import Blender (once per process) and return ``render(index) -> Outcome`` for one dataset.

    ``mode`` is a CLI mode (``depth`` or ``material``). The returned function never raises for a
    failed sample: an existing sample folder is a "skip", any exception a "fail"."""
    if "bpy" not in sys.modules:
        sys.path[:] = [p for p in sys.path if not BLENDER_SCRIPTS.search(p)]
    from specdepth.scene.blender import render_sample
    from specdepth.scene.sampling import SAMPLERS

    sampler = SAMPLERS[SAMPLER_MODES[mode]]

    def render(index: int) -> Outcome:
        t0 = time.perf_counter()
        try:
            render_sample(sampler(seed, index, settings), sample_dir(out, index))
        except FileExistsError:
            return "skip", None
        except Exception:
            return "fail", traceback.format_exc()
        return "done", time.perf_counter() - t0

    return render
