"""Every method of the evaluation on one frame, their metrics per region, and the aggregate.

Per frame the networks run once; their guidance (normals, boundaries) is reused by every
pipeline variant. :data:`METHODS` says what each method is: the raw depth, the classic hole
fillers (:mod:`specdepth.eval.baselines`), the global optimisation without removal ([ZF18]), the
full pipeline and its ablations, and the oracles with ground-truth guidance. Per pipeline method
the record also keeps the fraction of pixels the solver reports as *unanchored*
(:class:`specdepth.depth.complete.CompletionResult`).

Metrics (:mod:`specdepth.metrics`, DESIGN.md "Metrics") per region of :mod:`specdepth.eval.datasets`:
sparse maps (raw, cleaned) are scored on the pixels where they have depth, dense maps on every
pixel of the region (a pixel a filler left empty counts as a prediction of 0); ``coverage`` is
the fraction of the region's pixels with depth. :func:`aggregate`: each metric per frame, then
the mean over the frames where it was evaluated
(:func:`specdepth.metrics.common.mean_over_images`), as DESIGN.md says.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.depth.cleanup import CleanupConfig
from specdepth.eval import baselines
from specdepth.eval.datasets import REGIONS, SPECULAR_MAX_ROUGHNESS, EvalFrame
from specdepth.metrics.common import mean_over_images
from specdepth.metrics.depth import DEPTH_KEYS, depth_metrics
from specdepth.metrics.raw_depth import valid_fraction
from specdepth.metrics.removal import REMOVAL_KEYS, removal_counts, removal_result
from specdepth.pipeline import CorrectionConfig, Guidance, correct_depth

#: Bump when what a cached frame result means changes (methods, metrics, regions).
EVAL_VERSION = 4
#: Methods whose removal is scored as a classification (:func:`removal_stats`).
REMOVAL_METHODS = ("full", "with_normal_removal", "oracle")
REMOVAL_STEPS = ("boundary", "normal_angle", "opening", "any")


@dataclass(frozen=True)
class Method:
    key: str
    label: str
    sparse: bool  # scored on its valid pixels only (raw, cleaned)
    description: str


METHODS = (
    Method("raw", "raw depth", True, "the sensor's depth as given, on its valid pixels"),
    Method("telea", "Telea inpainting", False, "OpenCV cv2.inpaint (INPAINT_TELEA, radius 5 px) of the raw holes"),
    Method("nearest", "nearest fill", False, "each hole takes the nearest raw depth"),
    Method("joint_bilateral", "joint-bilateral fill", False, "colour-guided propagation of the raw depth into the holes"),
    Method("zhang_funkhouser", "Zhang & Funkhouser", False, "global optimisation of the raw depth, predicted guidance, no removal"),
    Method("full_cleaned", "full: cleaned only", True, "the full pipeline's depth after removal, before completion"),
    Method("full", "full pipeline", False,
           "the shipped default: removal + optimisation, predicted guidance (step (b) is off for predicted "
           "normals, CorrectionConfig.normals_step_on_predicted)"),
    Method("with_normal_removal", "full + normal removal", False,
           "full pipeline with removal step (b) on the predicted normals too (the thesis's three steps)"),
    Method("no_boundary_removal", "full − boundary removal", False, "full pipeline without removal step (a)"),
    Method("no_opening", "full − opening", False, "full pipeline without removal step (c)"),
    Method("oracle_normals", "full, true normals", False,
           "full pipeline with ground-truth normals (so with step (b)) and the predicted boundaries"),
    Method("oracle_no_removal", "oracle Z&F", False, "Zhang & Funkhouser with ground-truth normals and boundaries"),
    Method("oracle", "oracle full", False,
           "full pipeline with ground-truth normals and boundaries (all three removal steps)"),
)
METHOD_KEYS = tuple(m.key for m in METHODS)
BASELINES = ("raw", "telea", "nearest", "joint_bilateral", "zhang_funkhouser")

#: (color uint8 (H, W, 3), intrinsics, raw depth float32 (H, W) metres) -> Guidance
GuideFn = Callable[[np.ndarray, Intrinsics, np.ndarray], Guidance]


def pipeline_variants(base: CorrectionConfig) -> dict[str, tuple[CorrectionConfig, str]]:
    """method key -> (config, guidance) of every pipeline method; guidance "predicted" (the
    networks'), "true" (ground-truth normals and boundaries) or "true normals" (with the predicted
    boundaries). With predicted normals the config that runs is ``config.for_predicted_normals()``,
    as in :func:`specdepth.pipeline.correct_frame` (the shipped default turns step (b) off)."""
    cleanup = base.cleanup or CleanupConfig()
    full = replace(base, cleanup=cleanup)
    return {
        "zhang_funkhouser": (replace(base, cleanup=None), "predicted"),
        "full": (full, "predicted"),
        "with_normal_removal": (replace(full, normals_step_on_predicted=True,
                                        cleanup=replace(cleanup, remove_normal_disagreement=True)), "predicted"),
        "no_boundary_removal": (replace(full, cleanup=replace(cleanup, remove_boundaries=False)), "predicted"),
        "no_opening": (replace(full, cleanup=replace(cleanup, opening=False)), "predicted"),
        "oracle_normals": (full, "true normals"),
        "oracle_no_removal": (replace(base, cleanup=None), "true"),
        "oracle": (full, "true"),
    }


def region_metrics(depth: np.ndarray, frame: EvalFrame, sparse: bool) -> dict[str, dict[str, float]]:
    """region -> depth_metrics (+ "coverage", fraction of the region with depth, and "pixels",
    the region's size) of one depth map (H, W) metres against the frame's truth."""
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
    out = {}
    for region in REGIONS:
        mask = frame.regions[region]
        m = depth_metrics(depth, frame.truth, mask, require_prediction=sparse)
        m["coverage"] = valid_fraction(depth, mask)
        m["pixels"] = int(mask.sum())
        out[region] = m
    return out


@dataclass
class FrameEvaluation:
    """metrics: method -> region -> metric dict; timings: wall seconds ("networks", each
    baseline's key, and per pipeline method {"removal", "optimisation", "total"}, total
    including the networks for the predicted-guidance methods); maps: method -> float32
    (H, W) metres (for figures; not cached); guidance: the predicted one."""

    metrics: dict
    timings: dict
    maps: dict[str, np.ndarray]
    guidance: Guidance
    removal: dict | None = None  # method -> region -> step -> removal_counts
    unanchored: dict | None = None  # pipeline method -> region -> fraction of its pixels unanchored


class Evaluator:
    """Runs every method of :data:`METHODS` on a frame.

    ``guide`` gives the predicted guidance (normally ``GuidancePredictor(...).predict``);
    ``config`` the full pipeline's settings (the variants are derived from it);
    ``describe`` what to record about the guidance (the networks' name, hash, scale).
    """

    def __init__(self, guide: GuideFn, config: CorrectionConfig = CorrectionConfig(), describe: dict | None = None) -> None:
        self.guide = guide
        self.config = config
        self.variants = pipeline_variants(config)
        self.describe = describe or {}
        self._warm: set[tuple[int, int]] = set()

    def warm_up(self, frame: EvalFrame) -> None:
        """Run the networks and one completion at the frame's size once, untimed: the first call
        at a size pays for compilation (numba) and solver set-up that a running system pays once."""
        if frame.raw.shape in self._warm:
            return
        guidance = self.guide(frame.color, frame.intrinsics, frame.raw)
        correct_depth(frame.raw, guidance.normals, guidance.boundaries, frame.intrinsics, self.config)
        self._warm.add(frame.raw.shape)

    def fingerprint(self) -> dict:
        """Everything a cached frame result depends on; a cache with another one is recomputed."""
        return {"eval_version": EVAL_VERSION, "guidance": self.describe, "config": self.config.to_dict(),
                "methods": list(METHOD_KEYS), "regions": list(REGIONS), "specular_max_roughness": SPECULAR_MAX_ROUGHNESS,
                "baselines": {"telea_radius_px": baselines.TELEA_RADIUS_PX, "jbf_radius_px": baselines.JBF_RADIUS_PX,
                              "jbf_sigma_space_px": baselines.JBF_SIGMA_SPACE_PX,
                              "jbf_sigma_color_lab": baselines.JBF_SIGMA_COLOR,
                              "jbf_min_similarity": baselines.JBF_MIN_SIMILARITY}}

    def evaluate(self, frame: EvalFrame) -> FrameEvaluation:
        """Every method on ``frame``: maps, metrics per region, wall-time per stage."""
        self.warm_up(frame)
        maps: dict[str, np.ndarray] = {"raw": frame.raw}
        timings: dict = {}
        removal: dict = {}
        unanchored: dict = {}
        for key, fill in (("telea", lambda: baselines.telea_fill(frame.raw)),
                          ("nearest", lambda: baselines.nearest_fill(frame.raw)),
                          ("joint_bilateral", lambda: baselines.joint_bilateral_fill(frame.raw, frame.color))):
            t0 = time.perf_counter()
            maps[key] = fill()
            timings[key] = time.perf_counter() - t0
        t0 = time.perf_counter()
        guidance = self.guide(frame.color, frame.intrinsics, frame.raw)
        timings["networks"] = time.perf_counter() - t0
        sources = {"predicted": (guidance.normals, guidance.boundaries),
                   "true": (frame.true_normals, frame.true_boundaries),
                   "true normals": (frame.true_normals, guidance.boundaries)}
        for key, (config, source) in self.variants.items():
            normals, boundaries = sources[source]
            if source == "predicted":
                config = config.for_predicted_normals()
            result = correct_depth(frame.raw, normals, boundaries, frame.intrinsics, config)
            maps[key] = result.completed
            if key == "full":
                maps["full_cleaned"] = result.cleaned
            if key in REMOVAL_METHODS:
                removal[key] = removal_stats(result.cleanup.removed, frame)
            if result.completion.unanchored is not None:
                unanchored[key] = {region: float(result.completion.unanchored[frame.regions[region]].mean())
                                   if frame.regions[region].any() else None for region in ("all", "objects")}
            t = dict(result.timings)
            if source == "predicted":
                t["total"] += timings["networks"]
            timings[key] = t
        metrics = {m.key: region_metrics(maps[m.key], frame, m.sparse) for m in METHODS}
        return FrameEvaluation(metrics=metrics, timings=timings, maps=maps, guidance=guidance, removal=removal,
                               unanchored=unanchored)


def removal_stats(removed: dict[str, np.ndarray], frame: EvalFrame) -> dict:
    """region -> step -> :func:`specdepth.metrics.removal.removal_counts` of one frame's removal
    (``CleanupResult.removed``; "any" = removed by some step), for the regions "all" and "objects"."""
    steps = {step: removed[step] for step in REMOVAL_STEPS[:-1] if step in removed}
    steps["any"] = np.logical_or.reduce(list(steps.values())) if steps else np.zeros(frame.raw.shape, bool)
    return {region: {step: removal_counts(mask, frame.raw, frame.truth, frame.regions[region])
                     for step, mask in steps.items()} for region in ("all", "objects")}


def aggregate_removal(frames: Iterable[dict]) -> dict:
    """method -> region -> step -> :func:`specdepth.metrics.removal.removal_result` of the counts
    pooled over frames (per-frame ``removal`` dicts of :class:`FrameEvaluation`)."""
    total: dict = {}
    for frame in frames:
        for method, regions in (frame or {}).items():
            for region, steps in regions.items():
                for step, counts in steps.items():
                    acc = total.setdefault(method, {}).setdefault(region, {}).setdefault(step, dict.fromkeys(REMOVAL_KEYS, 0))
                    for k in REMOVAL_KEYS:
                        acc[k] += counts[k]
    return {m: {r: {s: removal_result(c) for s, c in steps.items()} for r, steps in regions.items()}
            for m, regions in total.items()}


def _nan(value) -> float:
    return math.nan if value is None else value


def aggregate(frames: Iterable[dict]) -> dict:
    """method -> region -> the mean over frames of each metric (see the module docstring):
    depth metrics over the frames where the method evaluated a pixel of the region ("images"
    of them, "count" pixels in all), coverage over the frames where the region is not empty
    ("frames" of them). ``frames``: per-frame ``metrics`` dicts of :class:`FrameEvaluation`
    (or read back from the cache, where NaN is None)."""
    frames = list(frames)
    out: dict = {}
    for method in METHOD_KEYS:
        out[method] = {}
        for region in REGIONS:
            rows = [f[method][region] for f in frames if method in f]
            depth_rows = [{k: _nan(r[k]) for k in DEPTH_KEYS} for r in rows]
            summary = mean_over_images(depth_rows) if depth_rows else {k: (0 if k == "count" else math.nan) for k in DEPTH_KEYS}
            covered = [r["coverage"] for r in rows if r["pixels"] > 0 and r["coverage"] is not None]
            summary["coverage"] = float(np.mean(covered)) if covered else math.nan
            summary["frames"] = len(covered)
            out[method][region] = summary
    return out


def mean_timings(frames: Iterable[dict]) -> dict:
    """Mean wall seconds per timing key over per-frame ``timings`` dicts (nested dicts per key)."""
    frames = list(frames)
    out: dict = {}
    for t in frames:
        for key, value in t.items():
            if isinstance(value, dict):
                for sub, v in value.items():
                    out.setdefault(key, {}).setdefault(sub, []).append(v)
            else:
                out.setdefault(key, []).append(value)
    return {k: ({s: float(np.mean(v)) for s, v in val.items()} if isinstance(val, dict) else float(np.mean(val)))
            for k, val in out.items()}
