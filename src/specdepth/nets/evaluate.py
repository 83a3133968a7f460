"""Metrics of predicted normal and boundary maps over a dataset, with the one definition of each
metric in :mod:`specdepth.metrics` (numpy only: works with either predictor backend).

:class:`MapMetrics` accumulates images: normals pooled over all pixels
(:class:`~specdepth.metrics.normals.PooledNormalMetrics`) and averaged per image
(:func:`~specdepth.metrics.common.mean_over_images`), also per region (table, objects, each
material class; ClearGrasp: the glass); boundaries at 2 px tolerance — P/R/F1 at threshold 0.5
pooled and per image, ODS F and OIS F; raw-depth reliability labels per region and the
"missing raw depth" baseline (:mod:`specdepth.metrics.reliability`). Training validation and
``specdepth eval-nets`` use it, on generated samples (:func:`evaluate_folders`) and on
ClearGrasp's real frames (:func:`evaluate_cleargrasp`, read by :mod:`specdepth.io.cleargrasp`).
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
from specdepth.metrics.reliability import (PooledReliability, label_stats, missing_baseline, pool_label_stats,
                                           reliability_labels)
from specdepth.truth import DIFFUSE, SPECULAR, TRANSPARENT, WRONG_DEPTH_M, WRONG_DEPTH_REL

FLAT_KEYS = ("normal_mean", "normal_median", "normal_pct_11_25", "normal_pct_22_5", "normal_pct_30",
             "boundary_precision", "boundary_recall", "boundary_f1", "boundary_ods_f", "boundary_ods_threshold")
#: The regions of a generated sample (:func:`sample_regions`), after "all pixels".
SAMPLE_REGIONS = ("table", "objects", "diffuse", "specular", "transparent")
NORMAL_UNITS = "degrees; pct_* = % of pixels below 11.25, 22.5, 30 degrees"
RELIABILITY_DEFINITION = (f"over pixels with true depth: missing = raw 0; wrong = |raw - truth| > "
                          f"{WRONG_DEPTH_M * 1000:g} mm and > {WRONG_DEPTH_REL * 100:g} % of truth; unreliable = missing "
                          "or wrong; fractions of 'count'; baseline_raw_missing predicts unreliable where raw is 0 "
                          "(P/R/F1 at its threshold, ROC AUC)")


def sample_regions(mask: np.ndarray, classes: np.ndarray) -> dict[str, np.ndarray]:
    """bool (H, W) regions of a sample, keys :data:`SAMPLE_REGIONS`: the table (instance id 0,
    with the world behind it), the objects (id > 0) and each object material class."""
    objects = np.asarray(mask) > 0
    classes = np.asarray(classes)
    return {"table": ~objects, "objects": objects, "diffuse": objects & (classes == DIFFUSE),
            "specular": objects & (classes == SPECULAR), "transparent": objects & (classes == TRANSPARENT)}


class RawDepthReliability:
    """Raw-depth reliability per region over many images: the labels' statistics, the
    :func:`~specdepth.metrics.reliability.missing_baseline` scores and, when a network predicts
    P(unreliable), its scores (:class:`~specdepth.metrics.reliability.PooledReliability`)."""

    def __init__(self, threshold: float = 0.5) -> None:
        self.threshold = threshold
        self.label_rows: dict[str, list[dict]] = {}
        self.baseline: dict[str, PooledReliability] = {}
        self.predicted: dict[str, PooledReliability] = {}

    def add(self, raw: np.ndarray, truth: np.ndarray, regions: dict[str, np.ndarray | None],
            prob: np.ndarray | None = None, name: str = "") -> None:
        """One image: (H, W) raw and true depth (metres, 0 = none), regions name -> bool (H, W)
        (None = every pixel), optional predicted P(unreliable) (H, W)."""
        labels = reliability_labels(raw, truth)
        base = missing_baseline(raw)
        for key, region in regions.items():
            inside = labels.counted if region is None else labels.counted & region
            self.label_rows.setdefault(key, []).append(label_stats(labels, region) | {"name": name})
            self.baseline.setdefault(key, PooledReliability(self.threshold)).add(base, labels.unreliable, inside)
            if prob is not None:
                self.predicted.setdefault(key, PooledReliability(self.threshold)).add(prob, labels.unreliable, inside)

    def result(self, per_image: bool = False) -> dict:
        regions = {}
        for key, rows in self.label_rows.items():
            labels = pool_label_stats(rows) | {"images": sum(1 for r in rows if r["count"] > 0)}
            regions[key] = {"labels": labels, "baseline_raw_missing": self.baseline[key].result()}
            if key in self.predicted:
                regions[key]["predicted"] = self.predicted[key].result()
            if per_image:
                regions[key]["images"] = rows
        return {"definition": RELIABILITY_DEFINITION, "images": len(next(iter(self.label_rows.values()), [])),
                "predicted": "scored" if self.predicted else "the network has no reliability output",
                "regions": regions}


class MapMetrics:
    """Accumulates per-image normal errors (all pixels and per region), boundary errors and raw-depth
    reliability labels; :meth:`result` summarises them."""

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
        self.region_pooled: dict[str, PooledNormalMetrics] = {}
        self.region_rows: dict[str, list[dict]] = {}
        self.reliability = RawDepthReliability()

    def add_normals(self, pred: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None, name: str = "",
                    regions: dict[str, np.ndarray] | None = None) -> dict:
        """Add one image's (H, W, 3) predicted and true normals, and the same inside each of
        ``regions`` (name -> bool (H, W), within ``mask``); returns its all-pixel metrics."""
        angles = normal_angle_errors(pred, truth, mask)
        self.pooled_normals.add(angles)
        row = normal_metrics(pred, truth, mask) | {"name": name}
        self.normal_rows.append(row)
        for key, region in (regions or {}).items():
            inside = region if mask is None else np.asarray(mask, bool) & region
            self.region_pooled.setdefault(key, PooledNormalMetrics()).add(normal_angle_errors(pred, truth, inside))
            self.region_rows.setdefault(key, []).append(normal_metrics(pred, truth, inside) | {"name": name})
        return row

    def add_raw_depth(self, raw: np.ndarray, truth: np.ndarray, regions: dict[str, np.ndarray | None],
                      prob: np.ndarray | None = None, name: str = "") -> None:
        """Add one image's raw and true depth for the reliability figures (:class:`RawDepthReliability`)."""
        self.reliability.add(raw, truth, regions, prob, name)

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
                              "units": NORMAL_UNITS}
            if per_image:
                out["normals"]["images"] = self.normal_rows
        if self.region_rows:
            out["normal_regions"] = {}
            for key, region_rows in self.region_rows.items():
                rows = [{k: v for k, v in r.items() if k != "name"} for r in region_rows]
                out["normal_regions"][key] = {"pooled": self.region_pooled[key].result(),
                                              "per_image_mean": mean_over_images(rows), "units": NORMAL_UNITS}
                if per_image:
                    out["normal_regions"][key]["images"] = region_rows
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
        if self.reliability.label_rows:
            out["raw_depth_reliability"] = self.reliability.result(per_image)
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


def _read_regions(folder: Path) -> dict[str, np.ndarray] | None:
    """:func:`sample_regions` of a sample folder; None when it has no mask.png (or neither
    material_class.png nor the scene.json to derive it from)."""
    from specdepth.scene.sample import CLASS_FILE, FILES, read_sample

    if not (folder / FILES["mask"]).is_file() or not any((folder / f).is_file() for f in (CLASS_FILE, FILES["scene"])):
        return None
    sample = read_sample(folder, ("mask", "material_class"))
    return sample_regions(sample["mask"], sample["material_class"])


def _unpack(result) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """(normals, boundary, reliability) of a predictor's result: a (normals, boundary) tuple, or
    the dict of :meth:`specdepth.nets.predict.Predictor.predict_all`."""
    if isinstance(result, dict):
        return result.get("normals"), result.get("boundary"), result.get("reliability")
    normals, boundary = result
    return normals, boundary, None


def evaluate_folders(predict: Callable[..., tuple | dict], folders: list[Path], outputs: Iterable[str],
                     progress: Callable[[int], None] | None = None, depth_input: bool = False) -> MapMetrics:
    """Run ``predict(color) -> (normals | None, boundary | None)`` (or a dict of outputs by name,
    as :meth:`~specdepth.nets.predict.Predictor.predict_all`; with ``depth_input``
    ``predict(color, raw_depth)``, raw depth in metres from raw_depth.png) on each sample folder at
    its stored size and score the outputs named in ``outputs`` ("normals", "boundary"); normals
    also per region where the sample has mask.png (:func:`sample_regions`), and the raw-depth
    reliability labels where it has raw_depth.png (:class:`RawDepthReliability`), with the
    predicted ``reliability`` scored where the network returns one."""
    from specdepth.nets.samples import read_item
    from specdepth.scene.sample import FILES, read_sample

    outputs = set(outputs) & {"normals", "boundary"}
    task = "joint" if outputs == {"normals", "boundary"} else ("normals" if "normals" in outputs else "boundaries")
    metrics = MapMetrics()
    for i, folder in enumerate(folders):
        item = read_item(folder, task, ("raw_depth",) if depth_input else ())
        regions = _read_regions(folder)
        normals, boundary, reliability = _unpack(predict(item["color"], item["raw_depth"]) if depth_input
                                                 else predict(item["color"]))
        if "normals" in outputs:
            metrics.add_normals(normals, item["normals"], name=folder.name, regions=regions)
        if "boundary" in outputs:
            metrics.add_boundary(boundary, item["boundary"], name=folder.name)
        if all((folder / FILES[p]).is_file() for p in ("raw_depth", "depth")):
            depth = read_sample(folder, ("raw_depth", "depth"))
            metrics.add_raw_depth(depth["raw_depth"], depth["depth"], {"all": None, **(regions or {})},
                                  prob=reliability, name=folder.name)
        if progress is not None:
            progress(i + 1)
    return metrics


# ---------------------------------------------------------------------------------------------
# ClearGrasp real frames


def cleargrasp_frames(root: str | Path) -> list[dict[str, Path]]:
    """The frames of a ClearGrasp folder that have normals: {"name", "color", "normals", "mask",
    "raw", "truth"} paths (mask, raw and truth depth None where the frame has none)."""
    from specdepth.io import cleargrasp

    frames = []
    for name in cleargrasp.frame_names(root, "a ClearGrasp folder with N-transparent-rgb-img.jpg and N-normals.exr"):
        path = {part: cleargrasp.frame_path(root, name, part) for part in (cleargrasp.COLOR, cleargrasp.NORMALS,
                                                                            cleargrasp.MASK, cleargrasp.RAW,
                                                                            cleargrasp.TRUTH)}
        if path[cleargrasp.NORMALS].is_file():
            frames.append({"name": name, "color": path[cleargrasp.COLOR], "normals": path[cleargrasp.NORMALS],
                           **{key: path[part] if path[part].is_file() else None
                              for key, part in (("mask", cleargrasp.MASK), ("raw", cleargrasp.RAW),
                                                ("truth", cleargrasp.TRUTH))}})
    if not frames:
        raise InputError(f"{root}: no ClearGrasp frames (N-transparent-rgb-img.jpg with N-normals.exr)")
    return frames


def evaluate_cleargrasp(predict: Callable[..., tuple | dict], root: str | Path,
                        size: tuple[int, int] | None = (424, 240), depth_input: bool = False) -> dict:
    """Normal errors on ClearGrasp's real frames: over every pixel with a true normal and inside
    the transparent objects' masks (the glass); and, where a frame has its raw and opaque (true)
    depth, the raw-depth reliability labels over all pixels and the glass
    (:class:`RawDepthReliability`). The colour is resized to ``size`` = (W, H) (None: as stored,
    1280x720), the truth, mask and depths by nearest neighbour to the same size. No boundaries:
    the real frames have no boundary truth. ``predict`` as in :func:`evaluate_folders` (with
    ``depth_input`` it gets the frame's raw depth, metres; frames without one are an InputError)."""
    from specdepth.io import read_color
    from specdepth.io.cleargrasp import read_cleargrasp_depth, read_cleargrasp_mask, read_cleargrasp_normals

    everywhere, inside = MapMetrics(), MapMetrics()

    def resized(image: np.ndarray) -> np.ndarray:
        if size is None or tuple(size) == (image.shape[1], image.shape[0]):
            return image
        return cv2.resize(image, tuple(size), interpolation=cv2.INTER_NEAREST)

    for frame in cleargrasp_frames(root):
        color = read_color(frame["color"])
        truth, valid = read_cleargrasp_normals(frame["normals"])
        mask = read_cleargrasp_mask(frame["mask"]) if frame["mask"] else None
        if size is not None and tuple(size) != (color.shape[1], color.shape[0]):
            color = cv2.resize(color, tuple(size), interpolation=cv2.INTER_AREA)
            truth = resized(truth)
            valid = resized(valid.astype(np.uint8)) > 0
            if mask is not None:
                mask = resized(mask.astype(np.uint8)) > 0
        raw = None
        if frame["raw"] is not None:
            raw = resized(read_cleargrasp_depth(frame["raw"]))
        if depth_input and raw is None:
            raise InputError(f"{frame['name']}: no raw depth in {root}; an RGB-D network needs it (use an RGB network)")
        normals, _, reliability = _unpack(predict(color, raw) if depth_input else predict(color))
        if normals is None:
            raise InputError("ClearGrasp evaluation needs a normals network (task normals or joint)")
        everywhere.add_normals(normals, truth, valid, name=frame["name"])
        if mask is not None:
            inside.add_normals(normals, truth, valid & mask, name=frame["name"])
        if frame["raw"] is not None and frame["truth"] is not None:
            depth = resized(read_cleargrasp_depth(frame["truth"]))
            everywhere.add_raw_depth(raw, depth, {"all": None} | ({"glass": mask} if mask is not None else {}),
                                     prob=reliability, name=frame["name"])
    out = {"root": str(root), "frames": len(everywhere.normal_rows),
           "size": list(size) if size is not None else "as stored",
           "convention": "ClearGrasp (x, y up, z to viewer) converted to OpenCV (x, -y, -z); (-1,-1,-1) = no normal",
           "all_pixels": everywhere.result(per_image=True)["normals"],
           "boundaries_note": "not scored: ClearGrasp's real frames have no boundary truth"}
    if inside.normal_rows:
        out["inside_mask"] = inside.result(per_image=True)["normals"]
    if everywhere.reliability.label_rows:
        out["raw_depth_reliability"] = everywhere.reliability.result(per_image=True)
    return out
