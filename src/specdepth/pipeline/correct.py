"""colour + raw depth + normals + boundaries -> cleaned depth -> completed depth.

Until the networks exist (issue 5) the normals and boundaries come from the caller (their own
network, ground truth, or any other source)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.depth.cleanup import CleanupConfig, CleanupResult, remove_wrong_depth
from specdepth.depth.complete import CompletionResult, complete_depth
from specdepth.depth.energy import CompletionWeights


@dataclass(frozen=True)
class CorrectionConfig:
    """Everything that decides the result; saved in every report."""

    cleanup: CleanupConfig | None = field(default_factory=CleanupConfig)  # None: keep all raw depth
    weights: CompletionWeights = field(default_factory=CompletionWeights)
    solver: str = "multigrid"
    tolerance: float = 1e-8

    def to_dict(self) -> dict:
        return {"cleanup": asdict(self.cleanup) if self.cleanup else None, "weights": self.weights.to_dict(),
                "solver": self.solver, "tolerance": self.tolerance}


@dataclass
class CorrectionResult:
    """completed: float32 (H, W) metres, every pixel; cleaned: float32 (H, W), the raw depth
    after removal (0 = none); timings in wall seconds per stage."""

    completed: np.ndarray
    cleaned: np.ndarray
    cleanup: CleanupResult | None
    completion: CompletionResult
    timings: dict[str, float]


def correct_depth(depth: np.ndarray, normals: np.ndarray, boundaries: np.ndarray, intrinsics: Intrinsics,
                  config: CorrectionConfig = CorrectionConfig()) -> CorrectionResult:
    """Remove wrong depth (thesis III.4), then complete by global optimisation (III.5).

    depth: (H, W) metres, 0 = none; normals: (H, W, 3) camera frame, towards the camera;
    boundaries: (H, W) probability in [0, 1]; intrinsics: of that resolution.
    """
    t0 = time.perf_counter()
    if config.cleanup is not None:
        cleanup = remove_wrong_depth(depth, normals, boundaries, intrinsics, config.cleanup)
        cleaned = cleanup.depth
    else:
        cleanup, cleaned = None, depth.astype(np.float32)
    if not np.any(cleaned > 0):
        raise ValueError("wrong-depth removal left no depth at all: check the boundary map (is 1 = boundary?)")
    t1 = time.perf_counter()
    completion = complete_depth(cleaned, normals, boundaries, intrinsics, config.weights,
                                method=config.solver, tol=config.tolerance)
    t2 = time.perf_counter()
    return CorrectionResult(completed=completion.depth, cleaned=cleaned, cleanup=cleanup, completion=completion,
                            timings={"removal": t1 - t0, "optimisation": t2 - t1, "total": t2 - t0})
