"""The render workers of ``specdepth generate`` on this machine, and the progress of both kinds.

Workers are processes of the ``spawn`` context; each imports Blender once and takes indices from
one shared queue. Blender's own console output is sent to /dev/null in the workers. With
``--ray`` the workers are Ray actors instead (:mod:`specdepth.scene.distributed`), on this
machine or a cluster, writing into the same (shared) output folder the same way.
"""

from __future__ import annotations

import os
import queue
import signal
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from specdepth.cli.console import console
from specdepth.scene import SamplingSettings
from specdepth.scene.worker import load_renderer, silence_output

_POLL_S = 0.2


def _worker(tasks, results, stop, out: str, mode: str, seed: int, settings: SamplingSettings) -> None:
    """Render the indices taken from ``tasks`` until a None or ``stop``; report on ``results``.

    Stopping happens between samples only: an exception raised by a signal handler during a
    render lands in Cycles' Python callbacks, which swallow it. A sample in progress is
    finished (or, if the parent kills the process, left as a temporary folder that the next
    run removes)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which sets ``stop``
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    pid = os.getpid()
    try:
        silence_output()
        render = load_renderer(mode, out, seed, settings)
        results.put(("ready", None, pid))
        while not stop.is_set():
            index = tasks.get()
            if index is None or stop.is_set():
                break
            results.put(("start", index, pid))
            kind, info = render(index)
            results.put((kind, index, pid if kind == "skip" else info))
    except KeyboardInterrupt:
        pass
    except Exception:
        results.put(("crash", None, traceback.format_exc()))


@dataclass
class RunResult:
    rendered: list[int] = field(default_factory=list)
    failed: dict[int, str] = field(default_factory=dict)
    seconds: float = 0.0
    interrupted: bool = False


def _progress():
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeRemainingColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task):
            n, t = task.fields.get("rendered", 0), task.elapsed or 0.0
            return Text(f"{60.0 * n / t:.1f} samples/min" if n and t > 0 else "-- samples/min", style="cyan")

    return Progress(TextColumn("[bold]rendering[/bold]"), BarColumn(), MofNCompleteColumn(), RateColumn(),
                    TextColumn("ETA"), TimeRemainingColumn(), console=console, transient=False)


def render_indices(out: Path, indices: list[int], total: int, mode: str, seed: int, settings: SamplingSettings,
                   workers: int) -> RunResult:
    """Render ``indices`` with ``workers`` spawned processes, showing progress of ``total``."""
    import multiprocessing

    result = RunResult()
    if not indices:
        return result
    ctx = multiprocessing.get_context("spawn")
    tasks, results, stop = ctx.Queue(), ctx.Queue(), ctx.Event()
    tasks.cancel_join_thread()  # never block exit on unsent indices
    for i in indices:
        tasks.put(i)
    n_workers = min(workers, len(indices))
    for _ in range(n_workers):
        tasks.put(None)
    procs = [ctx.Process(target=_worker, args=(tasks, results, stop, str(out), mode, seed, settings), daemon=True)
             for _ in range(n_workers)]
    pending = set(indices)
    in_flight: dict[int, int] = {}  # pid -> index
    t0 = time.perf_counter()
    progress = _progress()
    try:
        with progress:
            task = progress.add_task("render", total=total, completed=total - len(indices), rendered=0)
            for p in procs:
                p.start()
            while pending:
                try:
                    kind, index, info = results.get(timeout=_POLL_S)
                except queue.Empty:
                    dead = [p for p in procs if not p.is_alive()]
                    for p in dead:
                        lost = in_flight.pop(p.pid, None)
                        if lost is not None and lost in pending:
                            pending.discard(lost)
                            result.failed[lost] = f"worker {p.pid} died (exit code {p.exitcode})"
                    if len(dead) == len(procs):
                        # a worker that died before taking its indices leaves them unrendered
                        for i in sorted(pending):
                            result.failed[i] = "no worker left to render it"
                        pending.clear()
                    continue
                if kind == "start":
                    in_flight[info] = index
                elif kind in ("done", "skip", "fail"):
                    pending.discard(index)
                    for pid, i in list(in_flight.items()):
                        if i == index:
                            del in_flight[pid]
                    if kind == "fail":
                        result.failed[index] = info
                    else:
                        result.rendered.append(index) if kind == "done" else None
                        progress.update(task, advance=1, rendered=len(result.rendered))
                elif kind == "crash":
                    result.failed[-1 - len(result.failed)] = info
    except KeyboardInterrupt:
        result.interrupted = True
        stop.set()
        console.print(f"[yellow]stopping:[/yellow] letting {len(in_flight)} render(s) in progress finish "
                      "(Ctrl-C again to kill them; their temporary folders are removed by the next run)")
        try:
            for p in procs:
                p.join()
        except KeyboardInterrupt:
            for p in procs:
                p.kill()
    finally:
        stop.set()
        for p in procs:
            p.join(timeout=60)
            if p.is_alive():
                p.kill()
                p.join()
        tasks.close()
        results.close()
    result.seconds = time.perf_counter() - t0
    return result


def render_indices_ray(cluster, out: Path, indices: list[int], total: int, mode: str, seed: int,
                       settings: SamplingSettings, dataset: dict, workers: int) -> RunResult:
    """Render ``indices`` with ``workers`` Ray actors on ``cluster``, with the same progress and
    result as :func:`render_indices`."""
    from specdepth.scene.distributed import render_on_cluster

    result = RunResult()
    if not indices:
        return result
    t0 = time.perf_counter()
    progress = _progress()
    with progress:
        task = progress.add_task("render", total=total, completed=total - len(indices), rendered=0)

        def on_event(kind: str, index, info) -> None:
            if kind == "fail":
                result.failed[index] = info
            elif kind in ("done", "skip"):
                if kind == "done":
                    result.rendered.append(index)
                progress.update(task, advance=1, rendered=len(result.rendered))
            elif kind == "warn":
                progress.console.print(f"[yellow]warning:[/yellow] {info}")

        def on_stop(in_flight: int) -> None:
            progress.console.print(f"[yellow]stopping:[/yellow] letting {in_flight} render(s) in progress finish "
                                   "(Ctrl-C again to kill them; their temporary folders are removed by the next run)")

        result.interrupted = render_on_cluster(cluster, out, indices, mode, seed, settings, dataset, workers,
                                               on_event, on_stop)
    result.seconds = time.perf_counter() - t0
    return result
