"""The output folder of one corrected frame: depth maps any tool reads, a figure, a point cloud
and a JSON report. Every file is written under a temporary name and renamed."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.geometry.backproject import point_cloud
from specdepth.io import (write_boundaries_png, write_depth_npy, write_depth_png, write_normals_png,
                          write_point_cloud_ply)
from specdepth.io.jsonfile import write_json
from specdepth.pipeline.correct import CorrectionResult
from specdepth.viz import comparison_figure

OUTPUT_FILES = ("depth_completed.png", "depth_completed.npy", "depth_cleaned.png", "normals.png", "boundaries.png",
                "comparison.png", "cloud.ply", "report.json")
PNG_DEPTH_SCALE = 0.001  # outputs are always millimetres in 16-bit PNGs


def coverage(depth: np.ndarray) -> float:
    """Fraction of pixels with depth (> 0)."""
    return float(np.mean(depth > 0))


def unanchored_to_zero(completed: np.ndarray) -> np.ndarray:
    """``completed`` with depth the mm PNG would store as 0 (below 0.5 mm, negatives included) set
    to 0 = no depth. The solver leaves ~0 m (even slightly negative) in hole regions that no
    observed depth reaches (e.g. a shiny object without any raw depth inside its boundaries);
    zeroing them keeps the PNG, the .npy and the point cloud consistent and writable."""
    return np.where(completed >= PNG_DEPTH_SCALE / 2, completed, 0.0).astype(np.float32)


def write_frame_outputs(out_dir: Path, color: np.ndarray, raw: np.ndarray, result: CorrectionResult,
                        intrinsics: Intrinsics, report: dict, truth: np.ndarray | None = None) -> dict:
    """Write OUTPUT_FILES into ``out_dir`` (which must exist); returns the report as written.

    ``report`` is extended with coverage and the output list; ``truth`` (metres), when known,
    adds a ground-truth panel to the figure. A ``report["timings"]`` dict gets "write_outputs"
    (seconds spent writing the other files) before the report itself is written.
    """
    start = time.perf_counter()
    completed = unanchored_to_zero(result.completed)
    write_depth_png(out_dir / "depth_completed.png", completed, PNG_DEPTH_SCALE)
    write_depth_npy(out_dir / "depth_completed.npy", completed)
    write_depth_png(out_dir / "depth_cleaned.png", result.cleaned, PNG_DEPTH_SCALE)
    write_normals_png(out_dir / "normals.png", result.normals)  # the guidance used, predicted or given
    write_boundaries_png(out_dir / "boundaries.png", result.boundaries)
    panels = [("raw", raw), ("cleaned", result.cleaned), ("completed", completed)]
    if truth is not None:
        panels.append(("ground truth", truth))
    near, far = comparison_figure(out_dir / "comparison.png", color, panels)
    points, colors = point_cloud(completed, intrinsics, color)
    write_point_cloud_ply(out_dir / "cloud.ply", points, colors)
    report = dict(report)
    report["coverage"] = {"raw": coverage(raw), "cleaned": coverage(result.cleaned),
                          "completed": coverage(completed)}
    report["figure_depth_range_m"] = [round(near, 4), round(far, 4)]
    report["outputs"] = {name: str(out_dir / name) for name in OUTPUT_FILES}
    if isinstance(report.get("timings"), dict):
        report["timings"] = {**report["timings"], "write_outputs": round(time.perf_counter() - start, 4)}
    write_json(out_dir / "report.json", report)
    return report
