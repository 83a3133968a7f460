"""Compiled kernels of the multigrid solver on 5-point stencils (numba, cached on disk).

Every array of a level is padded by one ghost pixel on each side, (H + 2, W + 2), so the inner
loops need no bounds checks (those made them ~8x slower). Couplings into the ghost border are 0
and ghost values of x stay 0. ``east[v, u]`` couples (v, u) with (v, u+1), ``south[v, u]``
couples (v, u) with (v+1, u). Large grids run in parallel over rows; coarse grids use the
serial twins (starting threads costs more than the work there).

Compiling them all takes tens of seconds; ``python -m specdepth.depth._kernels`` (run by ``make``'s
install step) fills numba's cache so that a first run only loads them (:func:`warm_up`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

_OPTS = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)


def _make(parallel: bool):
    rng = nb.prange if parallel else range
    jit = nb.njit(parallel=parallel, **_OPTS)

    @jit
    def residual(diag, east, south, x, b, r):
        """r = b - A x on the interior."""
        h, w = x.shape
        for v in rng(1, h - 1):
            for u in range(1, w - 1):
                r[v, u] = b[v, u] - (diag[v, u] * x[v, u] + east[v, u] * x[v, u + 1] + east[v, u - 1] * x[v, u - 1]
                                     + south[v, u] * x[v + 1, u] + south[v - 1, u] * x[v - 1, u])

    @jit
    def matvec_dot(diag, east, south, x, y):
        """y = A x on the interior; returns x . y."""
        h, w = x.shape
        s = 0.0
        for v in rng(1, h - 1):
            for u in range(1, w - 1):
                y[v, u] = (diag[v, u] * x[v, u] + east[v, u] * x[v, u + 1] + east[v, u - 1] * x[v, u - 1]
                           + south[v, u] * x[v + 1, u] + south[v - 1, u] * x[v - 1, u])
                s += x[v, u] * y[v, u]
        return s

    @jit
    def gauss_seidel(inv_diag, east, south, x, b, first_colour, sweeps):
        """Red-black Gauss-Seidel on A x = b, in place. A sweep relaxes the colour
        ``first_colour`` ((v + u) % 2) then the other; pre-smoothing with 0 and post-smoothing
        with 1 make the V-cycle symmetric. Each row's update is computed for every pixel into
        a row buffer (a contiguous loop that vectorises; the buffer stays in L1) and written
        back for one colour only: twice the arithmetic, half the time of a stride-2 loop."""
        h, w = x.shape
        for _ in range(sweeps):
            for c in range(2):
                colour = (first_colour + c) % 2
                for v in rng(1, h - 1):
                    row = np.empty(w)
                    for u in range(1, w - 1):
                        off = (east[v, u] * x[v, u + 1] + east[v, u - 1] * x[v, u - 1]
                               + south[v, u] * x[v + 1, u] + south[v - 1, u] * x[v - 1, u])
                        row[u] = (b[v, u] - off) * inv_diag[v, u]
                    for u in range(1 + (colour + v + 1) % 2, w - 1, 2):
                        x[v, u] = row[u]

    return residual, matvec_dot, gauss_seidel


residual_par, matvec_dot_par, gauss_seidel_par = _make(True)
residual_ser, matvec_dot_ser, gauss_seidel_ser = _make(False)


@nb.njit(**_OPTS)
def coarsen(diag, east, south, cdiag, ceast, csouth):
    """Galerkin coarse operator P^T A P for piecewise-constant 2x2 aggregation.

    Couplings inside a block fold into its diagonal (twice: both directions); couplings that
    cross blocks add up. The result is again a 5-point stencil. Interior pixel (v, u) (padded
    index) belongs to coarse interior pixel ((v - 1) // 2 + 1, (u - 1) // 2 + 1)."""
    h, w = diag.shape
    cdiag[:] = 0.0
    ceast[:] = 0.0
    csouth[:] = 0.0
    ch, cw = cdiag.shape
    for v in range(ch):  # ghost pixels keep a unit diagonal; it is never used
        cdiag[v, 0] = 1.0
        cdiag[v, cw - 1] = 1.0
    for u in range(cw):
        cdiag[0, u] = 1.0
        cdiag[ch - 1, u] = 1.0
    for v in range(1, h - 1):
        cv = (v - 1) // 2 + 1
        for u in range(1, w - 1):
            cu = (u - 1) // 2 + 1
            cdiag[cv, cu] += diag[v, u]
            if u + 1 < w - 1:
                if u % 2 == 1:  # u and u+1 share a block
                    cdiag[cv, cu] += 2.0 * east[v, u]
                else:
                    ceast[cv, cu] += east[v, u]
            if v + 1 < h - 1:
                if v % 2 == 1:
                    cdiag[cv, cu] += 2.0 * south[v, u]
                else:
                    csouth[cv, cu] += south[v, u]


def _make_transfer(parallel: bool):
    rng = nb.prange if parallel else range
    jit = nb.njit(parallel=parallel, **_OPTS)

    @jit
    def residual_restrict(diag, east, south, x, b, rc):
        """rc = P^T (b - A x): fine residuals summed over each 2x2 block, without storing them.
        Each coarse row owns its (one or two) fine rows, so rows run in parallel without races."""
        h, w = x.shape
        ch, cw = rc.shape
        for cv in rng(1, ch - 1):
            for cu in range(cw):
                rc[cv, cu] = 0.0
            for v in range(2 * cv - 1, min(2 * cv + 1, h - 1)):
                for u in range(1, w - 1):
                    r = b[v, u] - (diag[v, u] * x[v, u] + east[v, u] * x[v, u + 1] + east[v, u - 1] * x[v, u - 1]
                                   + south[v, u] * x[v + 1, u] + south[v - 1, u] * x[v - 1, u])
                    rc[cv, (u + 1) >> 1] += r

    @jit
    def prolong_add(ec, x, scale):
        """x += scale * P ec: each fine pixel takes its block's coarse correction."""
        h, w = x.shape
        for v in rng(1, h - 1):
            cv = (v + 1) >> 1
            for u in range(1, w - 1):
                x[v, u] += scale * ec[cv, (u + 1) >> 1]

    return residual_restrict, prolong_add


residual_restrict_par, prolong_add_par = _make_transfer(True)
residual_restrict_ser, prolong_add_ser = _make_transfer(False)


@nb.njit(parallel=True, fastmath=True, **_OPTS)
def dot(a, b, weight=None):
    """a . b over the interior; with ``weight``, sum(a * b * weight). (numba compiles the two
    forms apart: the ``is None`` test is resolved at compile time.)"""
    h, w = a.shape
    s = 0.0
    for v in nb.prange(1, h - 1):
        for u in range(1, w - 1):
            if weight is None:
                s += a[v, u] * b[v, u]
            else:
                s += a[v, u] * b[v, u] * weight[v, u]
    return s


def scaled_norm2(r, inv_diag):
    """sum(r^2 / diag) over the interior: the residual in the diagonal scaling."""
    return dot(r, r, inv_diag)


@nb.njit(parallel=True, fastmath=True, **_OPTS)
def cg_update(alpha, p, ap, x, r, inv_diag):
    """x += alpha p; r -= alpha A p; returns sum(r^2 / diag) (the CG step, fused)."""
    h, w = x.shape
    s = 0.0
    for v in nb.prange(1, h - 1):
        for u in range(1, w - 1):
            x[v, u] += alpha * p[v, u]
            r[v, u] -= alpha * ap[v, u]
            s += r[v, u] * r[v, u] * inv_diag[v, u]
    return s


@nb.njit(parallel=True, **_OPTS)
def xpby(z, beta, p):
    """p = z + beta p."""
    h, w = p.shape
    for v in nb.prange(1, h - 1):
        for u in range(1, w - 1):
            p[v, u] = z[v, u] + beta * p[v, u]


@nb.njit(**_OPTS)
def cholesky_solve(factor, b, y):
    """Solve L L^T y = b with the lower Cholesky factor L (dense, n x n), without BLAS: BLAS
    threads spin after each call and steal the cores from the parallel kernels."""
    n = b.shape[0]
    for i in range(n):  # forward: L t = b
        s = b[i]
        for j in range(i):
            s -= factor[i, j] * y[j]
        y[i] = s / factor[i, i]
    for i in range(n - 1, -1, -1):  # backward: L^T y = t
        s = y[i]
        for j in range(i + 1, n):
            s -= factor[j, i] * y[j]
        y[i] = s / factor[i, i]


@nb.njit(**_OPTS)
def assemble(depth, normals, boundary, use_boundary, data_conf, normal_conf, fx, fy, cx, cy, lam_d, lam_s, lam_n,
             k_exp, diag, east, south, rhs):
    """Normal equations of the depth2depth energy (see ``energy``) as a 5-point stencil.

    Outputs are unpadded (H, W). An observed pixel's data row lam_d c_p (d_p - d0_p) adds
    (lam_d c_p)^2 to diag_p. For pixel p with a normal facing the camera and each in-image
    4-neighbour q, the row w_p (a_q d_q - a_p d_p) adds w_p^2 a_p^2 to diag_p, w_p^2 a_q^2 to
    diag_q and -w_p^2 a_p a_q to their coupling; a_q = ray_q . N_p, w_p includes normal_conf_p."""
    h, w = depth.shape
    s2 = 2.0 * lam_s * lam_s  # every smoothness edge is written twice
    for v in range(h):
        for u in range(w):
            d0 = depth[v, u]
            dg = 0.0
            cw = lam_d * data_conf[v, u]
            if d0 > 0.0 and cw > 0.0:
                dg = cw * cw
                rhs[v, u] = dg * d0
            else:
                rhs[v, u] = 0.0
            diag[v, u] = dg
            east[v, u] = -s2 if u + 1 < w else 0.0
            south[v, u] = -s2 if v + 1 < h else 0.0
    for v in range(h):
        for u in range(w):
            deg = (u > 0) + (u + 1 < w) + (v > 0) + (v + 1 < h)
            diag[v, u] += s2 * deg
            nx = normals[v, u, 0]
            ny = normals[v, u, 1]
            nz = normals[v, u, 2]
            if not nz < 0.0:  # depth2depth skips normals that do not face the camera
                continue
            wp = lam_n * fx * normal_conf[v, u]
            if use_boundary:
                t = max(0.0, min(1.0, 1.0 - boundary[v, u]))
                wp *= t * t * t if k_exp == 3.0 else t ** k_exp  # pow() is 50x slower than 2 multiplies
            w2 = wp * wp
            if w2 == 0.0:
                continue
            ap = ((u - cx) / fx) * nx + ((v - cy) / fy) * ny + nz
            dx = nx / fx
            dy = ny / fy
            if u + 1 < w:  # east
                aq = ap + dx
                diag[v, u] += w2 * ap * ap
                diag[v, u + 1] += w2 * aq * aq
                east[v, u] -= w2 * ap * aq
            if u > 0:  # west
                aq = ap - dx
                diag[v, u] += w2 * ap * ap
                diag[v, u - 1] += w2 * aq * aq
                east[v, u - 1] -= w2 * ap * aq
            if v + 1 < h:  # south
                aq = ap + dy
                diag[v, u] += w2 * ap * ap
                diag[v + 1, u] += w2 * aq * aq
                south[v, u] -= w2 * ap * aq
            if v > 0:  # north
                aq = ap - dy
                diag[v, u] += w2 * ap * ap
                diag[v - 1, u] += w2 * aq * aq
                south[v - 1, u] -= w2 * ap * aq


@nb.njit(**_OPTS)
def coarse_factor(diag, east, south, factor, jacobi):
    """Dense lower Cholesky factor of the Jacobi-scaled coarsest operator S A S, S = diag^-1/2.

    The coarsest grid has at most a few hundred pixels, so the O(n^3) factorisation is cheap;
    done here rather than by LAPACK so no BLAS thread pool wakes up beside the solver's."""
    h, w = diag.shape
    ih, iw = h - 2, w - 2
    n = ih * iw
    factor[:, :] = 0.0
    for v in range(ih):
        for u in range(iw):
            jacobi[v * iw + u] = 1.0 / np.sqrt(diag[v + 1, u + 1])
    for v in range(ih):
        for u in range(iw):
            i = v * iw + u
            factor[i, i] = 1.0
            if u + 1 < iw:
                a = east[v + 1, u + 1] * jacobi[i] * jacobi[i + 1]
                factor[i, i + 1] = a
                factor[i + 1, i] = a
            if v + 1 < ih:
                a = south[v + 1, u + 1] * jacobi[i] * jacobi[i + iw]
                factor[i, i + iw] = a
                factor[i + iw, i] = a
    for j in range(n):  # in-place Cholesky, lower triangle
        s = factor[j, j]
        for kk in range(j):
            s -= factor[j, kk] * factor[j, kk]
        d = np.sqrt(s)
        factor[j, j] = d
        for i in range(j + 1, n):
            s = factor[i, j]
            for kk in range(j):
                s -= factor[i, kk] * factor[j, kk]
            factor[i, j] = s / d
    for i in range(n):
        for j in range(i + 1, n):
            factor[i, j] = 0.0


@nb.njit(**_OPTS)
def nearest_fill(depth, out):
    """Approximate nearest-observed-pixel fill (two raster passes of a 3x3 chamfer propagation):
    a warm start for the solver, where exactness does not matter. depth (H, W), 0 = hole."""
    h, w = depth.shape
    big = 1e30
    dist = np.full((h, w), big)
    for v in range(h):
        for u in range(w):
            if depth[v, u] > 0.0:
                dist[v, u] = 0.0
                out[v, u] = depth[v, u]
            else:
                out[v, u] = 0.0
    for v in range(h):  # forward pass: neighbours above and to the left
        for u in range(w):
            for dv, du, c in ((-1, -1, 1.4142), (-1, 0, 1.0), (-1, 1, 1.4142), (0, -1, 1.0)):
                vv, uu = v + dv, u + du
                if 0 <= vv < h and 0 <= uu < w and dist[vv, uu] + c < dist[v, u]:
                    dist[v, u] = dist[vv, uu] + c
                    out[v, u] = out[vv, uu]
    for v in range(h - 1, -1, -1):  # backward pass: below and to the right
        for u in range(w - 1, -1, -1):
            for dv, du, c in ((1, 1, 1.4142), (1, 0, 1.0), (1, -1, 1.4142), (0, 1, 1.0)):
                vv, uu = v + dv, u + du
                if 0 <= vv < h and 0 <= uu < w and dist[vv, uu] + c < dist[v, u]:
                    dist[v, u] = dist[vv, uu] + c
                    out[v, u] = out[vv, uu]


@nb.njit(**_OPTS)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@nb.njit(**_OPTS)
def find_islands(diag, east, south, observed, theta, min_size):
    """The "islands" of a 5-point system: groups of pixels joined by strong couplings
    (a_pq^2 > theta^2 a_pp a_qq) that contain no observed pixel, of at least ``min_size``
    pixels. Their depth level is held only by weak couplings (the smoothness term): the mode
    CG finds last. Arrays are padded (H + 2, W + 2). Union-find over the unobserved pixels only
    (a group with a strong link to an observed pixel is pinned), so the cost follows the holes.

    Returns (pixels int64 (M,): flat padded indices of island pixels, label int64 (M,): their
    island 0..n-1, n)."""
    h, w = diag.shape
    t2 = theta * theta
    parent = np.arange(h * w)
    pinned = np.zeros(h * w, dtype=np.bool_)
    obs = observed.ravel()
    d = diag.ravel()
    for v in range(1, h - 1):
        for u in range(1, w - 1):
            i = v * w + u
            if obs[i]:
                continue
            for side in range(4):
                if side == 0:
                    q, a = i - 1, east[v, u - 1]
                elif side == 1:
                    q, a = i - w, south[v - 1, u]
                elif side == 2:
                    q, a = i + 1, east[v, u]
                else:
                    q, a = i + w, south[v, u]
                if not a * a > t2 * d[i] * d[q]:
                    continue
                if obs[q]:
                    r = _find(parent, i)
                    pinned[r] = True
                elif q < i:  # each hole-hole edge once
                    ra, rb = _find(parent, i), _find(parent, q)
                    if ra != rb:
                        lo, hi = min(ra, rb), max(ra, rb)
                        parent[hi] = lo
                        pinned[lo] = pinned[lo] or pinned[hi]
    size = np.zeros(h * w, dtype=np.int64)
    count = 0
    for v in range(1, h - 1):
        for u in range(1, w - 1):
            if not observed[v, u]:
                r = _find(parent, v * w + u)
                parent[v * w + u] = r
                size[r] += 1
    island_of = np.full(h * w, -1, dtype=np.int64)
    n = 0
    for v in range(1, h - 1):
        for u in range(1, w - 1):
            if observed[v, u]:
                continue
            r = parent[v * w + u]
            if not pinned[r] and size[r] >= min_size:
                if island_of[r] < 0:
                    island_of[r] = n
                    n += 1
                count += 1
    pixels = np.empty(count, dtype=np.int64)
    label = np.empty(count, dtype=np.int64)
    m = 0
    for v in range(1, h - 1):
        for u in range(1, w - 1):
            if not observed[v, u] and island_of[parent[v * w + u]] >= 0:
                pixels[m] = v * w + u
                label[m] = island_of[parent[v * w + u]]
                m += 1
    return pixels, label, n


@nb.njit(**_OPTS)
def island_system(diag, east, south, x, b, pixels):
    """The sub-system of the island pixels with the rest held fixed: A_II x_I = b_I - A_IO x_O,
    as CSR arrays (indptr, indices, data) over the M island pixels, and its right-hand side.
    Arrays are padded (H + 2, W + 2); pixels are flat padded indices."""
    h, w = x.shape
    xf = x.ravel()
    bf = b.ravel()
    where = np.full(h * w, -1, dtype=np.int64)
    for m in range(pixels.size):
        where[pixels[m]] = m
    m_count = pixels.size
    indptr = np.zeros(m_count + 1, dtype=np.int64)
    indices = np.empty(5 * m_count, dtype=np.int64)
    data = np.empty(5 * m_count)
    rhs = np.empty(m_count)
    nnz = 0
    for m in range(m_count):
        p = pixels[m]
        v, u = p // w, p % w
        indices[nnz] = m
        data[nnz] = diag[v, u]
        nnz += 1
        r = bf[p]
        for side in range(4):
            if side == 0:
                q, a = p - 1, east[v, u - 1]
            elif side == 1:
                q, a = p + 1, east[v, u]
            elif side == 2:
                q, a = p - w, south[v - 1, u]
            else:
                q, a = p + w, south[v, u]
            if a == 0.0:
                continue
            if where[q] >= 0:
                indices[nnz] = where[q]
                data[nnz] = a
                nnz += 1
            else:
                r -= a * xf[q]
        rhs[m] = r
        indptr[m + 1] = nnz
    return indptr, indices[:nnz], data[:nnz], rhs


# ---------------------------------------------------------------------------------------------
# Compiling ahead of the first frame


def _public_kernels() -> list:
    return [f for name, f in globals().items() if isinstance(f, nb.core.registry.CPUDispatcher)
            and not name.startswith("_")]


def cached() -> bool:
    """Whether numba's on-disk cache holds every kernel for this source, numba and CPU (so a
    first call loads rather than compiles). True when numba's cache cannot be inspected."""
    try:
        for kernel in _public_kernels():
            magic = kernel.targetctx.codegen().magic_tuple()
            if not any(key[1] == magic for key in kernel._cache._cache_file._load_index()):
                return False
    except (AttributeError, IndexError, TypeError):  # numba's internals differ: make no claim
        return True
    return True


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel for the argument types the solver
    passes: float64 operators and CG vectors, float32 cycle arrays, Python floats and ints."""
    f8, f4 = np.float64, np.float32
    z8 = lambda *shape: np.zeros(shape, f8)  # noqa: E731
    one8, one4 = np.ones((6, 6), f8), np.ones((6, 6), f4)
    zero4 = lambda *shape: np.zeros(shape, f4)  # noqa: E731
    normals = np.zeros((4, 4, 3), f4)
    normals[..., 2] = -1.0
    diag, east, south, rhs = z8(4, 4), z8(4, 4), z8(4, 4), z8(4, 4)
    assemble(np.ones((4, 4), f4), normals, zero4(4, 4), True, np.ones((4, 4), f4), np.ones((4, 4), f4),
             1.0, 1.0, 1.5, 1.5, 1.0, 1.0, 1.0, 3.0, diag, east, south, rhs)
    x8, r8 = z8(6, 6), z8(6, 6)
    for residual, matvec_dot, gauss_seidel, residual_restrict, prolong_add in (
            (residual_par, matvec_dot_par, gauss_seidel_par, residual_restrict_par, prolong_add_par),
            (residual_ser, matvec_dot_ser, gauss_seidel_ser, residual_restrict_ser, prolong_add_ser)):
        residual(one8, z8(6, 6), z8(6, 6), x8, one8, r8)
        matvec_dot(one8, z8(6, 6), z8(6, 6), one8, z8(6, 6))
        gauss_seidel(one4, zero4(6, 6), zero4(6, 6), zero4(6, 6), one4, 0, 1)
        residual_restrict(one4, zero4(6, 6), zero4(6, 6), zero4(6, 6), one4, zero4(4, 4))
        prolong_add(zero4(4, 4), zero4(6, 6), 1.0)
    cdiag = z8(4, 4)
    coarsen(one8, z8(6, 6), z8(6, 6), cdiag, z8(4, 4), z8(4, 4))
    factor, jacobi = z8(4, 4), z8(4)
    coarse_factor(cdiag, z8(4, 4), z8(4, 4), factor, jacobi)
    cholesky_solve(factor, np.ones(4), z8(4))
    dot(one8, one8)
    scaled_norm2(one8, one8)
    cg_update(1.0, z8(6, 6), z8(6, 6), x8, r8, one8)
    xpby(z8(6, 6), 1.0, z8(6, 6))
    observed = np.zeros((6, 6), np.bool_)
    observed[1, 1] = True
    pixels, _, _ = find_islands(one8, -0.5 * one8, -0.5 * one8, observed, 1e-4, 1)
    island_system(one8, -0.5 * one8, -0.5 * one8, x8, one8, pixels)
    nearest_fill(one8, z8(6, 6))


if __name__ == "__main__":  # python -m specdepth.depth._kernels: fill the cache at install time
    import time

    from specdepth.depth import _kernels as installed  # the importable module, not this __main__ copy

    start = time.perf_counter()
    installed.warm_up()
    print(f"specdepth: the depth solver's kernels are compiled and cached ({time.perf_counter() - start:.1f} s)")
