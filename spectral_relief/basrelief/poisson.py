"""Poisson equations on the pixels of a 2D mask: the bas relief's reintegration.

:func:`poisson_matrix` is the graph Laplacian of the mask's pixels (4-neighbours),
:func:`divergence_rhs` the right-hand side of a gradient field on grid edges, and
:func:`poisson_solve` solves ``lap h = div g`` on the mask: multigrid-preconditioned
conjugate gradients (the default, :mod:`.multigrid`), a DCT for a full
rectangle, or a sparse direct solve for checks.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, SolverError
from .multigrid import multigrid_cg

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
    """Build the 5-point Laplacian on the mask pixels, background held at 0.

    Row p: ``deg(p) h_p - sum_{q in mask} h_q``, where ``deg(p)`` counts the
    pixel's neighbours inside the image (background ones included, as known
    zeros; the image border is a free, Neumann boundary).  Unknowns are the
    mask pixels in row-major order.  Symmetric positive definite when the
    mask has a background neighbour in each 4-connected component.

    Parameters
    ----------
    mask : (H, W) bool array
        The unknown pixels; anything that converts to bool.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix of float64
        ``n`` is the number of mask pixels; indices are int32 while ``5 n``
        fits, else int64.  Off-diagonal entries are -1, the diagonal holds
        ``deg(p)``.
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
    """Compute the right-hand side ``b = -div g`` of the normal equations, per pixel.

    From minimising ``sum (h[j+1] - h[j] - gx[j])^2`` (and likewise in y):
    ``b[j] = gx[j-1] - gx[j] + gy[i-1] - gy[i]``.

    Parameters
    ----------
    gx : (H, W - 1) float array
        Target differences ``h[:, j+1] - h[:, j]`` on the horizontal edges.
    gy : (H - 1, W) float array
        Target differences ``h[i+1] - h[i]`` on the vertical edges.

    Returns
    -------
    b : (H, W) float64 array
        Per pixel, for every pixel of the image; :func:`poisson_solve` uses
        the mask pixels only.
    """
    H, W = gy.shape[0] + 1, gx.shape[1] + 1
    b = np.zeros((H, W))
    b[:, 1:] += gx
    b[:, :-1] -= gx
    b[1:, :] += gy
    b[:-1, :] -= gy
    return b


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
        The unknown pixels; the background is held at 0.
    b : (H, W) float array
        Right-hand side per pixel (only mask pixels are used), e.g. from
        :func:`divergence_rhs`.
    method : {"auto", "multigrid", "direct"}
        ``"multigrid"``/``"auto"``: multigrid-preconditioned CG to relative
        residual ``tol``; ``"direct"``: CHOLMOD if available, else SuperLU in
        symmetric mode.  A mask that covers the whole image (pure Neumann
        problem, h defined up to a constant) is solved by DCT with mean 0,
        whatever ``method`` says.
    tol : float, default 1e-10
        Relative residual ``|A h - b| / |b|`` at which CG stops; a result
        above ``10 * tol`` raises.
    maxiter : int, default 500
        Most CG iterations.

    Returns
    -------
    h : (H, W) float array
        Solution on the mask, 0 on the background.
    info : dict
        ``solver`` (``"multigrid-cg"``, ``"direct"``, ``"dct"`` or ``"none"``
        for an empty mask), ``iterations``, ``residual`` (relative),
        ``time_s``.

    Raises
    ------
    ParameterError
        When ``method`` is not one of the three names.
    SolverError
        When CG does not reach ``10 * tol`` (``partial`` holds the last
        iterate, as an (H, W) image).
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
        x, iters = multigrid_cg(A, m, rhs, tol=tol, maxiter=maxiter)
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


def _direct_solve(A, b):
    """Sparse Cholesky through the project's backends (CHOLMOD, else SuperLU)."""
    try:
        from ..operators.solve import factorize
    except ImportError:  # pragma: no cover - solve.py is part of the package
        factorize = None  # type: ignore[assignment]
    if factorize is not None:
        return np.asarray(factorize(A.tocsc()).solve(b)).reshape(-1)
    from scipy.sparse.linalg import splu

    # Symmetric mode with no pivoting (DESIGN.md section 11).
    lu = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options=dict(SymmetricMode=True))
    return lu.solve(b)


# ---------------------------------------------------------------------------
