"""Multigrid-preconditioned conjugate gradients for the masked grid Poisson problem.

:func:`multigrid_cg` solves ``A h = b`` for the 5-point operator of
:func:`~spectral_relief.basrelief.poisson.poisson_matrix`, preconditioned by one
V-cycle of a Galerkin geometric multigrid per iteration: bilinear interpolation
restricted to the mask, damped-Jacobi smoothing, a dense Cholesky on the
coarsest grid, all in float32.  :func:`~spectral_relief.basrelief.poisson.poisson_solve`
is its driver.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["multigrid_cg"]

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
    """One level of the hierarchy: operator, damped inverse diagonal, transfers, buffers."""

    __slots__ = ("A", "wd", "P", "R", "x", "r", "t", "b")
    A: sp.csr_matrix
    wd: np.ndarray
    P: sp.csr_matrix | None
    R: sp.csr_matrix | None
    x: np.ndarray
    r: np.ndarray
    t: np.ndarray
    b: np.ndarray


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


def multigrid_cg(A: sp.csr_matrix, mask: np.ndarray, b: np.ndarray, *, tol: float,
                 maxiter: int) -> tuple[np.ndarray, int]:
    """Solve ``A x = b`` by conjugate gradients preconditioned with one V-cycle per step.

    The multigrid hierarchy is built from ``mask`` (coarse grids by taking
    every second row and column) and cached for the solve; the V-cycle runs
    in float32, the CG iteration in float64.

    Parameters
    ----------
    A : (n, n) scipy.sparse.csr_matrix
        The 5-point operator of ``mask``
        (:func:`~spectral_relief.basrelief.poisson.poisson_matrix`),
        symmetric positive definite.
    mask : (H, W) bool array
        The grid's unknowns, ``n`` of them, in row-major order.
    b : (n,) float64 array
        Right-hand side.
    tol : float
        CG stops when ``|r| <= tol * |b|``.
    maxiter : int
        Most iterations.

    Returns
    -------
    x : (n,) float64 array
        The last iterate (zeros when ``b`` is 0); whether it reached ``tol``
        is for the caller to check.
    iterations : int
        Iterations run (0 when ``b`` is 0).
    """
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
    for it in range(1, maxiter + 1):  # noqa: B007 - the count is returned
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
