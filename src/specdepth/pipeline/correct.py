"""colour + raw depth -> normals and boundaries (networks) -> cleaned depth -> completed depth.

:func:`correct_frame` is the whole chain (thesis Fig. 32); :func:`correct_depth` the two depth
stages alone, for normals and boundaries from any other source (ground truth, another network)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.depth.cleanup import CleanupConfig, CleanupResult, remove_wrong_depth
from specdepth.depth.complete import CompletionResult, complete_depth
from specdepth.depth.energy import CompletionWeights
from specdepth.pipeline.guidance import GuidancePredictor


@dataclass(frozen=True)
class CorrectionConfig:
    """Everything that decides the result; saved in every report.

    ``normals_step_on_predicted``: whether removal step (b) (normal disagreement) also runs when
    the normals come from the shipped network rather than from the caller. Off by default: the
    thesis's 30° test assumes normals that are "almost always" within 30° of the truth; the
    network's are not, and on validation scenes the step removed more correct object depth than
    wrong (docs/pipeline/notes.md). Given normals (ground truth, a better network) keep the step
    as configured in ``cleanup``.
    """

    cleanup: CleanupConfig | None = field(default_factory=CleanupConfig)  # None: keep all raw depth
    weights: CompletionWeights = field(default_factory=CompletionWeights)
    solver: str = "multigrid"
    tolerance: float = 1e-8
    normals_step_on_predicted: bool = False

    def to_dict(self) -> dict:
        return {"cleanup": asdict(self.cleanup) if self.cleanup else None, "weights": self.weights.to_dict(),
                "solver": self.solver, "tolerance": self.tolerance,
                "normals_step_on_predicted": self.normals_step_on_predicted}

    def for_network_boundaries(self, threshold: float | None) -> "CorrectionConfig":
        """The config that runs on a network's boundary map: its own removal threshold
        (:attr:`GuidancePredictor.boundary_threshold`, chosen on validation scenes) unless this
        config sets one; Otsu's when neither does."""
        if self.cleanup is None or self.cleanup.boundary_threshold is not None or threshold is None:
            return self
        return replace(self, cleanup=replace(self.cleanup, boundary_threshold=float(threshold)))

    def for_predicted_normals(self) -> "CorrectionConfig":
        """The config that runs when the normals are the network's (step (b) off unless
        ``normals_step_on_predicted``)."""
        if self.cleanup is None or self.normals_step_on_predicted or not self.cleanup.remove_normal_disagreement:
            return self
        return replace(self, cleanup=replace(self.cleanup, remove_normal_disagreement=False))


@dataclass
class CorrectionResult:
    """completed: float32 (H, W) metres, every pixel; cleaned: float32 (H, W), the raw depth
    after removal (0 = none); timings in wall seconds per stage. ``removal_skipped``: the
    removal would have left no depth at all, so the raw depth was completed as it is."""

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


def correct_depth(depth: np.ndarray, normals: np.ndarray, boundaries: np.ndarray, intrinsics: Intrinsics,
                  config: CorrectionConfig = CorrectionConfig()) -> CorrectionResult:
    """Remove wrong depth (thesis III.4), then complete by global optimisation (III.5).

    depth: (H, W) metres, 0 = none; normals: (H, W, 3) camera frame, towards the camera;
    boundaries: (H, W) probability in [0, 1]; intrinsics: of that resolution.
    """
    t0 = time.perf_counter()
    if not np.any(depth > 0):
        raise ValueError("the raw depth has no valid pixel: nothing to complete from")
    skipped = False
    if config.cleanup is not None:
        cleanup = remove_wrong_depth(depth, normals, boundaries, intrinsics, config.cleanup)
        cleaned = cleanup.depth
        if not np.any(cleaned > 0):  # a completion from nothing would be worse than the camera's depth
            cleaned, skipped = depth.astype(np.float32), True
    else:
        cleanup, cleaned = None, depth.astype(np.float32)
    t1 = time.perf_counter()
    completion = complete_depth(cleaned, normals, boundaries, intrinsics, config.weights,
                                method=config.solver, tol=config.tolerance)
    t2 = time.perf_counter()
    return CorrectionResult(completed=completion.depth, cleaned=cleaned, cleanup=cleanup, completion=completion,
                            timings={"removal": t1 - t0, "optimisation": t2 - t1, "total": t2 - t0},
                            normals=normals, boundaries=boundaries, config=config, removal_skipped=skipped)


def correct_frame(color: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                  config: CorrectionConfig = CorrectionConfig(), predictor: GuidancePredictor | None = None,
                  normals: np.ndarray | None = None, boundaries: np.ndarray | None = None) -> CorrectionResult:
    """The whole chain: predict what is not given, remove wrong depth, complete.

    color: uint8 (H, W, 3) RGB aligned with ``depth`` (H, W) metres (0 = none); intrinsics of
    that size. ``normals`` / ``boundaries`` given as arrays override the networks' (both given:
    no network runs, ``predictor`` may be None). timings: networks, removal, optimisation, total.
    Predicted normals switch removal step (b) off unless ``config.normals_step_on_predicted``
    (see :class:`CorrectionConfig`); predicted boundaries are thresholded at the network's own
    threshold unless the config sets one; ``result.config`` is the config that ran.
    """
    t0 = time.perf_counter()
    networks = None
    if normals is None or boundaries is None:
        if predictor is None:
            raise ValueError("correct_frame needs a predictor unless both normals and boundaries are given")
        guidance = predictor.predict(color, intrinsics, depth)
        normals = guidance.normals if normals is None else normals
        boundaries = guidance.boundaries if boundaries is None else boundaries
        networks = {**predictor.describe(), "network_size": list(guidance.network_size)}
        if normals is guidance.normals:
            config = config.for_predicted_normals()
        if boundaries is guidance.boundaries:
            config = config.for_network_boundaries(predictor.boundary_threshold)
    t1 = time.perf_counter()
    result = correct_depth(depth, normals, boundaries, intrinsics, config)
    result.networks = networks
    result.config = config
    result.timings = {"networks": t1 - t0, "removal": result.timings["removal"],
                      "optimisation": result.timings["optimisation"], "total": time.perf_counter() - t0}
    return result
