"""Flexible CG preconditioned by an aggregation multigrid V-cycle, for 5-point systems.

Why this solver: the depth-completion system is a 5-point stencil on the image grid whose
2x2-aggregated Galerkin coarsening is again a 5-point stencil, so the whole hierarchy costs
about 4/3 of the fine grid. Red-black Gauss-Seidel smooths; the coarse correction is scaled up
(piecewise-constant aggregation under-corrects smooth errors by about half); the coarsest grid
(at most 160 pixels) is solved by dense Cholesky. The cycle runs in float32 (it is memory-bound
and need not be exact) while CG stays in float64, hence flexible CG.

Convergence is judged on the diagonally scaled residual relative to the right-hand side, with
a tight default (1e-8): the diagonal spans ~1e-6 (smoothness only) to 1e6 (observed pixels).
"Islands" -- regions joined to the observed depth only by the weak smoothness term, such as an
object cut off by its boundary inside a hole -- have modes that CG finds last and the residual
barely shows: they are found by a union-find on the strong couplings and each is solved exactly
with the rest held fixed, then CG re-converges. The alternatives tried: docs/depth/notes.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from specdepth.depth import _kernels as k
from specdepth.depth.energy import StencilSystem

_PARALLEL_MIN_PIXELS = 20_000  # below this, starting threads costs more than it saves
_COARSEST_PIXELS = 160  # dense Cholesky at or below this size
_V_OVERCORRECTION = 1.8  # plain aggregation under-corrects smooth errors by about half
_INNER = (slice(1, -1), slice(1, -1))
_CYCLE_DTYPE = np.float32
_ISLAND_THETA = 1e-4  # couplings weaker than this (relative) do not join pixels into one region
_ISLAND_MIN_PIXELS = 1  # even a few pixels can sit centimetres off with a residual of 1e-11
_ISLAND_EARLY_TOL = 1e-5  # residual at which the islands' surroundings are close enough to solve them
_ISLAND_ROUNDS = 3  # island solve + CG rounds; the second normally finds nothing left to do


class _Level:
    """Padded (H + 2, W + 2) buffers of one grid: the operator in float64 (for the Galerkin
    sums, where float32 would drop the small smoothness couplings beside 1e6 data weights),
    its float32 copy for the cycle, right-hand side and correction."""

    def __init__(self, h: int, w: int):
        self.shape = (h, w)
        self.diag64 = np.ones((h + 2, w + 2))
        self.east64, self.south64 = np.zeros((h + 2, w + 2)), np.zeros((h + 2, w + 2))
        z = lambda: np.zeros((h + 2, w + 2), dtype=_CYCLE_DTYPE)  # noqa: E731
        self.diag, self.inv_diag, self.east, self.south, self.x, self.b = z(), z(), z(), z(), z(), z()
        par = h * w >= _PARALLEL_MIN_PIXELS
        self.par = par
        self._residual_restrict = k.residual_restrict_par if par else k.residual_restrict_ser
        self.prolong_add = k.prolong_add_par if par else k.prolong_add_ser
        self._smooth = k.gauss_seidel_par if par else k.gauss_seidel_ser
        self.matvec_dot = lambda x, y: (k.matvec_dot_par if par else k.matvec_dot_ser)(
            self.diag64, self.east64, self.south64, x, y)

    def smooth(self, b: np.ndarray, x: np.ndarray, first_colour: int, sweeps: int) -> None:
        self._smooth(self.inv_diag, self.east, self.south, x, b, first_colour, sweeps)

    def residual_restrict(self, b: np.ndarray, x: np.ndarray, coarse_b: np.ndarray) -> None:
        self._residual_restrict(self.diag, self.east, self.south, x, b, coarse_b)


@dataclass
class SolveInfo:
    """What the iterative solve did: CG iterations, final relative scaled residual, levels,
    number of islands and their pixels (bool (H, W))."""

    iterations: int
    residual: float
    converged: bool
    levels: int
    islands: int = 0
    island_mask: np.ndarray | None = None


class MultigridPCG:
    """Solver for one grid size; its buffers are allocated once and reused across frames.

    pre_sweeps/post_sweeps: red-black Gauss-Seidel sweeps per level; coarse_scale: factor on
    the prolonged coarse correction (an exact coarsest solve is added as it is).
    """

    def __init__(self, pre_sweeps: int = 1, post_sweeps: int = 1, coarse_scale: float = _V_OVERCORRECTION):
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
        # the CG vectors stay float64 whatever the cycle's precision
        self._p, self._z, self._ap, self._x, self._r = (np.zeros(self._levels[0].x.shape) for _ in range(5))
        n = h * w
        self._coarse_factor = np.zeros((n, n))
        self._coarse_jacobi, self._coarse_rhs, self._coarse_sol = np.zeros(n), np.zeros(n), np.zeros(n)

    def _setup(self, system: StencilSystem) -> None:
        if not self._levels or self._levels[0].shape != system.shape:
            self._allocate(system.shape)
        top = self._levels[0]
        top.diag64[_INNER], top.east64[_INNER], top.south64[_INNER] = system.diag, system.east, system.south
        for fine, coarse in zip(self._levels[:-1], self._levels[1:]):
            k.coarsen(fine.diag64, fine.east64, fine.south64, coarse.diag64, coarse.east64, coarse.south64)
        for lvl in self._levels:
            lvl.diag[:], lvl.east[:], lvl.south[:] = lvl.diag64, lvl.east64, lvl.south64
            np.divide(1.0, lvl.diag64, out=lvl.inv_diag, casting="same_kind")
        self._inv_diag64 = 1.0 / top.diag64
        # the coarsest operator is SPD but badly scaled: factor its symmetric Jacobi scaling
        last = self._levels[-1]
        k.coarse_factor(last.diag64, last.east64, last.south64, self._coarse_factor, self._coarse_jacobi)

    def _coarsest_solve(self, b: np.ndarray, x: np.ndarray) -> None:
        last = self._levels[-1]
        np.multiply(b[_INNER].ravel(), self._coarse_jacobi, out=self._coarse_rhs)
        k.cholesky_solve(self._coarse_factor, self._coarse_rhs, self._coarse_sol)
        x[_INNER] = (self._coarse_sol * self._coarse_jacobi).reshape(last.shape)

    def _cycle(self, i: int, b: np.ndarray, x: np.ndarray) -> None:
        """x ~ A_i^-1 b on level i (x overwritten): smooth, coarse correction, smooth. The
        pre-smoother relaxes red then black, the post-smoother black then red: symmetric."""
        levels = self._levels
        if i == len(levels) - 1:
            self._coarsest_solve(b, x)
            return
        lvl, coarse = levels[i], levels[i + 1]
        x[:] = 0.0
        lvl.smooth(b, x, 0, self.pre_sweeps)
        lvl.residual_restrict(b, x, coarse.b)
        self._cycle(i + 1, coarse.b, coarse.x)
        lvl.prolong_add(coarse.x, x, 1.0 if i + 1 == len(levels) - 1 else self.coarse_scale)
        lvl.smooth(b, x, 1, self.post_sweeps)

    def solve(self, system: StencilSystem, x0: np.ndarray, tol: float = 1e-8,
              max_iter: int = 300) -> tuple[np.ndarray, SolveInfo]:
        """Solve ``system`` from the start ``x0`` (H, W); returns (x float64 (H, W), info)."""
        self._setup(system)
        top = self._levels[0]
        x, r = self._x, self._r
        b = np.zeros_like(x)
        b[_INNER], x[_INNER] = system.rhs, x0
        b_norm = np.sqrt(k.scaled_norm2(b, self._inv_diag64)) or 1.0
        pixels, _, n_islands = k.find_islands(top.diag64, top.east64, top.south64, b > 0, _ISLAND_THETA,
                                              _ISLAND_MIN_PIXELS)
        # CG's residual cannot vouch for the islands' depth (their modes are nearly invisible in
        # it): once the rest is roughly right, solve them exactly given the rest (which they
        # barely move), converge, and check once more.
        it, res = self._fcg(x, b, r, b_norm, max(tol, _ISLAND_EARLY_TOL) if n_islands else tol, max_iter)
        factor = None
        for _ in range(_ISLAND_ROUNDS if n_islands else 0):
            factor = self._solve_islands(pixels, x, b, factor)
            more, res = self._fcg(x, b, r, b_norm, tol, max_iter - it)
            it += more
            if more == 0:
                break
        mask = np.zeros(x.size, dtype=bool)
        mask[pixels] = True
        return x[_INNER].copy(), SolveInfo(it, float(res), bool(res <= tol), len(self._levels), n_islands,
                                           mask.reshape(x.shape)[_INNER])

    def _solve_islands(self, pixels: np.ndarray, x: np.ndarray, b: np.ndarray, factor=None):
        """x_I = A_II^-1 (b_I - A_IO x_O) over all island pixels, by sparse LU (islands are small
        next to the image; Jacobi scaling for the 1e-6..1e6 diagonal). A_II is the same every
        round: pass back the returned factor."""
        top = self._levels[0]
        indptr, indices, data, rhs = k.island_system(top.diag64, top.east64, top.south64, x, b, pixels)
        if factor is None:
            a = sp.csr_matrix((data, indices, indptr), shape=(pixels.size, pixels.size))
            s = 1.0 / np.sqrt(a.diagonal())
            a = (sp.diags(s) @ a @ sp.diags(s)).tocsc()
            # SPD: a symmetric ordering without pivoting
            factor = (spla.splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                options={"SymmetricMode": True}), s)
        lu, s = factor
        x.ravel()[pixels] = s * lu.solve(s * rhs)
        return factor

    def _precondition(self, r: np.ndarray, z: np.ndarray) -> None:
        """z ~ A^-1 r: one cycle in the cycle's precision (r and z are float64)."""
        top = self._levels[0]
        top.b[:] = r
        self._cycle(0, top.b, top.x)
        z[:] = top.x

    def _fcg(self, x: np.ndarray, b: np.ndarray, r: np.ndarray, b_norm: float, tol: float,
             max_iter: int) -> tuple[int, float]:
        """Flexible CG (one-vector orthogonalisation) on padded x, in place, until the relative
        scaled residual <= tol. Returns (iterations, residual)."""
        top = self._levels[0]
        p, z, ap = self._p, self._z, self._ap
        (k.residual_par if top.par else k.residual_ser)(top.diag64, top.east64, top.south64, x, b, r)
        res = np.sqrt(k.scaled_norm2(r, self._inv_diag64)) / b_norm
        it = 0
        p_ap = 0.0
        while res > tol and it < max_iter:
            self._precondition(r, z)
            if it == 0:
                p[:] = z
            else:
                z_ap = k.dot(z, ap)
                k.xpby(z, -z_ap / p_ap, p)
            p_ap = top.matvec_dot(p, ap)
            p_r = k.dot(p, r)
            res = np.sqrt(k.cg_update(p_r / p_ap, p, ap, x, r, self._inv_diag64)) / b_norm
            it += 1
        return it, res
