"""The run folder of a training run (any task) and its bookkeeping: the rules for starting and
resuming (:func:`resumed_config`), ``log.csv`` (:class:`RunLog`), the progress bar, and the
seeds derived from the run's seed (:func:`seed_for`)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from specdepth.errors import InputError

CONFIG_FILE, LOG_FILE = "config.json", "log.csv"


def seed_for(*parts: int) -> int:
    """One 32-bit seed from the run's seed and e.g. (epoch, rank): numpy's SeedSequence."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def resumed_config(config, resume: bool):
    """The run folder's rules: on ``resume`` the saved RUN_DIR/config.json (of ``config``'s class)
    with the options of ``config`` that may change (``RESUMABLE``), checked; else None, after
    making sure the folder holds no run yet. InputError for a missing -o, a file in its place,
    nothing to resume, a run already there, or --init with --resume."""
    from specdepth.nets.checkpoint import exists as checkpoint_exists

    run_dir = Path(config.output)
    if not config.output:
        raise InputError("no run folder given (-o RUN_DIR)")
    if run_dir.exists() and not run_dir.is_dir():
        raise InputError(f"{run_dir}: the run folder is a file; pass a folder with -o")
    if resume and getattr(config, "init", None):
        raise InputError(f"{run_dir}: --init starts a new run, --resume continues this one (from its checkpoint); "
                         "drop --init")
    if resume:
        if not checkpoint_exists(run_dir) or not (run_dir / CONFIG_FILE).is_file():
            raise InputError(f"{run_dir}: no run to resume (config.json and checkpoint.json missing); drop --resume to start one")
        saved = type(config).load(run_dir / CONFIG_FILE)
        for key in config.RESUMABLE:
            setattr(saved, key, getattr(config, key))
        saved.output = config.output
        saved.check()
        return saved
    if checkpoint_exists(run_dir):
        raise InputError(f"{run_dir}: holds a run already (checkpoint.json); pass --resume to continue it or choose another -o")
    return None


class RunLog:
    """log.csv with ``columns``, rewritten whole (atomically) each epoch; on resume the rows after
    the resumed epoch ``keep_until`` are dropped."""

    def __init__(self, path: Path, keep_until: int, columns: tuple[str, ...]) -> None:
        self.path = path
        self.columns = tuple(columns)
        self.rows: list[dict] = []
        if path.is_file() and keep_until > 0:
            with open(path, newline="") as f:
                self.rows = [r for r in csv.DictReader(f) if r.get("epoch", "").isdigit() and int(r["epoch"]) <= keep_until]

    def add(self, row: dict) -> None:
        from specdepth.io.atomic import atomic_write

        self.rows.append({k: _fmt(row.get(k)) for k in self.columns})
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(self.rows)
        with atomic_write(self.path) as tmp:
            tmp.write_text(buf.getvalue())


def _fmt(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def progress_bar(enabled: bool):
    """(rich Progress with a loss field, its stderr Console); ``enabled`` False: a silent bar."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    console = Console(stderr=True, highlight=False)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("loss {task.fields[loss]}"), TimeElapsedColumn(), TextColumn("eta"),
                        TimeRemainingColumn(), console=console, disable=not enabled)
    return progress, console
