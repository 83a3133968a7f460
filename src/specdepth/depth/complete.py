"""Depth completion by global optimisation (thesis II.4 / III.5, Zhang & Funkhouser).

Minimises the energy of :mod:`specdepth.depth.energy` (same rows and weight semantics as the
released depth2depth: lambda_D = 1000, lambda_S = 0.001, lambda_N = 1 by default, boundary
weight (1 - p)^3). Two solvers of the same normal equations:

- ``"multigrid"`` (default): flexible CG preconditioned by an aggregation multigrid V-cycle,
  warm-started from an approximate nearest-neighbour fill, with exact sub-solves for the regions
  only the smoothness term holds (see :mod:`specdepth.depth.multigrid`); fast (docs/depth/notes.md).
- ``"direct"``: the exact minimiser by sparse LU (SuperLU); the reference, seconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from specdepth.camera import Intrinsics
from specdepth.depth.energy import CompletionWeights, StencilSystem, assemble_stencil
from specdepth.depth.multigrid import MultigridPCG

METHODS = ("multigrid", "direct")


@dataclass
class CompletionResult:
    """depth: float32 (H, W) metres, every pixel filled; the rest describes the solve.

    unanchored: bool (H, W), pixels with normals in regions that no observed depth reaches
    through the normal term (bounded by boundaries and without raw depth: e.g. a shiny object
    with no depth inside its outline). The energy ties them to the rest only by the weak
    smoothness term and shrinks them towards 0 m when their normals disagree. (Such regions
    without normals are filled by smoothness alone, which is well defined, and are not counted.)
    Found by the multigrid solver (None with the direct one). ``unanchored_filled``: their depth
    was taken from the energy without boundaries given their surroundings (:func:`complete_depth`'s
    ``fill_unanchored``).
    """

    depth: np.ndarray
    method: str
    seconds: float
    iterations: int = 0
    residual: float = 0.0
    converged: bool = True
    timings: dict = field(default_factory=dict)
    unanchored: np.ndarray | None = None
    unanchored_filled: bool = False

    def report(self) -> dict:
        return {"method": self.method, "seconds": round(self.seconds, 4), "iterations": self.iterations,
                "relative_scaled_residual": self.residual, "converged": self.converged,
                "unanchored_pixels": None if self.unanchored is None else int(self.unanchored.sum()),
                "unanchored_filled": self.unanchored_filled,
                "timings": {k: round(v, 4) for k, v in self.timings.items()}}


def _has_normal_rows(normals: np.ndarray, boundary: np.ndarray | None) -> np.ndarray:
    """Pixels whose normal-term rows have a non-zero weight (normal facing the camera, not a
    certain boundary): bool (H, W)."""
    rows = normals[..., 2] < 0
    return rows if boundary is None else rows & (boundary < 1.0)


def approximate_nearest_warm_start(depth: np.ndarray) -> np.ndarray:
    """The solver's warm start: every unobserved pixel takes the depth of approximately the
    nearest observed one (a 3x3 chamfer propagation), float64 (H, W). Not the ground-truth rule
    :func:`specdepth.truth.fill_nearest` (exact Euclidean distance), which takes several times
    longer for no gain here: the solver reaches the same depth in as many iterations from either."""
    from specdepth.depth import _kernels

    out = np.empty(depth.shape)
    _kernels.nearest_fill(np.ascontiguousarray(depth, dtype=np.float64), out)
    return out


def solve_direct(system: StencilSystem) -> np.ndarray:
    """Exact minimiser of the energy (sparse LU of the normal equations), float64 (H, W)."""
    # Jacobi scaling keeps the factorisation well conditioned: the diagonal spans 1e-6..1e6
    s = 1.0 / np.sqrt(system.diag.ravel())
    a = system.to_csr()
    a = a.multiply(s[:, None]).multiply(s[None, :]).tocsc()
    y = spla.spsolve(a, system.rhs.ravel() * s, permc_spec="MMD_AT_PLUS_A")
    return (y * s).reshape(system.shape)


def solve_given_surroundings(system: StencilSystem, x: np.ndarray, region: np.ndarray) -> np.ndarray:
    """The minimiser of ``system``'s energy over the pixels of ``region`` (bool (H, W)) with every
    other pixel held at ``x`` (H, W): x_R = A_RR^-1 (b_R - A_RO x_O), float64 (n,) in the order of
    ``region``'s pixels. The boundary-free energy joins a region cut off by boundaries to its
    surroundings through its normals: that is how :func:`complete_depth` fills unanchored regions."""
    idx = np.flatnonzero(region.ravel())
    rows = system.to_csr()[idx]
    a_rr = rows[:, idx]
    flat = x.ravel().astype(np.float64)
    rhs = system.rhs.ravel()[idx] - rows @ flat + a_rr @ flat[idx]
    s = 1.0 / np.sqrt(a_rr.diagonal())  # Jacobi scaling, as in solve_direct
    scaled = a_rr.multiply(s[:, None]).multiply(s[None, :]).tocsc()
    return spla.spsolve(scaled, rhs * s, permc_spec="MMD_AT_PLUS_A") * s


_solvers: dict[tuple[int, int], MultigridPCG] = {}


def complete_depth(depth: np.ndarray, normals: np.ndarray, boundary: np.ndarray | None,
                   intrinsics: Intrinsics, weights: CompletionWeights = CompletionWeights(),
                   method: str = "multigrid", tol: float = 1e-8, max_iter: int = 300,
                   data_confidence: np.ndarray | None = None, normal_confidence: np.ndarray | None = None,
                   fill_unanchored: bool = True) -> CompletionResult:
    """Complete ``depth`` guided by ``normals`` and ``boundary``.

    depth: (H, W) metres, 0 = unknown (at least one pixel must be observed);
    normals: (H, W, 3) unit, camera frame, towards the camera (others are ignored);
    boundary: (H, W) probability of a depth boundary in [0, 1], or None;
    intrinsics: of the depth's resolution; data_confidence, normal_confidence: (H, W) factors in
    [0, 1] on each pixel's data and normal rows (:mod:`specdepth.depth.energy`), None = 1.
    ``fill_unanchored`` (multigrid): regions no observed depth reaches take the minimiser of the
    same energy without boundaries over their pixels, the rest held fixed
    (:func:`solve_given_surroundings`), which joins them to their surroundings through the normal
    term, instead of the energy's near-0 m. Returns depth for every pixel, float32 metres.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if weights.smoothness <= 0 or weights.data <= 0:
        raise ValueError("the data and smoothness weights must be positive (the system is singular otherwise)")
    anchors = depth > 0
    if data_confidence is not None:
        anchors = anchors & (np.asarray(data_confidence) > 0)
    if not np.any(anchors):
        raise ValueError("depth has no observed pixel: nothing to complete from")
    t0 = time.perf_counter()
    system = assemble_stencil(depth, normals, boundary, intrinsics, weights, data_confidence, normal_confidence)
    t1 = time.perf_counter()
    if method == "direct":
        x = solve_direct(system)
        t2 = time.perf_counter()
        return CompletionResult(x.astype(np.float32), method, t2 - t0, timings={"assemble": t1 - t0, "solve": t2 - t1})
    x0 = approximate_nearest_warm_start(np.where(anchors, depth, 0.0))
    solver = _solvers.setdefault(system.shape, MultigridPCG())
    x, info = solver.solve(system, x0, tol=tol, max_iter=max_iter)
    t2 = time.perf_counter()
    unanchored = info.island_mask & _has_normal_rows(normals, boundary)
    timings = {"assemble": t1 - t0, "solve": t2 - t1}
    filled = False
    if fill_unanchored and boundary is not None and unanchored.any():
        free = assemble_stencil(depth, normals, None, intrinsics, weights, data_confidence, normal_confidence)
        islands = info.island_mask  # with their outlines (no normal rows), which are as far off
        x[islands] = solve_given_surroundings(free, x, islands)
        filled = True
        timings["fill_unanchored"] = time.perf_counter() - t2
    return CompletionResult(x.astype(np.float32), method, time.perf_counter() - t0, iterations=info.iterations,
                            residual=info.residual, converged=info.converged, timings=timings,
                            unanchored=unanchored, unanchored_filled=filled)
