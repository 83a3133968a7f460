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
from specdepth.eval import baselines
from specdepth.eval.datasets import CLASS_RULE, REGIONS, EvalFrame
from specdepth.metrics.common import mean_over_images
from specdepth.metrics.depth import DEPTH_KEYS, depth_metrics
from specdepth.metrics.raw_depth import valid_fraction
from specdepth.metrics.preservation import PRESERVATION_KEYS, preservation_maps, preserved_fraction
from specdepth.metrics.removal import REMOVAL_KEYS, removal_counts, removal_result
from specdepth.pipeline import CorrectionConfig, Guidance, correct_depth

#: Bump when what a cached frame result means changes (methods, metrics, regions).
EVAL_VERSION = 5
#: Methods whose removal is scored as a classification (:func:`removal_stats`): the thesis's
#: steps, or the learned removal's dropped pixels (data weight 0).
REMOVAL_METHODS = ("full", "thesis", "thesis_all_steps", "oracle", "oracle_thesis")
REMOVAL_STEPS = ("boundary", "normal_angle", "opening", "dropped", "any")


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
    Method("full_cleaned", "full: raw kept as data", True,
           "the raw depth the learned removal kept (data weight > 0), before completion"),
    Method("full", "full pipeline (learned removal)", False,
           "the shipped default: per-pixel confidences from the networks' heads weight the energy "
           "(reliability on the data term, transparent mask, normal confidence), unanchored regions filled"),
    Method("thesis", "thesis removal", False,
           "the thesis's yes/no removal (a) boundaries + (c) opening, step (b) off for predicted normals (the "
           "default before the learned removal)"),
    Method("thesis_all_steps", "thesis removal, 3 steps", False,
           "the thesis's three steps (a) + (b) normal disagreement + (c) on the predicted guidance"),
    Method("head_reliability", "learned, head only", False,
           "the learned removal reading the network's reliability head itself, not the wrong-depth classifier's "
           "refinement of it"),
    Method("no_reliability", "learned − reliability", False,
           "the learned removal without any reliability (head or classifier): data weights 1 but the transparent rule"),
    Method("no_transparent_rule", "learned − transparent rule", False,
           "the learned removal without dropping raw depth inside the transparent mask"),
    Method("no_confidence", "learned − normal confidence", False, "the learned removal, normal term unweighted"),
    Method("no_island_fill", "learned − island fill", False,
           "the learned removal, unanchored regions left to the energy (shrunk towards 0 m)"),
    Method("oracle_normals", "learned, true normals", False,
           "the learned removal with ground-truth normals and the predicted boundaries"),
    Method("oracle_no_removal", "oracle Z&F", False, "Zhang & Funkhouser with ground-truth normals and boundaries"),
    Method("oracle", "oracle learned", False,
           "the learned removal with ground-truth normals and boundaries (confidences still predicted)"),
    Method("oracle_thesis", "oracle thesis", False,
           "the thesis's three removal steps with ground-truth normals and boundaries"),
)
METHOD_KEYS = tuple(m.key for m in METHODS)
BASELINES = ("raw", "telea", "nearest", "joint_bilateral", "zhang_funkhouser")

#: (color uint8 (H, W, 3), intrinsics, raw depth float32 (H, W) metres) -> Guidance
GuideFn = Callable[[np.ndarray, Intrinsics, np.ndarray], Guidance]


def pipeline_variants(base: CorrectionConfig) -> dict[str, tuple[CorrectionConfig, str]]:
    """method key -> (config, guidance) of every pipeline method; guidance "predicted" (the
    networks'), "true" (ground-truth normals and boundaries) or "true normals" (with the predicted
    boundaries); "predicted, head" is the predicted guidance with the network's own reliability
    head in place of the wrong-depth classifier's map. With predicted normals the config that runs is ``config.for_predicted_normals()``,
    as in :func:`specdepth.pipeline.correct_frame` (the shipped default turns step (b) off).
    ``base`` is the full pipeline; the learned ablations switch one part of its learned removal off."""
    learned = replace(base, removal="learned")
    three_steps = replace(base, removal="thesis", normals_step_on_predicted=True,
                          cleanup=replace(base.cleanup, remove_normal_disagreement=True))
    return {
        "zhang_funkhouser": (replace(base, removal="none"), "predicted"),
        "full": (base, "predicted"),
        "thesis": (replace(base, removal="thesis"), "predicted"),
        "thesis_all_steps": (three_steps, "predicted"),
        "head_reliability": (learned, "predicted, head"),
        "no_reliability": (replace(learned, learned=replace(learned.learned, use_reliability=False)), "predicted"),
        "no_transparent_rule": (replace(learned, learned=replace(learned.learned, use_transparent=False)), "predicted"),
        "no_confidence": (replace(learned, learned=replace(learned.learned, use_confidence=False)), "predicted"),
        "no_island_fill": (replace(learned, fill_unanchored=False), "predicted"),
        "oracle_normals": (learned, "true normals"),
        "oracle_no_removal": (replace(base, removal="none"), "true"),
        "oracle": (learned, "true"),
        "oracle_thesis": (three_steps, "true"),
    }


def region_metrics(depth: np.ndarray, frame: EvalFrame, sparse: bool) -> dict[str, dict[str, float]]:
    """region -> depth_metrics (+ "coverage", fraction of the region with depth, "pixels", the
    region's size, and "raw_right", "raw_kept" of :func:`~specdepth.metrics.preservation.preservation_counts`
    against the frame's raw depth) of one depth map (H, W) metres against the frame's truth."""
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
    right, kept = preservation_maps(depth, frame.raw, frame.truth)  # once, counted per region
    out = {}
    for region in REGIONS:
        mask = frame.regions[region]
        m = depth_metrics(depth, frame.truth, mask, require_prediction=sparse)
        m["coverage"] = valid_fraction(depth, mask)
        m["pixels"] = int(mask.sum())
        m["raw_right"], m["raw_kept"] = int((right & mask).sum()), int((kept & mask).sum())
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
        correct_depth(frame.raw, guidance.normals, guidance.boundaries, frame.intrinsics, self.config, guidance.extras)
        self._warm.add(frame.raw.shape)

    def fingerprint(self) -> dict:
        """Everything a cached frame result depends on; a cache with another one is recomputed."""
        return {"eval_version": EVAL_VERSION, "guidance": self.describe, "config": self.config.to_dict(),
                "methods": list(METHOD_KEYS), "regions": list(REGIONS), "material_class_rule": CLASS_RULE,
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
        head_extras = dict(guidance.extras)  # the network's own reliability head, not the classifier's map
        if "reliability_head" in head_extras:
            head_extras["reliability"] = head_extras["reliability_head"]
        sources = {"predicted": (guidance.normals, guidance.boundaries, guidance.extras),
                   "predicted, head": (guidance.normals, guidance.boundaries, head_extras),
                   "true": (frame.true_normals, frame.true_boundaries, guidance.extras),
                   "true normals": (frame.true_normals, guidance.boundaries, guidance.extras)}
        for key, (config, source) in self.variants.items():
            normals, boundaries, extras = sources[source]
            predicted = normals is guidance.normals
            if predicted:
                config = config.for_predicted_normals()
            result = correct_depth(frame.raw, normals, boundaries, frame.intrinsics, config, extras)
            maps[key] = result.completed
            if key == "full":
                maps["full_cleaned"] = result.cleaned
            if key in REMOVAL_METHODS:
                removed = (result.cleanup.removed if result.cleanup is not None else
                           {"dropped": result.confidences.dropped} if result.confidences is not None else {})
                removal[key] = removal_stats(removed, frame)
            if result.completion.unanchored is not None:
                unanchored[key] = {region: float(result.completion.unanchored[frame.regions[region]].mean())
                                   if frame.regions[region].any() else None for region in ("all", "objects")}
            t = dict(result.timings)
            if predicted:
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
    ("frames" of them); "raw_right", "raw_kept" summed over the frames and "preserved" =
    raw_kept / raw_right of the sums (NaN when no raw pixel was right). ``frames``: per-frame
    ``metrics`` dicts of :class:`FrameEvaluation` (or read back from the cache, where NaN is None)."""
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
            pooled = {k: int(sum(r.get(k) or 0 for r in rows)) for k in PRESERVATION_KEYS}
            summary["preserved"] = preserved_fraction(pooled)
            summary.update(pooled)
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
