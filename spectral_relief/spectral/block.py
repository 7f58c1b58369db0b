"""Block LOBPCG for ``L x = lambda M x`` with a diagonal ``M``.

Also the pieces the block eigensolvers share.

:func:`block_eigsh`, used to polish the Ritz vectors of
:func:`spectral_relief.spectral.krylov.krylov_eigsh` when its basis reaches
the memory cap, is LOBPCG (Knyazev 2001) with the exact shift-invert operator
``(L - sigma M)^-1`` as preconditioner: every iteration solves all active
right-hand sides in one call (CHOLMOD's supernodal solve is BLAS-3), and all
orthogonalisation and Rayleigh-Ritz work is matrix-matrix products.

Working in the coordinates ``y = M^(1/2) x`` turns the problem into a
standard symmetric one (``M^(-1/2) L M^(-1/2) y = lambda y``), so every inner
product is a plain dot product.  Converged columns are soft-locked (kept in
the Rayleigh-Ritz basis, no new directions), so the block shrinks as the
iteration goes.  Dense updates run over row chunks in place, so the peak
memory is about ``3 p n`` floats for a block of ``p`` columns.
"""

from __future__ import annotations

import time
from typing import cast

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

__all__ = ["block_eigsh", "mass_scaled", "orth_against"]

_ROWS = 16384  # row chunk of the in-place dense updates


def orth_against(Z: np.ndarray, Y: np.ndarray) -> None:
    """Orthogonalise ``Z`` against ``Y`` in place: ``Z -= Y (Y^T Z)``, twice.

    Classical Gram-Schmidt, re-orthogonalised.

    Parameters
    ----------
    Z : (n, p) float array
        Overwritten.
    Y : (n, q) float array
        Orthonormal columns.
    """
    for _ in range(2):
        Z -= Y @ (Y.T @ Z)


def _svqb(Z: np.ndarray, drop: float = 1e-10) -> np.ndarray:
    """Orthonormalise the columns of Z (SVQB, Stathopoulos & Wu 2002).

    Directions that are numerically dependent (relative singular value of the
    Gram matrix below ``drop``) are dropped, so the result may be narrower.
    """
    G = Z.T @ Z
    d = np.sqrt(np.maximum(np.diag(G), 1e-300))
    G = G / d[:, None] / d[None, :]
    s, U = la.eigh(G)
    keep = s > drop * s.max()
    T = (U[:, keep] / np.sqrt(s[keep])) / d[:, None]
    return Z @ T


def mass_scaled(L, mdiag):
    """Rewrite ``L x = lambda M x`` for a lumped mass as a standard symmetric problem.

    Parameters
    ----------
    L : (n, n) sparse matrix
        The symmetric operator.
    mdiag : (n,) float array
        The diagonal of the lumped mass matrix ``M`` (positive).

    Returns
    -------
    sq : (n,) float array
        The diagonal of ``M^(1/2)``.
    isq : (n,) float array
        The diagonal of ``M^(-1/2)``.
    Ls : (n, n) CSR matrix
        ``M^(-1/2) L M^(-1/2)``.
    """
    sq = np.sqrt(np.asarray(mdiag, dtype=np.float64))
    isq = 1.0 / sq
    Dm = sp.diags(isq)
    return sq, isq, (Dm @ sp.csr_matrix(L) @ Dm).tocsr()


def block_eigsh(L, mdiag: np.ndarray, k: int, *, sigma: float, solve, tol: float = 1e-10,
                seed: int = 0, start: np.ndarray | None = None, guard: int | None = None,
                maxiter: int = 100) -> tuple[np.ndarray, np.ndarray, dict]:
    """Lowest ``k`` eigenpairs of ``L x = lambda diag(mdiag) x``.

    Parameters
    ----------
    L : (n, n) sparse symmetric positive semi-definite matrix
    mdiag : (n,) float array
        Positive diagonal of the mass matrix.
    k : int
    sigma : float
        Negative shift; ``solve(B)`` must return ``(L - sigma M)^-1 B`` for
        ``B`` of shape ``(n,)`` or ``(n, j)``.
    tol : float
        Stop when every one of the first ``k`` pairs has relative residual
        ``|L x - lambda M x| / |lambda M x| < tol``.
    seed : int
        Seed of the random start block.
    start : (n, j) float array, optional
        Approximate eigenvectors; used as the first ``j`` start columns.
    guard : int, optional
        Extra columns beyond ``k`` (speed up convergence of the last wanted
        pairs); default ``max(10, k // 10)``.
    solve : callable
        ``solve(B) = (L - sigma M)^-1 B`` (see ``sigma``).
    maxiter : int
        Iteration limit.

    Returns
    -------
    eigenvalues : (k,) float array
    eigenvectors : (n, k) float array
        M-orthonormal.
    info : dict
        ``converged``, ``n_converged`` (leading converged pairs),
        ``iterations``, ``solves`` (right-hand sides), ``max_residual``,
        seconds spent in solves, sparse products and dense algebra.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the start block is rank deficient after orthogonalisation.
    """
    n = L.shape[0]
    mdiag = np.asarray(mdiag, dtype=np.float64)
    sq, isq, Ls = mass_scaled(L, mdiag)
    if guard is None:
        guard = max(10, k // 10)
    p = min(k + guard, n - 1)
    t_solve = t_spmm = 0.0
    n_solves = 0

    def T(B):  # y-space shift-invert: m^(1/2) (L - sigma M)^-1 m^(1/2) B
        nonlocal t_solve, n_solves
        t = time.perf_counter()
        B = B * sq[:, None]
        out = np.asarray(solve(B)).reshape(n, -1)
        out *= sq[:, None]
        t_solve += time.perf_counter() - t
        n_solves += B.shape[1]
        return out

    def Lmul(B):
        nonlocal t_spmm
        t = time.perf_counter()
        out = Ls @ B
        t_spmm += time.perf_counter() - t
        return out

    t_all = time.perf_counter()
    rng = np.random.default_rng(seed)
    Y = rng.standard_normal((n, p))
    j = 0
    if start is not None:
        S = np.asarray(start, dtype=np.float64)
        j = min(S.shape[1], p)
        Y[:, :j] = S[:, :j] * sq[:, None]
    # Inverse iterations on the start block: two for a random start, one to
    # clean up a prolongated one.
    for _ in range(1 if j >= k else 2):
        Y = _svqb(T(Y))
    Y = np.ascontiguousarray(_svqb(Y)[:, :p])
    if Y.shape[1] < p:
        raise np.linalg.LinAlgError("start block is rank deficient")
    LY = Lmul(Y)
    A = Y.T @ LY
    theta, C = la.eigh((A + A.T) / 2)
    Y = Y @ C
    LY = LY @ C
    P = None
    p_act: np.ndarray | None = None
    it = 0
    res = np.full(p, np.inf)
    wnorm = mdiag[:, None]
    # ``it`` is read after the loop (the iteration count in ``info``).
    for it in range(1, maxiter + 1):  # noqa: B007
        R = LY - Y * theta
        # residual in x-space: |m^(1/2) R'| / (|lambda| |m^(1/2) y|)
        num = np.sqrt(np.einsum("ij,ij,i->j", R, R, mdiag))
        den = np.sqrt(np.einsum("ij,ij,i->j", Y, Y, mdiag))
        pos = theta[theta > 1e-12 * max(1.0, abs(theta).max())]
        floor = pos.min() if pos.size else 1.0
        res = num / (np.maximum(np.abs(theta), floor) * den)
        conv = res < tol
        if conv[:k].all():
            break
        act = np.flatnonzero(~conv)
        W = T(R[:, act])
        del R
        blocks = [W]
        if P is not None:
            # keep previous directions only for columns still active
            keep = np.isin(cast(np.ndarray, p_act), act)  # set together with P
            if keep.any():
                blocks.append(P[:, keep])
        Z = np.hstack(blocks) if len(blocks) > 1 else W
        del W, blocks, P
        orth_against(Z, Y)
        Z = _svqb(Z)
        orth_against(Z, Y)
        Z = np.ascontiguousarray(_svqb(Z))
        q = Z.shape[1]
        # Rayleigh-Ritz on span[Y, Z]; Y^T L Y = diag(theta) already.
        Axz = LY.T @ Z
        del LY
        Azz = np.empty((q, q))
        for c in range(0, q, 64):
            Azz[:, c:c + 64] = Z.T @ Lmul(Z[:, c:c + 64])
        A = np.block([[np.diag(theta), Axz], [Axz.T, (Azz + Azz.T) / 2]])
        A = (A + A.T) / 2
        vals, C = la.eigh(A, subset_by_index=[0, p - 1])
        Cy, Cz = C[:p], C[p:]
        p_act = act
        Cz_act = Cz[:, act]
        # New Y and new directions P, row chunk by row chunk in place:
        # P overwrites the first columns of Z once its chunk is used.
        na = act.size
        # (When SVQB dropped directions, Z is narrower than P: own buffer.)
        Pbuf = Z if q >= na else np.empty((n, na))
        for r in range(0, n, _ROWS):
            zr = Z[r:r + _ROWS]
            pr = zr @ Cz_act
            Y[r:r + _ROWS] = Y[r:r + _ROWS] @ Cy + zr @ Cz
            Pbuf[r:r + _ROWS, :na] = pr
        # P and LY are read by the next iteration (ruff loses them at the ``del``s)
        P = Pbuf[:, :na]  # noqa: F841
        del Z, Pbuf
        theta = vals
        LY = Lmul(Y)  # noqa: F841
    else:
        it = maxiter
    # Final Rayleigh-Ritz quantities are exact: LY was recomputed from Y.
    conv_lead = int(np.argmin(res[:k] < tol)) if not (res[:k] < tol).all() else k
    info = {"converged": bool((res[:k] < tol).all()), "n_converged": conv_lead,
            "iterations": it, "solves": n_solves, "block": p,
            "max_residual": float(res[:k].max()), "solve_seconds": t_solve,
            "spmm_seconds": t_spmm, "block_seconds": time.perf_counter() - t_all}
    X = Y[:, :k] * isq[:, None]
    del wnorm
    return theta[:k].copy(), X, info


