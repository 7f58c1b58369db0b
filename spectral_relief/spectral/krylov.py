"""Block shift-invert Lanczos for ``L x = lambda M x`` with a diagonal ``M``.

ARPACK spends most of its time on large meshes re-orthogonalising one Krylov
vector at a time (memory-bound BLAS-2; DESIGN.md section 11) and solving one
right-hand side at a time.  :func:`krylov_eigsh` solves several right-hand
sides per factor solve and does all orthogonalisation as matrix-matrix
products (Cholesky QR), in the coordinates ``y = M^(1/2) x`` where the
problem is a standard symmetric one.  When its basis reaches the memory cap,
:func:`spectral_relief.spectral.block.block_eigsh` (LOBPCG) polishes the
Ritz vectors.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as la

from .block import mass_scaled, orth_against
from .kernels import SPLIT_ROWS, Prefault, basis_buffer, row_blocks, spmm_rows, t_dot, t_mul, t_sub

__all__ = ["krylov_eigsh"]


def _col_norms(W: np.ndarray) -> np.ndarray:
    """Column 2-norms without an ``n x b`` temporary."""
    return np.sqrt(np.einsum("ij,ij->j", W, W))



def _cholqr(W: np.ndarray, out: np.ndarray | None = None):
    """Factor ``W = Q R`` by Cholesky QR, twice.

    CholQR2: orthogonal to round-off for cond(W) up to ~1e7; all BLAS-3.
    None when W is (nearly) rank deficient.
    ``Q`` is written into ``out`` when given (a block of the basis: no copy).
    """
    R = np.eye(W.shape[1])
    Q = W
    for p in range(2):
        G = t_dot(Q, Q)
        try:
            Rj = la.cholesky((G + G.T) / 2, lower=False)
        except la.LinAlgError:
            return None
        d = np.abs(np.diag(Rj))
        if d.min() < 1e-7 * d.max():
            return None
        # W R^-1 as one matrix product: CholQR2 of 556k x 8 took 0.04 s this
        # way, 0.08 s with a triangular solve on n right-hand sides
        Rinv = la.solve_triangular(Rj, np.eye(Rj.shape[0]), lower=False, check_finite=False)
        dst = out if p == 1 and out is not None else np.empty(Q.shape, order="F")
        t_mul(Q, Rinv, dst)
        Q = dst
        R = Rj @ R
    return Q, R



def krylov_eigsh(L, mdiag: np.ndarray, k: int, *, sigma: float, solve, tol: float = 1e-8,
                 seed: int = 0, block: int | None = None, max_dim: int | None = None,
                 locked: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Lowest ``k`` eigenpairs by block shift-invert Lanczos with full re-orthogonalisation.

    The Krylov space of ``T = M^(1/2) (L - sigma M)^-1 M^(1/2)`` grows by
    ``block`` vectors at a time (one multi-RHS solve: CHOLMOD's supernodal
    solve of 4 or 8 right-hand sides costs about 0.4-0.5 of as many single
    solves at 0.5M vertices).  Each new block is orthogonalised against the
    whole basis with matrix-matrix products (BLAS-3, where ARPACK's
    one-vector-at-a-time Gram-Schmidt is memory-bound; on row halves in two
    threads above 100k rows) and normalised by Cholesky QR; the
    coefficients build the block tridiagonal ``H = Q^T T Q`` as they go, so
    a Rayleigh-Ritz step is a small dense eigenproblem (eigenvalues
    ``lambda = sigma + 1 / nu`` from the Ritz values ``nu`` of ``T``).

    Convergence is checked without forming Ritz vectors: the Lanczos relation
    ``T Q = Q H + Q_next B E^T`` gives the residual of a Ritz pair
    ``(nu, Q s)`` of ``T`` as ``Q_next B s_last``, and the residual for the
    Laplacian follows as ``(L' - lambda) y = -(L' - sigma) Q_next B s_last / nu``
    (``L' = M^(-1/2) L M^(-1/2)``), one sparse product with ``block``
    columns per check.  When every estimate is below ``tol``, the Ritz
    vectors are formed once and their residuals computed explicitly; the
    iteration goes on if any is not below ``tol``.  When the basis reaches
    ``max_dim`` first, the Ritz vectors are handed back with
    ``converged=False`` (the caller polishes them with :func:`block_eigsh`).

    Parameters
    ----------
    L, mdiag, k, sigma, solve, tol, seed
        As for :func:`block_eigsh`.
    block : int, optional
        Right-hand sides per solve; default 6 for k < 100, else 8 (a block of
        b has polynomial degree dim / b: small k needs the degree more than
        the cheaper multi-RHS solves; measured:
        docs/benchmarks/docstring_timings.md).
    max_dim : int, optional
        Largest basis, default ``max(4 k, k + 200)`` (memory: ``8 n max_dim`` bytes).
    locked : (n, c) float array, optional
        Known exact eigenvectors (M-orthonormal), e.g. the component
        indicators of the null space; returned as the first ``c`` pairs with
        eigenvalue 0 (they must be eigenvectors of eigenvalue 0) and kept out
        of the Krylov space.  A block Krylov space finds at most ``block``
        copies of an exactly repeated eigenvalue, so a null space of more
        than ``block`` components must be given here.

    Returns
    -------
    eigenvalues, eigenvectors, info
        As for :func:`block_eigsh`.
    """
    n = L.shape[0]
    mdiag = np.asarray(mdiag, dtype=np.float64)
    sq, isq, Ls = mass_scaled(L, mdiag)
    Ls_rows = row_blocks(Ls)
    c0 = 0 if locked is None else int(np.asarray(locked).shape[1])
    c0 = min(c0, k)
    kk = k - c0  # pairs the Krylov space must deliver
    if max_dim is None:
        max_dim = max(4 * k, k + 200)
    b = int(block) if block is not None else (6 if k < 100 else 8)
    max_dim = int(max(min(max_dim, n - c0 - b), kk + b))
    t_solve = t_spmm = t_check = t_orth = 0.0
    t_all = time.perf_counter()
    Y0 = None
    if c0:
        Y0 = np.asarray(locked, dtype=np.float64)[:, :c0] * sq[:, None]
        Y0 = la.qr(Y0, mode="economic")[0]
    if kk == 0:  # the locked vectors are all that was asked for
        return np.zeros(k), Y0 * isq[:, None], {
            "converged": True, "n_converged": k, "iterations": 0, "krylov_dim": 0, "checks": 0,
            "solves": 0, "block": b, "max_residual": 0.0, "solve_seconds": 0.0,
            "spmm_seconds": 0.0, "check_seconds": 0.0, "orth_seconds": 0.0,
            "final_rayleigh_ritz": 0, "explicit_checks": 0, "block_seconds": 0.0}
    # Q holds the locked columns, then the Krylov blocks.  Fortran order:
    # columns not reached yet are never touched (no memory).
    Q = basis_buffer(n, c0 + max_dim + b)
    if c0:
        Q[:, :c0] = Y0
    H = np.zeros((max_dim + b, max_dim + b))
    rng = np.random.default_rng(seed)

    def fresh(m):
        """Random directions orthonormal to the first m columns of Q."""
        W = rng.standard_normal((n, b))
        # Q is deleted only after the loop, when fresh is no longer called.
        orth_against(W, Q[:, :m])  # noqa: F821
        return la.qr(W, mode="economic")[0]

    Q[:, c0:c0 + b] = fresh(c0)
    prefault = Prefault(Q, c0 + b) if n >= SPLIT_ROWS else None
    m = 0  # Krylov columns whose image under T is in H
    checks = final_rr = explicit = 0
    res = np.full(kk, np.inf)
    nu = S = None
    converged = False
    # First check at a basis of twice the wanted pairs: none converged all of
    # them sooner (k = 50 needs ~4.4 k, k = 200 ~3.2 k), and with blocks of 6
    # the tenth-of-the-basis rule below checked after every block up to 120.
    next_check = 2 * kk + b
    last = None  # (m, largest estimate) at the previous check
    Zbuf = None  # (L' - sigma) Q_next of a check, one buffer for all checks
    while True:
        # --- one block step: W = T Q_j, orthogonalised, H column block j ---
        j0, j1 = c0 + m, c0 + m + b
        t = time.perf_counter()
        if prefault is not None:  # the two blocks after the one this step writes
            prefault.ahead(j1 + b, j1 + 3 * b)
        W = Q[:, j0:j1] * sq[:, None]
        W = np.asarray(solve(W)).reshape(n, b)
        W *= sq[:, None]
        t_solve += time.perf_counter() - t
        t = time.perf_counter()
        # T Q_j lies, up to round-off, in span(Q_{j-1}, Q_j, Q_{j+1}): the last
        # two blocks first (cheap), then full passes over the whole basis.
        lo = max(c0, j0 - b)
        Cl = t_dot(Q[:, lo:j1], W)
        t_sub(W, Q[:, lo:j1], Cl)
        H[lo - c0:m + b, m:m + b] += Cl
        before = _col_norms(W)
        for _ in range(2):
            C = t_dot(Q[:, :j1], W)
            t_sub(W, Q[:, :j1], C)
            H[:m + b, m:m + b] += C[c0:]
            after = _col_norms(W)
            if (after >= 0.5 * before).all():
                break  # "twice is enough": one pass kept most of the norm
            before = after
        if prefault is not None:
            prefault.wait()
        qr = _cholqr(W, out=Q[:, j1:j1 + b])  # written into the basis
        if qr is None:
            # (nearly) invariant subspace: go on with fresh directions
            Q[:, j1:j1 + b], R = fresh(j1), np.zeros((b, b))
        else:
            R = qr[1]
        H[m + b:m + 2 * b, m:m + b] = R
        m += b
        t_orth += time.perf_counter() - t
        full = m + b > max_dim
        if m < next_check and not full:
            continue
        # --- check: Ritz pairs of T from H, residual estimates ---
        checks += 1
        t = time.perf_counter()
        Hm = H[:m, :m]
        Hm = np.triu(Hm) + np.triu(Hm, 1).T  # upper part: the computed coefficients
        nu, S = la.eigh(Hm, subset_by_index=[m - kk, m - 1])
        nu, S = nu[::-1], S[:, ::-1]  # largest nu = smallest lambda first
        lam = sigma + 1.0 / nu
        Rb = R @ S[m - b:m]  # (b, kk): T-residual = Q_next @ Rb
        t2 = time.perf_counter()
        if Zbuf is None:
            Zbuf = np.empty((n, b))
        Z = spmm_rows(Ls_rows, Q[:, j1:j1 + b], out=Zbuf, shift=np.full(b, sigma))
        t_spmm += time.perf_counter() - t2
        G = t_dot(Z, Z)
        num = np.sqrt(np.maximum(np.einsum("ij,ij->j", Rb, G @ Rb), 0.0)) / np.abs(nu)
        pos = lam[lam > 1e-12 * max(1.0, abs(lam).max())]
        floor = pos.min() if pos.size else 1.0
        # The estimate is the y-space residual |(L' - lambda) y| / |lambda|
        # (|y| = 1); the returned residual is the x-space one, computed
        # explicitly below once every estimate is small.
        est = num / np.maximum(np.abs(lam), floor)
        t_check += time.perf_counter() - t
        if (est < tol).all() or full:
            explicit += 1
            t = time.perf_counter()
            X = basis_buffer(n, kk, order="C")  # C order: the sparse products read rows
            for c in range(0, kk, 64):  # column chunks bound the temporaries
                # S is reversed (a negative stride): a contiguous copy for BLAS
                t_mul(Q[:, c0:c0 + m], np.ascontiguousarray(S[:, c:c + 64]), X[:, c:c + 64])
            if c0:
                t_sub(X, Q[:, :c0], t_dot(Q[:, :c0], X))
            # Guard: should the Ritz vectors have lost orthonormality (beyond
            # 1e-12), a last Rayleigh-Ritz step on them (k x k) restores it.
            G = t_dot(X, X)
            t2 = time.perf_counter()
            if np.abs(G - np.eye(kk)).max() > 1e-12:
                LX = spmm_rows(Ls_rows, X)
                A = X.T @ LX
                lam, Cr = la.eigh((A + A.T) / 2, (G + G.T) / 2)
                X = X @ Cr
                LX = LX @ Cr
                LX -= X * lam
                final_rr += 1
            else:  # the residual L'X - X diag(lam) in one pass
                LX = spmm_rows(Ls_rows, X, shift=lam)
            t_spmm += time.perf_counter() - t2
            num = np.sqrt(np.einsum("ij,ij,i->j", LX, LX, mdiag))
            dn = np.sqrt(np.einsum("ij,ij,i->j", X, X, mdiag))
            del LX
            res = num / (np.maximum(np.abs(lam), floor) * dn)
            t_check += time.perf_counter() - t
            if (res < tol).all():
                converged = True
                break
            if full:
                break
            del X
        # Next check after another tenth of the basis (at least one block),
        # or sooner: when the largest estimate has been falling, at the block
        # where its rate since the last check says it reaches tol (with
        # blocks of 4, k = 50 stopped at a basis of 192 instead of 200 at 556k
        # vertices).
        steps = max(1, int(0.1 * m) // b)
        worst = float(est.max())
        if last is not None and 0.0 < worst < last[1] and m > last[0]:
            rate = (worst / last[1]) ** (b / (m - last[0]))  # per block
            need = int(np.ceil(np.log(tol / worst) / np.log(rate))) if worst > tol else 1
            steps = max(1, min(steps, need))
        last = (m, worst)
        next_check = m + b * steps
    if prefault is not None:
        prefault.wait()
        prefault.close()
    del Q
    ok = res < tol
    n_conv = kk if ok.all() else int(np.argmin(ok))
    lam_all = np.concatenate([np.zeros(c0), lam])
    # Back to x = M^(-1/2) y in place, or into one new buffer with the locked
    # vectors first: every fresh n x k array costs its page faults.
    if Y0 is None:
        X *= isq[:, None]
        Y = X
    else:
        Y = basis_buffer(n, c0 + kk, order="C")
        np.multiply(Y0, isq[:, None], out=Y[:, :c0])
        np.multiply(X, isq[:, None], out=Y[:, c0:])
    info = {"converged": converged, "n_converged": int(c0 + n_conv),
            "iterations": m // b, "krylov_dim": m, "checks": checks, "solves": m, "block": b,
            "max_residual": float(res.max()), "solve_seconds": t_solve, "spmm_seconds": t_spmm,
            "check_seconds": t_check, "orth_seconds": t_orth, "final_rayleigh_ritz": final_rr,
            "explicit_checks": explicit, "block_seconds": time.perf_counter() - t_all}
    return lam_all, Y, info
