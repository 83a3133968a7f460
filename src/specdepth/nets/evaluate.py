"""Metrics of predicted normal and boundary maps over a dataset, with the one definition of each
metric in :mod:`specdepth.metrics` (numpy only: works with either predictor backend).

:class:`MapMetrics` accumulates images: normals pooled over all pixels
(:class:`~specdepth.metrics.normals.PooledNormalMetrics`) and averaged per image
(:func:`~specdepth.metrics.common.mean_over_images`); boundaries at 2 px tolerance — P/R/F1 at
threshold 0.5 pooled and per image, ODS F (pooled over the dataset) and OIS F. Training
validation and ``specdepth eval-nets`` both use it, on generated samples
(:func:`evaluate_folders`) and on ClearGrasp's real frames (:func:`evaluate_cleargrasp`, read by
:mod:`specdepth.io.cleargrasp`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import cv2
import numpy as np

from specdepth.errors import InputError
from specdepth.metrics.boundaries import (BOUNDARY_THRESHOLDS, BOUNDARY_TOLERANCE_PX, boundary_counts, boundary_ods,
                                          boundary_ois, boundary_result)
from specdepth.metrics.common import mean_over_images
from specdepth.metrics.normals import PooledNormalMetrics, normal_angle_errors, normal_metrics

FLAT_KEYS = ("normal_mean", "normal_median", "normal_pct_11_25", "normal_pct_22_5", "normal_pct_30",
             "boundary_precision", "boundary_recall", "boundary_f1", "boundary_ods_f", "boundary_ods_threshold")


class MapMetrics:
    """Accumulates per-image normal and boundary errors; :meth:`result` summarises them."""

    def __init__(self, thresholds: Iterable[float] = BOUNDARY_THRESHOLDS, tolerance_px: float = BOUNDARY_TOLERANCE_PX,
                 decision_threshold: float = 0.5) -> None:
        self.thresholds = tuple(float(t) for t in thresholds)
        if decision_threshold not in self.thresholds:
            self.thresholds = tuple(sorted(self.thresholds + (decision_threshold,)))
        self.decision_index = self.thresholds.index(decision_threshold)
        self.decision_threshold = decision_threshold
        self.tolerance_px = tolerance_px
        self.pooled_normals = PooledNormalMetrics()
        self.normal_rows: list[dict] = []
        self.boundary_rows: list[dict] = []
        self.boundary_image_counts: list[np.ndarray] = []

    def add_normals(self, pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None, name: str = "") -> dict:
        """Add one image's (H, W, 3) predicted and true normals; returns its metrics."""
        angles = normal_angle_errors(pred, truth, mask)
        self.pooled_normals.add(angles)
        row = normal_metrics(pred, truth, mask) | {"name": name}
        self.normal_rows.append(row)
        return row

    def add_boundary(self, prob: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None, name: str = "") -> dict:
        """Add one image's (H, W) boundary probability and true boundary map; returns its metrics."""
        counts = boundary_counts(prob, truth, self.thresholds, self.tolerance_px, mask)
        self.boundary_image_counts.append(counts)
        row = boundary_result(counts[self.decision_index]) | {"name": name}
        self.boundary_rows.append(row)
        return row

    def result(self, per_image: bool = False) -> dict:
        out: dict = {}
        if self.normal_rows:
            rows = [{k: v for k, v in r.items() if k != "name"} for r in self.normal_rows]
            out["normals"] = {"pooled": self.pooled_normals.result(), "per_image_mean": mean_over_images(rows),
                              "units": "degrees; pct_* = % of pixels below 11.25, 22.5, 30 degrees"}
            if per_image:
                out["normals"]["images"] = self.normal_rows
        if self.boundary_rows:
            total = np.sum(self.boundary_image_counts, axis=0)
            rows = [{k: r[k] for k in ("precision", "recall", "f1", "count")} for r in self.boundary_rows]
            out["boundaries"] = {
                "tolerance_px": self.tolerance_px, "threshold": self.decision_threshold,
                "pooled": boundary_result(total[self.decision_index]), "per_image_mean": mean_over_images(rows),
                **boundary_ods(total, self.thresholds), "ois_f": boundary_ois(self.boundary_image_counts),
                "units": "fractions in [0, 1]; ODS/OIS over thresholds " f"{self.thresholds[0]:g}..{self.thresholds[-1]:g}",
            }
            if per_image:
                out["boundaries"]["images"] = self.boundary_rows
        return out

    def flat(self) -> dict[str, float]:
        """Scalar summary (pooled figures, ODS) with the keys of :data:`FLAT_KEYS` that apply."""
        res = self.result()
        flat: dict[str, float] = {}
        if "normals" in res:
            p = res["normals"]["pooled"]
            flat.update({"normal_mean": p["mean"], "normal_median": p["median"], "normal_pct_11_25": p["pct_11_25"],
                         "normal_pct_22_5": p["pct_22_5"], "normal_pct_30": p["pct_30"]})
        if "boundaries" in res:
            b = res["boundaries"]
            flat.update({"boundary_precision": b["pooled"]["precision"], "boundary_recall": b["pooled"]["recall"],
                         "boundary_f1": b["pooled"]["f1"], "boundary_ods_f": b["ods_f"],
                         "boundary_ods_threshold": b["ods_threshold"]})
        return flat


def evaluate_folders(predict: Callable[[np.ndarray], tuple], folders: list[Path], outputs: Iterable[str],
                     progress: Callable[[int], None] | None = None) -> MapMetrics:
    """Run ``predict(color) -> (normals | None, boundary | None)`` on each sample folder at its
    stored size and score the outputs named in ``outputs`` ("normals", "boundary")."""
    from specdepth.nets.samples import read_item

    outputs = set(outputs)
    task = "joint" if outputs == {"normals", "boundary"} else ("normals" if "normals" in outputs else "boundaries")
    metrics = MapMetrics()
    for i, folder in enumerate(folders):
        item = read_item(folder, task)
        normals, boundary = predict(item["color"])
        if "normals" in outputs:
            metrics.add_normals(normals, item["normals"], name=folder.name)
        if "boundary" in outputs:
            metrics.add_boundary(boundary, item["boundary"], name=folder.name)
        if progress is not None:
            progress(i + 1)
    return metrics


# ---------------------------------------------------------------------------------------------
# ClearGrasp real frames


def cleargrasp_frames(root: str | Path) -> list[dict[str, Path]]:
    """The frames of a ClearGrasp folder that have normals: {"name", "color", "normals", "mask"}
    paths (mask None where the frame has none)."""
    from specdepth.io import cleargrasp

    frames = []
    for name in cleargrasp.frame_names(root, "a ClearGrasp folder with N-transparent-rgb-img.jpg and N-normals.exr"):
        path = {part: cleargrasp.frame_path(root, name, part) for part in (cleargrasp.COLOR, cleargrasp.NORMALS,
                                                                            cleargrasp.MASK)}
        if path[cleargrasp.NORMALS].is_file():
            frames.append({"name": name, "color": path[cleargrasp.COLOR], "normals": path[cleargrasp.NORMALS],
                           "mask": path[cleargrasp.MASK] if path[cleargrasp.MASK].is_file() else None})
    if not frames:
        raise InputError(f"{root}: no ClearGrasp frames (N-transparent-rgb-img.jpg with N-normals.exr)")
    return frames


def evaluate_cleargrasp(predict: Callable[[np.ndarray], tuple], root: str | Path,
                        size: tuple[int, int] | None = (424, 240)) -> dict:
    """Normal errors on ClearGrasp's real frames: over every pixel with a true normal and inside
    the transparent objects' masks. The colour is resized to ``size`` = (W, H) (None: as stored,
    1280x720) and the truth by nearest neighbour to the same size."""
    from specdepth.io import read_color
    from specdepth.io.cleargrasp import read_cleargrasp_mask, read_cleargrasp_normals

    everywhere, inside = MapMetrics(), MapMetrics()
    for frame in cleargrasp_frames(root):
        color = read_color(frame["color"])
        truth, valid = read_cleargrasp_normals(frame["normals"])
        mask = read_cleargrasp_mask(frame["mask"]) if frame["mask"] else None
        if size is not None and tuple(size) != (color.shape[1], color.shape[0]):
            color = cv2.resize(color, tuple(size), interpolation=cv2.INTER_AREA)
            truth = cv2.resize(truth, tuple(size), interpolation=cv2.INTER_NEAREST)
            valid = cv2.resize(valid.astype(np.uint8), tuple(size), interpolation=cv2.INTER_NEAREST) > 0
            if mask is not None:
                mask = cv2.resize(mask.astype(np.uint8), tuple(size), interpolation=cv2.INTER_NEAREST) > 0
        normals, _ = predict(color)
        if normals is None:
            raise InputError("ClearGrasp evaluation needs a normals network (task normals or joint)")
        everywhere.add_normals(normals, truth, valid, name=frame["name"])
        if mask is not None:
            inside.add_normals(normals, truth, valid & mask, name=frame["name"])
    out = {"root": str(root), "frames": len(everywhere.normal_rows),
           "size": list(size) if size is not None else "as stored",
           "convention": "ClearGrasp (x, y up, z to viewer) converted to OpenCV (x, -y, -z); (-1,-1,-1) = no normal",
           "all_pixels": everywhere.result(per_image=True)["normals"]}
    if inside.normal_rows:
        out["inside_mask"] = inside.result(per_image=True)["normals"]
    return out
