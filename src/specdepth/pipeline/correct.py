"""colour + raw depth -> normals, boundaries and confidences (networks) -> completed depth.

:func:`correct_frame` is the whole chain (thesis Fig. 32); :func:`correct_depth` the depth stage
alone, for normals and boundaries from any other source (ground truth, another network).

Three removals (``CorrectionConfig.removal``): ``"learned"`` (default) keeps every raw pixel and
weights its data row and its normal rows by the networks' confidences
(:mod:`specdepth.depth.confidence`); ``"thesis"`` is the thesis's yes/no removal (III.4,
:mod:`specdepth.depth.cleanup`), kept for comparison; ``"none"`` completes the raw depth as it is
(Zhang & Funkhouser)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.depth.cleanup import CleanupConfig, CleanupResult, remove_wrong_depth
from specdepth.depth.complete import CompletionResult, complete_depth
from specdepth.depth.confidence import LearnedConfidences, LearnedRemovalConfig, learned_confidences
from specdepth.depth.energy import CompletionWeights
from specdepth.pipeline.guidance import GuidancePredictor

REMOVALS = ("learned", "thesis", "none")


@dataclass(frozen=True)
class CorrectionConfig:
    """Everything that decides the result; saved in every report.

    ``removal``: one of :data:`REMOVALS` (see the module docstring); ``learned``: its settings;
    ``cleanup``: the thesis removal's. ``normals_step_on_predicted``: whether the thesis's step (b)
    (normal disagreement) also runs when the normals come from the shipped network rather than
    from the caller. Off by default: the thesis's 30° test assumes normals that are "almost
    always" within 30° of the truth; the network's are not, and on validation scenes the step
    removed more correct object depth than wrong (docs/pipeline/notes.md). ``fill_unanchored``:
    regions no observed depth reaches take the boundary-free energy's depth given their
    surroundings (:func:`specdepth.depth.complete.complete_depth`).
    """

    removal: str = "learned"
    learned: LearnedRemovalConfig = field(default_factory=LearnedRemovalConfig)
    cleanup: CleanupConfig = field(default_factory=CleanupConfig)
    weights: CompletionWeights = field(default_factory=CompletionWeights)
    solver: str = "multigrid"
    tolerance: float = 1e-8
    normals_step_on_predicted: bool = False
    fill_unanchored: bool = True

    def __post_init__(self) -> None:
        if self.removal not in REMOVALS:
            raise ValueError(f"removal must be one of {', '.join(REMOVALS)}, got {self.removal!r}")

    def to_dict(self) -> dict:
        """Every setting (both removals': ``removal`` says which one runs)."""
        return {"removal": self.removal, "learned": self.learned.to_dict(), "cleanup": asdict(self.cleanup),
                "weights": self.weights.to_dict(), "solver": self.solver, "tolerance": self.tolerance,
                "normals_step_on_predicted": self.normals_step_on_predicted, "fill_unanchored": self.fill_unanchored}

    def needed_heads(self) -> tuple[str, ...]:
        """The network heads beyond normals and boundary that this config reads."""
        return self.learned.heads() if self.removal == "learned" else ()

    def for_network_boundaries(self, threshold: float | None) -> "CorrectionConfig":
        """The config that runs on a network's boundary map: its own removal threshold
        (:attr:`GuidancePredictor.boundary_threshold`, chosen on validation scenes) unless this
        config sets one; Otsu's when neither does. (Only the thesis's removal thresholds.)"""
        if self.cleanup.boundary_threshold is not None or threshold is None:
            return self
        return replace(self, cleanup=replace(self.cleanup, boundary_threshold=float(threshold)))

    def for_predicted_normals(self) -> "CorrectionConfig":
        """The config that runs when the normals are the network's (step (b) off unless
        ``normals_step_on_predicted``)."""
        if self.normals_step_on_predicted or not self.cleanup.remove_normal_disagreement:
            return self
        return replace(self, cleanup=replace(self.cleanup, remove_normal_disagreement=False))


@dataclass
class CorrectionResult:
    """completed: float32 (H, W) metres, every pixel; cleaned: float32 (H, W), the raw depth the
    completion kept as data (0 = none: removed by the thesis's removal, or dropped by the learned
    one); timings in wall seconds per stage. ``removal_skipped``: the removal would have left no
    depth at all, so the raw depth was completed as it is. ``confidences``: the learned removal's
    per-pixel weights (None otherwise)."""

    completed: np.ndarray
    cleaned: np.ndarray
    cleanup: CleanupResult | None
    completion: CompletionResult
    timings: dict[str, float]
    normals: np.ndarray | None = None  # float32 (H, W, 3), the guidance used
    boundaries: np.ndarray | None = None  # float32 (H, W)
    networks: dict | None = None  # what predicted them (GuidancePredictor.describe), None = given
    config: CorrectionConfig | None = None  # the config that ran (correct_frame)
    removal_skipped: bool = False
    confidences: LearnedConfidences | None = None

    def removal_report(self) -> dict | None:
        """What the removal did (the report's "removal"), None for no removal."""
        if self.cleanup is not None:
            return {"kind": "thesis", "pixels_removed": self.cleanup.counts,
                    "boundary_threshold": self.cleanup.boundary_threshold, "skipped": self.removal_skipped}
        if self.confidences is not None:
            c = self.confidences
            return {"kind": "learned", "pixels_dropped": int(c.dropped.sum()),
                    "pixels_transparent": int(c.transparent.sum()),
                    "mean_data_confidence_on_kept": _mean_on(c.data, self.cleaned > 0),
                    "mean_normal_confidence": None if c.normals is None else round(float(c.normals.mean()), 4),
                    "skipped": self.removal_skipped}
        return None

    def report(self) -> dict:
        """The record ``specdepth complete`` writes to report.json about the correction (without
        what only the command line knows: inputs, files, coverage): config, networks, removal,
        solver, timings (seconds)."""
        return {"config": None if self.config is None else self.config.to_dict(),
                "networks": self.networks, "removal": self.removal_report(), "solver": self.completion.report(),
                "timings": {k: round(v, 4) for k, v in self.timings.items()}}


def _mean_on(values: np.ndarray, mask: np.ndarray) -> float | None:
    return round(float(values[mask].mean()), 4) if mask.any() else None


def correct_depth(depth: np.ndarray, normals: np.ndarray, boundaries: np.ndarray, intrinsics: Intrinsics,
                  config: CorrectionConfig = CorrectionConfig(),
                  extras: dict[str, np.ndarray] | None = None) -> CorrectionResult:
    """Remove or down-weight wrong depth, then complete by global optimisation (thesis III.5).

    depth: (H, W) metres, 0 = none; normals: (H, W, 3) camera frame, towards the camera;
    boundaries: (H, W) probability in [0, 1]; intrinsics: of that resolution; extras: the
    networks' other heads at the depth's size (``Guidance.extras``), needed by the learned removal.
    """
    t0 = time.perf_counter()
    if not np.any(depth > 0):
        raise ValueError("the raw depth has no valid pixel: nothing to complete from")
    depth = np.asarray(depth, dtype=np.float32)
    skipped = False
    cleanup = confidences = None
    cleaned, data_conf, normal_conf = depth, None, None
    if config.removal == "thesis":
        cleanup = remove_wrong_depth(depth, normals, boundaries, intrinsics, config.cleanup)
        cleaned = cleanup.depth
        if not np.any(cleaned > 0):  # a completion from nothing would be worse than the camera's depth
            cleaned, skipped = depth, True
    elif config.removal == "learned":
        confidences = learned_confidences(depth, extras or {}, config.learned)
        normal_conf = confidences.normals
        if np.any(confidences.data > 0):
            data_conf = confidences.data
            cleaned = np.where(confidences.dropped, 0.0, depth).astype(np.float32)
        else:
            skipped = True
    t1 = time.perf_counter()
    completion = complete_depth(cleaned, normals, boundaries, intrinsics, config.weights, method=config.solver,
                                tol=config.tolerance, data_confidence=data_conf, normal_confidence=normal_conf,
                                fill_unanchored=config.fill_unanchored)
    t2 = time.perf_counter()
    return CorrectionResult(completed=completion.depth, cleaned=cleaned, cleanup=cleanup, completion=completion,
                            timings={"removal": t1 - t0, "optimisation": t2 - t1, "total": t2 - t0},
                            normals=normals, boundaries=boundaries, config=config, removal_skipped=skipped,
                            confidences=confidences)


def correct_frame(color: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                  config: CorrectionConfig = CorrectionConfig(), predictor: GuidancePredictor | None = None,
                  normals: np.ndarray | None = None, boundaries: np.ndarray | None = None) -> CorrectionResult:
    """The whole chain: predict what is not given, weight or remove wrong depth, complete.

    color: uint8 (H, W, 3) RGB aligned with ``depth`` (H, W) metres (0 = none); intrinsics of
    that size. ``normals`` / ``boundaries`` given as arrays override the networks'. The networks
    run unless both are given and the removal needs none of their heads (the learned removal
    does: its confidences come from them). timings: networks (wrong_depth_classifier, a part of
    it, when the networks ran), removal, optimisation, total.
    Predicted normals switch the thesis's step (b) off unless ``config.normals_step_on_predicted``
    (see :class:`CorrectionConfig`); predicted boundaries are thresholded at the network's own
    threshold unless the config sets one. ``result.config`` is the config that ran and
    ``result.report()`` the record report.json holds.
    """
    t0 = time.perf_counter()
    networks, extras, classifier_s = None, None, None
    if normals is None or boundaries is None or config.needed_heads():
        if predictor is None:
            needs = "the learned removal's confidences" if config.needed_heads() else "normals and boundaries"
            raise ValueError(f"correct_frame needs a predictor for {needs} (or removal 'thesis' with both maps given)")
        refine = config.removal == "learned" and config.learned.use_reliability  # only it reads the classifier
        guidance = predictor.predict(color, intrinsics, depth, refine_reliability=refine)
        extras, classifier_s = guidance.extras, guidance.wrong_depth_seconds
        normals = guidance.normals if normals is None else normals
        boundaries = guidance.boundaries if boundaries is None else boundaries
        networks = {**predictor.describe(), "network_size": list(guidance.network_size)}
        if normals is guidance.normals:
            config = config.for_predicted_normals()
        if boundaries is guidance.boundaries:
            config = config.for_network_boundaries(predictor.boundary_threshold)
    t1 = time.perf_counter()
    result = correct_depth(depth, normals, boundaries, intrinsics, config, extras)
    result.networks = networks
    result.config = config
    result.timings = {"networks": t1 - t0, "removal": result.timings["removal"],
                      "optimisation": result.timings["optimisation"], "total": time.perf_counter() - t0}
    if classifier_s is not None:
        result.timings["wrong_depth_classifier"] = classifier_s  # a part of "networks"
    return result
