"""Depth-completion problems made from the analytic tabletop scenes: observed depth, exact
normals and boundaries, and the truth the solver should recover (tests and benchmarks)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.scene.analytic.tabletop import AnalyticScene, make_tabletop_scene


@dataclass
class SolverCase:
    """Input and truth for a depth-completion test; unpacks as
    ``depth_observed, normals, boundary, truth, intrinsics = case``."""

    depth_observed: np.ndarray  # float32 (H, W) metres, 0 = unknown
    normals: np.ndarray  # float32 (H, W, 3) true camera-frame normals
    boundary: np.ndarray  # float32 (H, W) true boundaries
    truth: np.ndarray  # float32 (H, W) metres
    intrinsics: Intrinsics
    observed: np.ndarray  # bool (H, W) depth_observed > 0
    kind: str = "holes"
    scene: AnalyticScene | None = None

    def __iter__(self):
        return iter((self.depth_observed, self.normals, self.boundary, self.truth, self.intrinsics))


SOLVER_KINDS = ("holes", "large_hole", "sparse")


def make_solver_case(kind: str = "holes", width: int = 424, height: int = 240, seed: int = 0, noisy: bool = False) -> SolverCase:
    """A tabletop scene turned into a completion problem with exact normals and boundaries.

    kind: 'holes' (the simulated raw depth's holes, and where it shows a mirrored image),
    'large_hole' (a rectangle of 40 % of the image over the objects and table is unknown) or
    'sparse' (5 % of the pixels, at random, are known). Observed pixels carry the true depth, or
    with ``noisy=True`` the simulated raw depth (noise, 1 mm steps), less every pixel where raw
    is wrong (:data:`specdepth.truth.WRONG_DEPTH_M`).
    """
    if kind not in SOLVER_KINDS:
        raise ValueError(f"kind must be one of {SOLVER_KINDS}, got {kind!r}")
    scene = make_tabletop_scene(width, height, seed)
    h, w = scene.depth.shape
    source = scene.raw_depth if noisy else scene.depth
    rng = np.random.default_rng([seed, SOLVER_KINDS.index(kind)])
    if kind == "holes":
        observed = (scene.raw_depth > 0) & ~scene.reflection_mask
    elif kind == "large_hole":
        rh, rw = int(round(h * math.sqrt(0.4))), int(round(w * math.sqrt(0.4)))
        ys, xs = np.nonzero(scene.object_mask > 0)
        cy, cx = (ys.mean(), xs.mean()) if ys.size else (h / 2, w / 2)
        r0 = int(np.clip(round(cy - rh / 2), 0, h - rh))
        c0 = int(np.clip(round(cx - rw / 2), 0, w - rw))
        observed = np.ones((h, w), dtype=bool)
        observed[r0 : r0 + rh, c0 : c0 + rw] = False
    else:
        observed = np.zeros(h * w, dtype=bool)
        observed[rng.choice(h * w, size=int(round(0.05 * h * w)), replace=False)] = True
        observed = observed.reshape(h, w)
    observed &= source > 0
    if noisy:
        observed &= ~scene.wrong_mask
    depth_observed = np.where(observed, source, 0).astype(np.float32)
    return SolverCase(depth_observed, scene.normals, scene.boundary, scene.depth, scene.intrinsics, observed, kind, scene)
