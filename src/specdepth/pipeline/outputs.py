"""The output folder of one corrected frame: depth maps any tool reads, a figure, a point cloud
and a JSON report. Every file is written under a temporary name and renamed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.geometry.backproject import point_cloud
from specdepth.io import atomic_write, write_depth_npy, write_depth_png, write_point_cloud_ply
from specdepth.pipeline.correct import CorrectionResult
from specdepth.viz import comparison_figure

OUTPUT_FILES = ("depth_completed.png", "depth_completed.npy", "depth_cleaned.png", "comparison.png",
                "cloud.ply", "report.json")
PNG_DEPTH_SCALE = 0.001  # outputs are always millimetres in 16-bit PNGs


def coverage(depth: np.ndarray) -> float:
    """Fraction of pixels with depth (> 0)."""
    return float(np.mean(depth > 0))


def write_json(path: Path, data: dict) -> None:
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def write_frame_outputs(out_dir: Path, color: np.ndarray, raw: np.ndarray, result: CorrectionResult,
                        intrinsics: Intrinsics, report: dict, truth: np.ndarray | None = None) -> dict:
    """Write OUTPUT_FILES into ``out_dir`` (which must exist); returns the report as written.

    ``report`` is extended with coverage and the output list; ``truth`` (metres), when known,
    adds a ground-truth panel to the figure.
    """
    write_depth_png(out_dir / "depth_completed.png", result.completed, PNG_DEPTH_SCALE)
    write_depth_npy(out_dir / "depth_completed.npy", result.completed)
    write_depth_png(out_dir / "depth_cleaned.png", result.cleaned, PNG_DEPTH_SCALE)
    panels = [("raw", raw), ("cleaned", result.cleaned), ("completed", result.completed)]
    if truth is not None:
        panels.append(("ground truth", truth))
    near, far = comparison_figure(out_dir / "comparison.png", color, panels)
    points, colors = point_cloud(result.completed, intrinsics, color)
    write_point_cloud_ply(out_dir / "cloud.ply", points, colors)
    report = dict(report)
    report["coverage"] = {"raw": coverage(raw), "cleaned": coverage(result.cleaned),
                          "completed": coverage(result.completed)}
    report["figure_depth_range_m"] = [round(near, 4), round(far, 4)]
    report["outputs"] = {name: str(out_dir / name) for name in OUTPUT_FILES}
    write_json(out_dir / "report.json", report)
    return report
