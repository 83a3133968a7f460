"""Conjugate gradients preconditioned by a geometric multigrid V-cycle, for 5-point systems.

Why this solver: the depth-completion system is a 5-point stencil on the image grid whose
2x2-aggregated Galerkin coarsening is again a 5-point stencil, so the whole hierarchy costs
about 4/3 of the fine grid. Red-black Gauss-Seidel smooths; the coarse correction is scaled up
(piecewise-constant aggregation under-corrects smooth errors by about half; 1.8 halved the CG
iterations here); one symmetric V-cycle per CG iteration; the coarsest grid (at most 160
pixels) is solved by dense Cholesky. Convergence is judged on the diagonally scaled residual
relative to the right-hand side, with a tight default (1e-8): the diagonal spans ~1e-6
(smoothness only) to 1e6 (observed pixels), and with large holes a residual that looks
converged at 1e-6 can still be far from the exact minimiser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from specdepth.depth import _kernels as k
from specdepth.depth.energy import StencilSystem

_PARALLEL_MIN_PIXELS = 20_000  # below this, starting threads costs more than it saves
_COARSEST_PIXELS = 160  # dense Cholesky at or below this size
_INNER = (slice(1, -1), slice(1, -1))


class _Level:
    """Padded (H + 2, W + 2) buffers of one grid: operator, unknown and right-hand side."""

    def __init__(self, h: int, w: int):
        self.shape = (h, w)
        self.diag = np.ones((h + 2, w + 2))
        self.inv_diag = np.ones((h + 2, w + 2))
        self.east, self.south, self.x, self.b, self.scratch = (np.zeros((h + 2, w + 2)) for _ in range(5))
        par = h * w >= _PARALLEL_MIN_PIXELS
        self._residual = k.residual_par if par else k.residual_ser
        self._residual_restrict = k.residual_restrict_par if par else k.residual_restrict_ser
        self.prolong_add = k.prolong_add_par if par else k.prolong_add_ser
        self._smooth = k.gauss_seidel_par if par else k.gauss_seidel_ser
        self.matvec_dot = lambda x, y: (k.matvec_dot_par if par else k.matvec_dot_ser)(
            self.diag, self.east, self.south, x, y)

    def residual_restrict(self, coarse_b: np.ndarray) -> None:
        self._residual_restrict(self.diag, self.east, self.south, self.x, self.b, coarse_b)

    def smooth(self, first_colour: int, sweeps: int) -> None:
        self._smooth(self.inv_diag, self.east, self.south, self.x, self.b, self.scratch, first_colour, sweeps)


@dataclass
class SolveInfo:
    """What the iterative solve did: CG iterations, final relative scaled residual, levels."""

    iterations: int
    residual: float
    converged: bool
    levels: int


class MultigridPCG:
    """Solver for one grid size; its buffers are allocated once and reused across frames.

    pre_sweeps/post_sweeps: red-black Gauss-Seidel sweeps per level; coarse_scale: factor on
    the prolonged coarse correction.
    """

    def __init__(self, pre_sweeps: int = 1, post_sweeps: int = 1, coarse_scale: float = 1.8):
        self.pre_sweeps = pre_sweeps
        self.post_sweeps = post_sweeps
        self.coarse_scale = coarse_scale
        self._levels: list[_Level] = []

    def _allocate(self, shape: tuple[int, int]) -> None:
        h, w = shape
        self._levels = [_Level(h, w)]
        while h * w > _COARSEST_PIXELS:
            h, w = (h + 1) // 2, (w + 1) // 2
            self._levels.append(_Level(h, w))
        self._p, self._z, self._ap, self._x, self._r = (np.zeros_like(self._levels[0].x) for _ in range(5))
        n = h * w
        self._coarse_factor = np.zeros((n, n))
        self._coarse_jacobi, self._coarse_rhs, self._coarse_sol = np.zeros(n), np.zeros(n), np.zeros(n)

    def _setup(self, system: StencilSystem) -> None:
        if not self._levels or self._levels[0].shape != system.shape:
            self._allocate(system.shape)
        top = self._levels[0]
        top.diag[_INNER], top.east[_INNER], top.south[_INNER] = system.diag, system.east, system.south
        for fine, coarse in zip(self._levels[:-1], self._levels[1:]):
            k.coarsen(fine.diag, fine.east, fine.south, coarse.diag, coarse.east, coarse.south)
        for lvl in self._levels:
            np.divide(1.0, lvl.diag, out=lvl.inv_diag)
        # the coarsest operator is SPD but badly scaled: factor its symmetric Jacobi scaling
        last = self._levels[-1]
        k.coarse_factor(last.diag, last.east, last.south, self._coarse_factor, self._coarse_jacobi)

    def _vcycle(self, r: np.ndarray, z: np.ndarray) -> None:
        """z = M^-1 r by one symmetric V-cycle from a zero guess (r, z padded, fine grid)."""
        levels = self._levels
        top = levels[0]
        top.b, top.x = r, z
        z[:] = 0.0
        for i in range(len(levels) - 1):
            lvl = levels[i]
            if i > 0:
                lvl.x[:] = 0.0
            lvl.smooth(0, self.pre_sweeps)
            lvl.residual_restrict(levels[i + 1].b)
        last = levels[-1]
        np.multiply(last.b[_INNER].ravel(), self._coarse_jacobi, out=self._coarse_rhs)
        k.cholesky_solve(self._coarse_factor, self._coarse_rhs, self._coarse_sol)
        last.x[_INNER] = (self._coarse_sol * self._coarse_jacobi).reshape(last.shape)
        for i in range(len(levels) - 2, -1, -1):
            levels[i].prolong_add(levels[i + 1].x, levels[i].x, self.coarse_scale)
            levels[i].smooth(1, self.post_sweeps)

    def solve(self, system: StencilSystem, x0: np.ndarray, tol: float = 1e-8,
              max_iter: int = 300) -> tuple[np.ndarray, SolveInfo]:
        """Solve ``system`` from the start ``x0`` (H, W); returns (x float64 (H, W), info)."""
        self._setup(system)
        top = self._levels[0]
        p, z, ap, x, r = self._p, self._z, self._ap, self._x, self._r
        b = np.zeros_like(x)
        b[_INNER], x[_INNER] = system.rhs, x0
        top._residual(top.diag, top.east, top.south, x, b, r)
        b_norm = np.sqrt(k.scaled_norm2(b, top.inv_diag)) or 1.0
        res = np.sqrt(k.scaled_norm2(r, top.inv_diag)) / b_norm
        it = 0
        if res > tol:
            self._vcycle(r, z)
            p[:] = z
            rz = k.dot(r, z)
        while res > tol and it < max_iter:
            alpha = rz / top.matvec_dot(p, ap)
            res = np.sqrt(k.cg_update(alpha, p, ap, x, r, top.inv_diag)) / b_norm
            it += 1
            if res <= tol:
                break
            self._vcycle(r, z)
            rz_new = k.dot(r, z)
            k.xpby(z, rz_new / rz, p)
            rz = rz_new
        return x[_INNER].copy(), SolveInfo(it, float(res), bool(res <= tol), len(self._levels))
