"""Poisson equations on the pixels of a 2D mask: the bas relief's reintegration.

:func:`poisson_matrix` is the graph Laplacian of the mask's pixels (4-neighbours),
:func:`divergence_rhs` the right-hand side of a gradient field on grid edges, and
:func:`poisson_solve` solves ``lap h = div g`` on the mask: multigrid-preconditioned
conjugate gradients (the default), a DCT for a full rectangle, or a sparse
direct solve for checks.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, SolverError

__all__ = ["poisson_matrix", "divergence_rhs", "poisson_solve"]


def _grid_edges(mask: np.ndarray):
    """Index map of mask pixels and the inside-mask edge lists."""
    idx = np.full(mask.shape, -1, dtype=np.int64)
    n = int(np.count_nonzero(mask))
    idx[mask] = np.arange(n)
    a = np.concatenate([idx[:, :-1][mask[:, :-1] & mask[:, 1:]],
                        idx[:-1, :][mask[:-1, :] & mask[1:, :]]])
    b = np.concatenate([idx[:, 1:][mask[:, :-1] & mask[:, 1:]],
                        idx[1:, :][mask[:-1, :] & mask[1:, :]]])
    return idx, n, a, b


def poisson_matrix(mask: np.ndarray) -> sp.csr_matrix:
    """The 5-point Laplacian on the mask pixels, background held at 0.

    Row p: ``deg(p) h_p - sum_{q in mask} h_q``, where ``deg(p)`` counts the
    pixel's neighbours inside the image (background ones included, as known
    zeros; the image border is a free, Neumann boundary).  Unknowns are the
    mask pixels in row-major order.  Symmetric positive definite when the
    mask has a background neighbour in each 4-connected component.
    """
    mask = np.asarray(mask, dtype=bool)
    H, W = mask.shape
    n = int(np.count_nonzero(mask))
    # int32 indices while they fit: half the memory traffic of the build and of
    # every product with the matrix.
    it = np.int32 if 5 * n < 2**31 - 1 else np.int64
    idx = np.full((H + 2, W + 2), -1, dtype=it)
    idx[1:-1, 1:-1][mask] = np.arange(n, dtype=it)
    deg = np.full((H, W), 4.0)
    deg[0, :] -= 1
    deg[-1, :] -= 1
    deg[:, 0] -= 1
    deg[:, -1] -= 1
    # Built directly in CSR: the five stencil slots in increasing column order
    # (up, left, centre, right, down), so no COO sort is needed.
    cols = np.empty((n, 5), dtype=it)
    cols[:, 0] = idx[:-2, 1:-1][mask]
    cols[:, 1] = idx[1:-1, :-2][mask]
    cols[:, 2] = np.arange(n, dtype=it)
    cols[:, 3] = idx[1:-1, 2:][mask]
    cols[:, 4] = idx[2:, 1:-1][mask]
    keep = cols >= 0
    counts = keep.view(np.int8).sum(axis=1, dtype=it)
    indptr = np.zeros(n + 1, dtype=it)
    np.cumsum(counts, out=indptr[1:])
    indices = cols[keep]
    del cols
    # Off-diagonals are -1; the diagonal sits after the kept up/left slots.
    data = np.full(indices.size, -1.0)
    data[indptr[:-1] + keep[:, 0] + keep[:, 1]] = deg[mask]
    return sp.csr_matrix((data, indices, indptr), shape=(n, n))


def divergence_rhs(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Right-hand side ``b = -div g`` of the normal equations, per pixel.

    From minimising ``sum (h[j+1] - h[j] - gx[j])^2`` (and likewise in y):
    ``b[j] = gx[j-1] - gx[j] + gy[i-1] - gy[i]``.
    """
    H, W = gy.shape[0] + 1, gx.shape[1] + 1
    b = np.zeros((H, W))
    b[:, 1:] += gx
    b[:, :-1] -= gx
    b[1:, :] += gy
    b[:-1, :] -= gy
    return b


def _parents_1d(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation from the points 0, 2, 4, ... to all n points of a line.

    Returns, per fine point, two coarse parents and their weights (the second
    weight is 0 where the point coincides with a coarse one, and a trailing
    odd point copies the last coarse value).
    """
    nc = (n + 1) // 2
    i = np.arange(n)
    p0 = i // 2
    odd = (i % 2 == 1) & (p0 + 1 < nc)
    p1 = np.where(odd, p0 + 1, p0)
    w0 = np.where(odd, 0.5, 1.0)
    w1 = np.where(odd, 0.5, 0.0)
    return p0, p1, w0, w1


def _interpolation(act: np.ndarray, coarse_act: np.ndarray) -> sp.csr_matrix:
    """Bilinear interpolation from the active coarse points to the active fine points.

    Built directly in CSR (rows: fine active points in row-major order; each
    row's up to four parents come in increasing column order), which is
    several times faster than a Kronecker product followed by row and column
    selection on 4 M points.
    """
    H, W = act.shape
    r0, r1, rw0, rw1 = _parents_1d(H)
    c0, c1, cw0, cw1 = _parents_1d(W)
    n = int(np.count_nonzero(act))
    nc = int(np.count_nonzero(coarse_act))
    it = np.int32 if 4 * n < 2**31 - 1 else np.int64
    cidx = np.full(coarse_act.shape, -1, dtype=it)
    cidx[coarse_act] = np.arange(nc, dtype=it)
    cols = np.empty((n, 4), dtype=it)
    # Weights are 1, 1/2, 1/4: exact in float32, the precision of the V-cycle.
    vals = np.empty((n, 4), dtype=np.float32)
    # Row and column takes on the whole grid, then one boolean selection per
    # parent slot: much cheaper than 2D fancy indexing per active point.
    for k, (pr, pc, wr, wc) in enumerate(((r0, c0, rw0, cw0), (r0, c1, rw0, cw1),
                                          (r1, c0, rw1, cw0), (r1, c1, rw1, cw1))):
        cols[:, k] = cidx.take(pr, axis=0).take(pc, axis=1)[act]
        vals[:, k] = np.multiply.outer(wr.astype(np.float32), wc.astype(np.float32))[act]
    keep = (cols >= 0) & (vals > 0)
    indptr = np.zeros(n + 1, dtype=it)
    np.cumsum(keep.view(np.int8).sum(axis=1, dtype=it), out=indptr[1:])
    return sp.csr_matrix((vals[keep], cols[keep], indptr), shape=(n, nc))


def _matvec(A: sp.csr_matrix, x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = A @ x`` into a preallocated buffer.

    Fresh 10-30 MB arrays are slow to touch here (DESIGN.md section 11), and a
    V-cycle makes a dozen per level; scipy's kernel accumulates into ``out``.
    """
    out.fill(0)
    try:
        from scipy.sparse import _sparsetools

        _sparsetools.csr_matvec(A.shape[0], A.shape[1], A.indptr, A.indices, A.data, x, out)
    except (ImportError, AttributeError, TypeError, ValueError):  # private API moved
        out[...] = A @ x
    return out


class _Level:
    __slots__ = ("A", "wd", "P", "R", "x", "r", "t", "b")


class _Multigrid:
    """Galerkin geometric multigrid on a masked grid, used as a CG preconditioner.

    Caches the hierarchy: per level the operator, its damped inverse diagonal,
    the interpolation to the finer level and work buffers; the coarsest level
    is factorised.  The V-cycle runs in float32 (a preconditioner needs no
    more, and it halves the memory traffic that bounds it).  A coarse point is
    kept when its own fine point (the one it is injected into) is active,
    which keeps every interpolation of full column rank and every coarse
    operator positive definite.
    """

    def __init__(self, A: sp.csr_matrix, mask: np.ndarray, *, coarse_size: int = 3000,
                 max_levels: int = 14):
        self.levels: list[_Level] = []
        act = mask
        k = 0
        dt = np.float32
        A = A.astype(dt)
        while True:
            lev = _Level()
            n = A.shape[0]
            dinv = 1.0 / A.diagonal()
            # The fine 5-point operator has rho(D^-1 A) < 2 (Gershgorin, sharp);
            # coarse Galerkin operators get a power-iteration estimate.
            rho = 2.0 if k == 0 else _jacobi_radius(A, dinv)
            lev.wd = (4.0 / (3.0 * rho) * dinv).astype(dt)
            lev.A = A
            lev.P = lev.R = None
            lev.x, lev.r, lev.t, lev.b = (np.zeros(n, dt) for _ in range(4))
            self.levels.append(lev)
            if n <= coarse_size or len(self.levels) >= max_levels or min(act.shape) < 3:
                break
            coarse_act = act[::2, ::2]
            # The whole hierarchy is built in float32, the precision of the cycle.
            P = _interpolation(act, coarse_act)
            lev.P = P
            lev.R = P.T.tocsr()
            A = (lev.R @ (A @ P)).tocsr()
            act = coarse_act
            k += 1
        from scipy.linalg import cho_factor

        self._coarse = cho_factor(self.levels[-1].A.toarray().astype(np.float64), lower=True,
                                  check_finite=False)

    def _cycle(self, k: int) -> np.ndarray:
        """One V-cycle on level k for the right-hand side in ``levels[k].b``."""
        from scipy.linalg import cho_solve

        lev = self.levels[k]
        if k == len(self.levels) - 1:
            lev.x[...] = cho_solve(self._coarse, lev.b.astype(np.float64), check_finite=False)
            return lev.x
        A, wd, x, r, t, b = lev.A, lev.wd, lev.x, lev.r, lev.t, lev.b
        # Two damped-Jacobi sweeps before and after: the cycle is symmetric, as CG needs.
        np.multiply(wd, b, out=x)
        # pre-smoothing, second sweep
        np.subtract(b, _matvec(A, x, t), out=r)
        r *= wd
        x += r
        # coarse-grid correction
        np.subtract(b, _matvec(A, x, t), out=r)
        _matvec(lev.R, r, self.levels[k + 1].b)
        x += _matvec(lev.P, self._cycle(k + 1), t)
        # post-smoothing
        for _ in range(2):
            np.subtract(b, _matvec(A, x, t), out=r)
            r *= wd
            x += r
        return x

    def __call__(self, b: np.ndarray) -> np.ndarray:
        self.levels[0].b[...] = b
        return self._cycle(0).astype(np.float64)


def _jacobi_radius(A: sp.csr_matrix, dinv: np.ndarray, iters: int = 12) -> float:
    """Spectral radius of ``D^-1 A`` by power iteration (seeded), with a safety margin."""
    rng = np.random.default_rng(0)
    x = rng.random(A.shape[0])
    lam = 1.0
    for _ in range(iters):
        y = dinv * (A @ x)
        lam = float(np.linalg.norm(y) / max(np.linalg.norm(x), 1e-300))
        x = y / max(np.linalg.norm(y), 1e-300)
    return 1.05 * lam


def _dct_neumann_solve(b: np.ndarray) -> np.ndarray:
    """Solve the image-wide Neumann Poisson problem ``L h = b`` (mean of h = 0).

    The DCT-II diagonalises the path-graph Laplacian, so the 2D grid Laplacian
    with free borders is diagonal in the 2D DCT basis.
    """
    from scipy.fft import dctn, idctn

    H, W = b.shape
    lam = (2 - 2 * np.cos(np.pi * np.arange(H) / H))[:, None] + \
          (2 - 2 * np.cos(np.pi * np.arange(W) / W))[None, :]
    c = dctn(b, type=2, norm="ortho")
    lam[0, 0] = 1.0
    c /= lam
    c[0, 0] = 0.0  # the constant is free; choose mean 0
    return idctn(c, type=2, norm="ortho")


def poisson_solve(mask: np.ndarray, b: np.ndarray, *, method: str = "auto",
                  tol: float = 1e-10, maxiter: int = 500) -> tuple[np.ndarray, dict]:
    """Solve the masked Poisson problem ``A h = b`` (:func:`poisson_matrix`).

    Parameters
    ----------
    mask : (H, W) bool array
    b : (H, W) float array
        Right-hand side per pixel (only mask pixels are used).
    method : {"auto", "multigrid", "direct"}
        ``"multigrid"``/``"auto"``: multigrid-preconditioned CG to relative
        residual ``tol``; ``"direct"``: CHOLMOD if available, else SuperLU in
        symmetric mode.  A mask that covers the whole image (pure Neumann
        problem, h defined up to a constant) is solved by DCT with mean 0.
    tol : float
    maxiter : int

    Returns
    -------
    h : (H, W) float array
        Solution on the mask, 0 on the background.
    info : dict
        ``solver``, ``iterations``, ``residual`` (relative), ``time_s``.

    Raises
    ------
    SolverError
        When CG does not reach ``tol`` (``partial`` holds the last iterate).
    """
    from threadpoolctl import threadpool_limits

    # The work is memory-bound sparse kernels and a small dense factorisation:
    # BLAS threads only fight here (the coarsest 1023 x 1023 Cholesky took 3.1 s
    # with default threads while other jobs shared the 2 cores).
    with threadpool_limits(limits=1, user_api="blas"):
        return _poisson_solve(mask, b, method=method, tol=tol, maxiter=maxiter)


def _poisson_solve(mask, b, *, method, tol, maxiter):
    t0 = time.perf_counter()
    mask = np.asarray(mask, dtype=bool)
    out = np.zeros(mask.shape)
    n = int(mask.sum())
    if n == 0:
        return out, dict(solver="none", iterations=0, residual=0.0, time_s=0.0)
    if n == mask.size:
        h = _dct_neumann_solve(np.where(mask, b, 0.0))
        A = poisson_matrix(mask)
        res = _rel_residual(A, h.ravel(), b.ravel() - b.mean())
        return h, dict(solver="dct", iterations=1, residual=res, time_s=time.perf_counter() - t0)
    # Crop to the mask's bounding box plus one pixel: the rest is background.
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, mask.shape[0])
    c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, mask.shape[1])
    # The crop is exact: a crop edge that is not an image edge is a row or
    # column of background, so no mask pixel loses a neighbour to it.
    m = mask[r0:r1, c0:c1]
    A = poisson_matrix(m)
    rhs = b[r0:r1, c0:c1][m]
    if method == "direct":
        x, name = _direct_solve(A, rhs), "direct"
        iters = 1
    elif method in ("auto", "multigrid"):
        x, iters = _mg_cg(A, m, rhs, tol=tol, maxiter=maxiter)
        name = "multigrid-cg"
    else:
        raise ParameterError(f"method must be 'auto', 'multigrid' or 'direct', got {method!r}")
    res = _rel_residual(A, x, rhs)
    sub = np.zeros(m.shape)
    sub[m] = x
    out[r0:r1, c0:c1] = sub
    if method != "direct" and not res <= 10 * tol:
        raise SolverError(f"Poisson solve did not converge: relative residual {res:.2e} "
                          f"after {iters} iterations (tolerance {tol:.1e})", partial=out)
    return out, dict(solver=name, iterations=iters, residual=res, time_s=time.perf_counter() - t0)


def _rel_residual(A, x, b) -> float:
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(A @ x - b) / nb) if nb > 0 else float(np.linalg.norm(A @ x))


def _mg_cg(A, mask, b, *, tol, maxiter):
    """Preconditioned conjugate gradients with one multigrid V-cycle per iteration."""
    nb = float(np.linalg.norm(b))
    if nb == 0:
        return np.zeros_like(b), 0
    mg = _Multigrid(A, mask)
    x = np.zeros_like(b)
    r = b.copy()
    z = mg(r)
    p = z.copy()
    Ap = np.empty_like(b)
    rz = float(r @ z)
    it = 0
    for it in range(1, maxiter + 1):
        _matvec(A, p, Ap)
        step = rz / float(p @ Ap)
        # In place: fresh 30 MB temporaries per step cost more than the arithmetic.
        x += step * p
        r -= step * Ap
        if np.linalg.norm(r) <= tol * nb:
            break
        z = mg(r)
        rz_new = float(r @ z)
        p *= rz_new / rz
        p += z
        rz = rz_new
    return x, it


def _direct_solve(A, b):
    """Sparse Cholesky through the project's backends (CHOLMOD, else SuperLU)."""
    try:
        from ..operators.solve import factorize
    except ImportError:  # pragma: no cover - solve.py is part of the package
        factorize = None
    if factorize is not None:
        return np.asarray(factorize(A.tocsc()).solve(b)).reshape(-1)
    from scipy.sparse.linalg import splu

    # Symmetric mode with no pivoting (DESIGN.md section 11).
    lu = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options=dict(SymmetricMode=True))
    return lu.solve(b)


# ---------------------------------------------------------------------------
