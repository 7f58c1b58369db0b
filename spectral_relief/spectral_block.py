"""Block shift-invert eigensolver for ``L x = lambda M x`` with a diagonal ``M``.

ARPACK spends most of its time on large meshes re-orthogonalising one Krylov
vector at a time (memory-bound BLAS-2; DESIGN.md section 11).  This solver is
LOBPCG (Knyazev 2001) with the exact shift-invert operator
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

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

__all__ = ["krylov_eigsh", "block_eigsh"]

_ROWS = 16384  # row chunk of the in-place dense updates


def _orth_against(Z: np.ndarray, Y: np.ndarray) -> None:
    """``Z -= Y (Y^T Z)`` twice (classical Gram-Schmidt, re-orthogonalised)."""
    for _ in range(2):
        Z -= Y @ (Y.T @ Z)


def _svqb(Z: np.ndarray, drop: float = 1e-10) -> np.ndarray:
    """Orthonormalise the columns of Z (SVQB, Stathopoulos & Wu 2002), dropping
    directions that are numerically dependent."""
    G = Z.T @ Z
    d = np.sqrt(np.maximum(np.diag(G), 1e-300))
    G = G / d[:, None] / d[None, :]
    s, U = la.eigh(G)
    keep = s > drop * s.max()
    T = (U[:, keep] / np.sqrt(s[keep])) / d[:, None]
    return Z @ T


def _mass_scaled(L, mdiag):
    """``M^(1/2)``, ``M^(-1/2)`` (diagonals) and ``M^(-1/2) L M^(-1/2)`` for a lumped mass:
    the generalised problem ``L x = lambda M x`` as a standard symmetric one."""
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
    maxiter : int

    Returns
    -------
    eigenvalues : (k,) float array
    eigenvectors : (n, k) float array
        M-orthonormal.
    info : dict
        ``converged``, ``n_converged`` (leading converged pairs),
        ``iterations``, ``solves`` (right-hand sides), ``max_residual``,
        seconds spent in solves, sparse products and dense algebra.
    """
    n = L.shape[0]
    mdiag = np.asarray(mdiag, dtype=np.float64)
    sq, isq, Ls = _mass_scaled(L, mdiag)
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
    p_act = None
    it = 0
    res = np.full(p, np.inf)
    wnorm = mdiag[:, None]
    for it in range(1, maxiter + 1):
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
            keep = np.isin(p_act, act)
            if keep.any():
                blocks.append(P[:, keep])
        Z = np.hstack(blocks) if len(blocks) > 1 else W
        del W, blocks, P
        _orth_against(Z, Y)
        Z = _svqb(Z)
        _orth_against(Z, Y)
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
        for r in range(0, n, _ROWS):
            zr = Z[r:r + _ROWS]
            pr = zr @ Cz_act
            Y[r:r + _ROWS] = Y[r:r + _ROWS] @ Cy + zr @ Cz
            zr[:, :na] = pr
        P = Z[:, :na]
        del Z
        theta = vals
        LY = Lmul(Y)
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


def krylov_eigsh(L, mdiag: np.ndarray, k: int, *, sigma: float, solve, tol: float = 1e-8,
                 seed: int = 0, block: int = 8, max_dim: int | None = None,
                 locked: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Lowest ``k`` eigenpairs by block shift-invert Lanczos with full re-orthogonalisation.

    The Krylov space of ``T = M^(1/2) (L - sigma M)^-1 M^(1/2)`` grows by
    ``block`` vectors at a time (one multi-RHS solve); each new block is
    orthogonalised against the whole basis twice with matrix-matrix products
    (BLAS-3, where ARPACK's one-vector-at-a-time Gram-Schmidt is memory-bound),
    and ``Q^T (M^(-1/2) L M^(-1/2)) Q`` is extended at each check with one
    matrix-matrix product, so a Rayleigh-Ritz step is a small dense
    eigenproblem.  Residuals of the first ``k`` Ritz
    pairs are checked explicitly from time to time; when the basis reaches
    ``max_dim`` without convergence, the Ritz vectors are handed back with
    ``converged=False`` (the caller polishes them with :func:`block_eigsh`).

    Parameters
    ----------
    L, mdiag, k, sigma, solve, tol, seed
        As for :func:`block_eigsh`.
    block : int
        Right-hand sides per solve.
    max_dim : int, optional
        Largest basis, default ``max(4 k, k + 200)`` (memory: ``8 n max_dim`` bytes).
    locked : (n, c) float array, optional
        Known exact eigenvectors (M-orthonormal), e.g. the component
        indicators of the null space.  They start the basis, so every Krylov
        block is kept orthogonal to them.  A block Krylov space finds at most
        ``block`` copies of an exactly repeated eigenvalue, so a null space
        of more than ``block`` components must be given here.

    Returns
    -------
    eigenvalues, eigenvectors, info
        As for :func:`block_eigsh`.
    """
    n = L.shape[0]
    mdiag = np.asarray(mdiag, dtype=np.float64)
    sq, isq, Ls = _mass_scaled(L, mdiag)
    if max_dim is None:
        max_dim = max(4 * k, k + 200)
    max_dim = int(min(max_dim, n - 1))
    b = int(block)
    t_solve = t_spmm = t_check = 0.0
    t_all = time.perf_counter()
    # Fortran order: columns not reached yet are never touched (no memory).
    extra = 0 if locked is None else int(np.asarray(locked).shape[1])
    Q = np.empty((n, max_dim + extra + b), order="F")
    A = np.zeros((max_dim + extra + b, max_dim + extra + b))
    rng = np.random.default_rng(seed)
    c0 = 0
    if locked is not None and locked.shape[1]:
        c0 = int(locked.shape[1])
        Q[:, :c0] = la.qr(np.asarray(locked) * sq[:, None], mode="economic")[0]
    W = rng.standard_normal((n, b))
    if c0:
        for _ in range(2):
            W -= Q[:, :c0] @ (Q[:, :c0].T @ W)
    Q[:, c0:c0 + b] = la.qr(W, mode="economic")[0]
    m = c0 + b
    max_dim = min(max_dim + c0, n - b)  # the basis can never exceed n columns
    a_done = 0  # columns of A = Q^T L' Q filled so far
    next_check = k + max(2 * b, k // 2)
    checks = 0
    res = np.full(k, np.inf)
    theta = C = None
    j0 = 0  # leading Ritz pairs known to be converged
    while True:
        if m >= next_check or m + b > max_dim:
            checks += 1
            t_c = time.perf_counter()
            # Q^T L' Q for the columns added since the last check, in one
            # matrix-matrix product (BLAS-3) instead of one per block.
            t = time.perf_counter()
            LW = Ls @ Q[:, a_done:m]
            t_spmm += time.perf_counter() - t
            A[:m, a_done:m] = Q[:, :m].T @ LW
            A[a_done:m, :a_done] = A[:a_done, a_done:m].T
            del LW
            a_done = m
            Am = A[:m, :m]
            theta, C = la.eigh((Am + Am.T) / 2, subset_by_index=[0, min(k, m) - 1])
            # Ritz pairs only improve as the space grows: residuals of the
            # leading pairs that converged at an earlier check are not redone.
            num = np.empty(theta.size - j0)
            den = np.empty(theta.size - j0)
            for c in range(j0, theta.size, 64):  # column chunks bound the memory
                Y = Q[:, :m] @ C[:, c:c + 64]
                t = time.perf_counter()
                R = Ls @ Y
                t_spmm += time.perf_counter() - t
                R -= Y * theta[c:c + 64]
                num[c - j0:c - j0 + Y.shape[1]] = np.sqrt(np.einsum("ij,ij,i->j", R, R, mdiag))
                den[c - j0:c - j0 + Y.shape[1]] = np.sqrt(np.einsum("ij,ij,i->j", Y, Y, mdiag))
                del R, Y
            pos = theta[theta > 1e-12 * max(1.0, abs(theta).max())]
            floor = pos.min() if pos.size else 1.0
            res[j0:theta.size] = num / (np.maximum(np.abs(theta[j0:]), floor) * den)
            ok = res[j0:theta.size] < tol
            j0 += int(ok.size if ok.all() else np.argmin(ok))
            t_check += time.perf_counter() - t_c
            if j0 >= k:
                break
            if m + b > max_dim:
                break
            # grow by a quarter of k (at least 4 blocks) before the next check
            next_check = m + max(4 * b, k // 4)
        t = time.perf_counter()
        W = Q[:, m - b:m] * sq[:, None]
        W = np.asarray(solve(W)).reshape(n, b)
        W *= sq[:, None]
        t_solve += time.perf_counter() - t
        # Lanczos: T Q_j lies, up to round-off, in span(Q_{j-1}, Q_j, Q_{j+1}),
        # so orthogonalise against the last two blocks first (cheap), then one
        # full pass removes the small rest (full re-orthogonalisation).
        lo = max(0, m - 2 * b)
        W -= Q[:, lo:m] @ (Q[:, lo:m].T @ W)
        before = np.linalg.norm(W, axis=0)
        W -= Q[:, :m] @ (Q[:, :m].T @ W)
        Qw, Rw = la.qr(W, mode="economic")
        if np.abs(np.diag(Rw)).min() < 1e-10 * np.abs(np.diag(Rw)).max():
            # (nearly) invariant subspace: continue with fresh random directions
            W = rng.standard_normal((n, b))
            for _ in range(2):
                W -= Q[:, :m] @ (Q[:, :m].T @ W)
            Qw = la.qr(W, mode="economic")[0]
        else:
            # a second full pass only if the new block lost much of its norm
            if (np.abs(np.diag(Rw)) < 0.5 * before).any():
                W = Qw - Q[:, :m] @ (Q[:, :m].T @ Qw)
                Qw = la.qr(W, mode="economic")[0]
        Q[:, m:m + b] = Qw
        m += b
    X = Q[:, :m] @ C
    del Q
    info = {"converged": j0 >= k, "n_converged": int(min(j0, k)),
            "iterations": m // b, "krylov_dim": m, "checks": checks, "solves": m - b, "block": b,
            "max_residual": float(res.max()), "solve_seconds": t_solve, "spmm_seconds": t_spmm,
            "check_seconds": t_check, "block_seconds": time.perf_counter() - t_all}
    return theta[:k].copy(), X[:, :k] * isq[:, None], info
