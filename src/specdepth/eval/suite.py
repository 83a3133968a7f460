"""The whole evaluation run: every frame of every dataset through :class:`~specdepth.eval.runner.Evaluator`,
per-frame results cached so an interrupted run continues, then ``metrics.json``, the figures
and ``report.md`` in the report folder.

Report folder layout::

    REPORT_DIR/metrics.json                       settings, per-dataset aggregates, targets, per-frame RMSE
    REPORT_DIR/report.md                          the tables (specdepth.eval.report)
    REPORT_DIR/figures/<dataset>-<frame>-comparison.png, -errors.png   the first few frames of each dataset
    REPORT_DIR/frames/<dataset>/<frame>.json     the cache: one frame's metrics and timings

A cached frame is reused when its ``fingerprint`` (the evaluator's settings, the networks'
hash, :data:`~specdepth.eval.runner.EVAL_VERSION`) is the one of this run and its figures
exist where it should have some; otherwise it is evaluated again.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from specdepth.eval.datasets import FrameSource
from specdepth.eval.figures import comparison_png, error_png
from specdepth.eval.report import write_report
from specdepth.eval.runner import METHOD_KEYS, METHODS, Evaluator, aggregate, aggregate_removal, mean_timings
from specdepth.io.atomic import atomic_write
from specdepth.io.jsonfile import json_safe, write_json

#: Latency targets (wall seconds, 2 CPU cores, the full pipeline's total) by frame size (W, H).
#: Checked on the timings measured during the evaluation; the benchmark is the real number.
LATENCY_TARGETS_S = {(424, 240): 0.1, (1280, 720): 0.6}
#: Object-pixel targets on the simulated ("generator") sets: RMSE at least this fraction below
#: Zhang & Funkhouser's, δ1.05 at least this (percent).
MIN_RMSE_REDUCTION_VS_ZF = 0.30
MIN_OBJECT_DELTA_105 = 90.0
#: Of the object pixels whose raw depth was right (within 10 mm), the fraction the full pipeline
#: must keep (within 5 mm of the raw depth, :mod:`specdepth.metrics.preservation`), every set.
MIN_PRESERVED = 0.99
#: ClearGrasp's real frames: mean object RMSE at most ClearGrasp's own result (0.039 m on its
#: real test set), and the stretch goal.
CLEARGRASP_MAX_OBJECT_RMSE_M = 0.039
CLEARGRASP_STRETCH_OBJECT_RMSE_M = 0.029
#: On every ClearGrasp frame the full pipeline's object RMSE must be below these methods'.
CLEARGRASP_BEAT_EVERY_FRAME = ("telea", "zhang_funkhouser")


@dataclass
class DatasetSpec:
    """name: the report's label; kind: "generator" (simulated, the accuracy targets apply) or
    "cleargrasp" (real); path: the folder; sources: its frames."""

    name: str
    kind: str
    path: Path
    sources: list[FrameSource]


def _round(value, digits: int = 6):
    """Floats to ``digits`` significant digits (JSON size), recursively."""
    if isinstance(value, dict):
        return {k: _round(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_round(v, digits) for v in value]
    if isinstance(value, float) and math.isfinite(value) and value != 0.0:
        return round(value, digits - 1 - int(math.floor(math.log10(abs(value)))))
    return value


def mean_unanchored(frames) -> dict:
    """method -> region -> mean over frames of the unanchored fraction (frames where the region
    is not empty), and "frames_with_any": how many frames had any unanchored pixel there."""
    values: dict = {}
    for frame in frames:
        for method, regions in frame.items():
            for region, v in regions.items():
                if v is not None:
                    values.setdefault(method, {}).setdefault(region, []).append(v)
    return {m: {r: {"mean": float(sum(v) / len(v)), "frames_with_any": sum(x > 0 for x in v), "frames": len(v)}
                for r, v in regions.items()} for m, regions in values.items()}


def figure_paths(out_dir: Path, dataset: str, name: str) -> tuple[Path, Path]:
    base = out_dir / "figures" / f"{dataset}-{name}"
    return base.with_name(base.name + "-comparison.png"), base.with_name(base.name + "-errors.png")


def _read_cache(path: Path, fingerprint: dict) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(record, dict) and record.get("fingerprint") == json_safe(_round(fingerprint))
    return record if ok and set(METHOD_KEYS) <= set(record.get("metrics", {})) else None


def _write_cache(path: Path, record: dict) -> dict:
    """Write ``record`` compactly; return it as it reads back (rounded, NaN as None), so a run
    aggregates the same numbers whether its frames came from the cache or not."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(json_safe(_round(record)), allow_nan=False, separators=(",", ":"))
    with atomic_write(path) as tmp:
        Path(tmp).write_text(text + "\n")
    return json.loads(text)


def evaluate_dataset(spec: DatasetSpec, out_dir: Path, evaluator: Evaluator, figures: int = 3,
                     progress: Callable[[str], None] | None = None) -> list[dict]:
    """Per-frame records of one dataset (from the cache or evaluated now); figures for its
    first ``figures`` frames. ``progress(frame name)`` is called after each frame."""
    fingerprint = evaluator.fingerprint()
    records = []
    for i, source in enumerate(spec.sources):
        cache = out_dir / "frames" / spec.name / f"{source.name}.json"
        figs = figure_paths(out_dir, spec.name, source.name) if i < figures else ()
        record = _read_cache(cache, fingerprint)
        if record is None or not all(p.is_file() for p in figs):
            frame = source.load()
            result = evaluator.evaluate(frame)
            record = {"fingerprint": fingerprint, "dataset": spec.name, "name": source.name,
                      "size": [frame.intrinsics.width, frame.intrinsics.height], "info": frame.info,
                      "network_size": list(result.guidance.network_size), "metrics": result.metrics,
                      "timings": result.timings, "removal": result.removal,
                      "unanchored": result.unanchored}
            if figs:
                figs[0].parent.mkdir(parents=True, exist_ok=True)
                comparison_png(figs[0], frame, result.maps)
                error_png(figs[1], frame, result.maps, {k: v["objects"]["rmse"] for k, v in result.metrics.items()})
            record = _write_cache(cache, record)
        records.append(record)
        if progress is not None:
            progress(source.name)
    return records


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def _frames_won(per_frame: dict, rivals: tuple[str, ...]) -> tuple[int, int, list[str]]:
    """(frames where the full pipeline's object RMSE is below every rival's, frames where all of
    them have one, the names of the frames lost) from ``per_frame_object_rmse`` (frame ->
    method -> RMSE, None/NaN where not evaluated)."""
    won, lost = 0, []
    for name, rmse in per_frame.items():
        values = [rmse.get(k) for k in ("full",) + rivals]
        if not all(_finite(v) for v in values):
            continue  # no object pixel with truth in this frame
        if all(values[0] < v for v in values[1:]):
            won += 1
        else:
            lost.append(name)
    return won, won + len(lost), lost


def check_targets(datasets: dict) -> list[dict]:
    """The issue's targets against :func:`run_suite`'s ``datasets`` (aggregates and
    ``per_frame_object_rmse``): one row {"dataset", "target", "value", "required", "unit", "met"}
    each (unit "fraction", "%", "m", "s" or "frames"; a stretch goal has "stretch": True).

    On "generator" sets, the full pipeline's object pixels: RMSE at least 30 % below Zhang &
    Funkhouser's, δ1.05 >= 90 %. On "cleargrasp": object RMSE below Telea's and Zhang &
    Funkhouser's on every frame (value = frames won, required = frames; "frames_lost" names the
    others), mean object RMSE <= 39 mm (stretch 29 mm). Every set: >= 99 % of the object pixels
    whose raw depth was right kept ("preserved"). Latency: the full pipeline's mean total wall
    time per frame at the sizes of LATENCY_TARGETS_S, as measured during the evaluation (beside
    whatever else ran on the machine; the benchmark is the real number). A value that is
    missing (a method not evaluated) is NaN and fails its target."""
    rows = []

    def row(name, target, value, required, unit, met, **extra):
        value = math.nan if value is None else value
        rows.append({"dataset": name, "target": target, "value": value, "required": required, "unit": unit,
                     "met": bool(met), **extra})

    for name, ds in datasets.items():
        def obj(method: str, key: str) -> float:
            value = ds["metrics"].get(method, {}).get("objects", {}).get(key)
            return value if _finite(value) else math.nan

        full = obj("full", "rmse")
        if ds["kind"] == "generator":
            zf = obj("zhang_funkhouser", "rmse")
            reduction = 1.0 - full / zf if zf > 0 else math.nan
            row(name, "object RMSE ≥ 30 % below Zhang & Funkhouser", reduction, MIN_RMSE_REDUCTION_VS_ZF, "fraction",
                reduction >= MIN_RMSE_REDUCTION_VS_ZF)
            d105 = obj("full", "delta_1.05")
            row(name, "object δ1.05 ≥ 90 %", d105, MIN_OBJECT_DELTA_105, "%", d105 >= MIN_OBJECT_DELTA_105)
        elif ds["kind"] == "cleargrasp":
            won, frames, lost = _frames_won(ds.get("per_frame_object_rmse") or {}, CLEARGRASP_BEAT_EVERY_FRAME)
            row(name, "object RMSE below Telea and Zhang & Funkhouser on every frame", won, frames, "frames",
                frames > 0 and won == frames, frames_lost=lost)
            row(name, "mean object RMSE ≤ 39 mm (ClearGrasp's own result)", full, CLEARGRASP_MAX_OBJECT_RMSE_M, "m",
                full <= CLEARGRASP_MAX_OBJECT_RMSE_M)
            row(name, "mean object RMSE ≤ 29 mm", full, CLEARGRASP_STRETCH_OBJECT_RMSE_M, "m",
                full <= CLEARGRASP_STRETCH_OBJECT_RMSE_M, stretch=True)
        preserved = obj("full", "preserved")
        row(name, "object pixels the camera had right kept ≥ 99 %", preserved, MIN_PRESERVED, "fraction",
            preserved >= MIN_PRESERVED)
        size = tuple(ds["size"]) if ds.get("size") else None
        if size in LATENCY_TARGETS_S and "full" in ds["timings"]:
            total = ds["timings"]["full"]["total"]
            row(name, f"total latency at {size[0]}x{size[1]} ≤ {LATENCY_TARGETS_S[size]} s "
                      "(during the evaluation, not the benchmark)", total, LATENCY_TARGETS_S[size], "s",
                total <= LATENCY_TARGETS_S[size])
    return rows


def run_suite(datasets: list[DatasetSpec], out_dir: str | Path, evaluator: Evaluator, figures: int = 3,
              progress: Callable[[str, str], None] | None = None, context: dict | None = None) -> dict:
    """Evaluate every dataset, write ``metrics.json`` and ``report.md`` into ``out_dir`` (which
    must exist) and return the metrics. ``progress(dataset, frame)`` after each frame;
    ``context`` (e.g. {"command", "version"}) is recorded as it is."""
    out_dir = Path(out_dir)
    result = {**(context or {}), "settings": evaluator.fingerprint(),
              "methods": {m.key: {"label": m.label, "sparse": m.sparse, "description": m.description} for m in METHODS},
              "aggregation": "each metric per frame, then the mean over the frames where it was evaluated "
                             "(DESIGN.md); coverage over the frames where the region is not empty",
              "datasets": {}}
    for spec in datasets:
        records = evaluate_dataset(spec, out_dir, evaluator, figures,
                                   None if progress is None else (lambda name, s=spec: progress(s.name, name)))
        sizes = {tuple(r["size"]) for r in records}
        result["datasets"][spec.name] = {
            "kind": spec.kind, "path": str(spec.path), "frames": len(records),
            "size": list(sizes.pop()) if len(sizes) == 1 else None,
            "network_size": records[0]["network_size"] if records else None,
            "metrics": aggregate(r["metrics"] for r in records),
            "timings": mean_timings(r["timings"] for r in records),
            "removal": aggregate_removal(r.get("removal") for r in records),
            "unanchored": mean_unanchored(r.get("unanchored") or {} for r in records),
            "per_frame_object_rmse": {r["name"]: {k: r["metrics"][k]["objects"]["rmse"] for k in METHOD_KEYS}
                                      for r in records},
            "figures": [str(p.relative_to(out_dir)) for r in records[:figures]
                        for p in figure_paths(out_dir, spec.name, r["name"])],
        }
    result["targets"] = check_targets(result["datasets"])
    result = _round(result)
    write_json(out_dir / "metrics.json", result)
    write_report(out_dir / "report.md", result)
    return result
