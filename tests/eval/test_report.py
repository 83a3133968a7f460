"""report.md from a hand-made metrics.json: the regions, "never worse where the camera was
right", per-frame tables for the small sets, targets, and methods a dataset lacks."""

from __future__ import annotations

import math

from specdepth.eval.datasets import REGIONS
from specdepth.eval.report import render_report

METHODS = {"raw": {"label": "raw depth", "sparse": True, "description": "the sensor's depth"},
           "zhang_funkhouser": {"label": "Zhang & Funkhouser", "sparse": False, "description": "no removal"},
           "full": {"label": "full pipeline", "sparse": False, "description": "the shipped default"},
           "thesis": {"label": "thesis removal", "sparse": False, "description": "removal (a)+(c)"}}


def _region(rmse, preserved, frames=2):
    return {"rmse": rmse, "mae": rmse, "rel": 0.01, "delta_1.05": 95.0, "delta_1.10": 98.0, "delta_1.25": 99.0,
            "coverage": 1.0, "images": frames, "frames": frames, "count": 100, "preserved": preserved,
            "raw_right": 1000, "raw_kept": int(1000 * preserved) if preserved == preserved else 0}


def _dataset(kind, methods, frames, empty=()):
    metrics = {m: {r: (_region(math.nan, math.nan, 0) if r in empty else _region(0.001 * (i + 1), 1.0 - 0.01 * i))
                   for r in REGIONS} for i, m in enumerate(methods)}
    per_frame = {f"{j:03d}": {m: 0.001 * (i + 1) + 0.0001 * j for i, m in enumerate(methods)} for j in range(frames)}
    return {"kind": kind, "path": "/data", "frames": frames, "size": [64, 48], "network_size": [64, 48],
            "metrics": metrics, "timings": {"full": {"total": 0.05}}, "per_frame_object_rmse": per_frame,
            "removal": {"full": {r: {"any": {"removed": 5, "precision": 0.5, "recall": 0.25}} for r in ("all", "objects")},
                        "thesis": {r: {"any": {"removed": 7, "precision": 0.4, "recall": 0.5}} for r in ("all", "objects")}},
            "figures": []}


def _result():
    return {"settings": {"guidance": {"name": "net"}}, "methods": METHODS, "aggregation": "per frame, then mean",
            "datasets": {"sim": _dataset("generator", list(METHODS), 12, empty=("transparent",)),
                         "cg": _dataset("cleargrasp", ["raw", "zhang_funkhouser", "full"], 2,
                                        empty=("diffuse", "specular"))},
            "targets": [{"dataset": "cg", "target": "object RMSE below Telea and Zhang & Funkhouser on every frame",
                         "value": 1, "required": 2, "unit": "frames", "met": False, "frames_lost": ["001"]},
                        {"dataset": "cg", "target": "mean object RMSE ≤ 29 mm", "value": 0.031, "required": 0.029,
                         "unit": "m", "met": False, "stretch": True},
                        {"dataset": "sim", "target": "object pixels the camera had right kept ≥ 99 %",
                         "value": 0.995, "required": 0.99, "unit": "fraction", "met": True}]}


def test_report_tables():
    lines = render_report(_result()).splitlines()
    text = "\n".join(lines)
    # never worse where the camera was right: methods x datasets (objects, all), "–" where a set lacks one
    head = lines.index("| method | sim: objects [%] | sim: all [%] | cg: objects [%] | cg: all [%] |")
    assert lines[head + 2] == "| raw depth | 100.00 | 100.00 | 100.00 | 100.00 |"
    assert lines[head + 4] == "| **full pipeline** | 98.00 | 98.00 | 98.00 | 98.00 |"
    assert lines[head + 5] == "| thesis removal | 97.00 | 97.00 | – | – |"
    # region tables: every non-empty region, with their titles; empty ones named once
    for title in ("sim: diffuse-object pixels", "sim: specular-object pixels", "cg: transparent-object pixels",
                  "sim: pixels that were holes in the raw depth"):
        assert f"### {title}" in lines, title
    assert "### sim: transparent-object pixels" not in lines and "No transparent-object pixels in sim." in lines
    assert "No diffuse-object pixels, specular-object pixels in cg." in lines
    # per-frame object RMSE only for the small set (12 frames > 10)
    assert "### sim: object RMSE per frame [mm]" not in lines
    head = lines.index("### cg: object RMSE per frame [mm]") + 2
    assert lines[head] == "| method | 000 | 001 | mean |"
    assert lines[head + 4] == "| **full pipeline** | 3.0 | 3.1 | 3.0 |"
    assert not any(line.startswith("| thesis removal |") for line in lines[head:head + 6])
    # removal names, targets (frames, stretch, fraction)
    assert "| learned (shipped default) | all steps | 5 |" in text and "| thesis | all steps | 7 |" in text
    assert ("| cg | object RMSE below Telea and Zhang & Funkhouser on every frame | 1 of 2 frames (lost: 001) | "
            "all 2 | **no** |") in lines
    assert "| cg | mean object RMSE ≤ 29 mm (stretch) | 31.0 mm | ≤ 29.0 mm | not yet |" in lines
    assert "| sim | object pixels the camera had right kept ≥ 99 % | 99.5 % | ≥ 99.0 % | yes |" in lines
