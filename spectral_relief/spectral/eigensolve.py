"""Eigensolvers for ``L x = lambda M x``: the lowest k pairs of given operators.

:func:`eigenpairs` picks the method (dense for small problems, ARPACK's
shift-invert ``eigsh``, or the block Krylov solver of
:mod:`spectral_relief.spectral.block` for large ones with a diagonal mass),
factors ``L - sigma M`` once, and gives the pairs canonical signs, so the same
input gives the same basis.  :mod:`spectral_relief.spectral.basis` builds the
mesh's operators, caches bases on disk and checks them.
"""

from __future__ import annotations

import os
import time

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, SolverError

__all__ = ["eigenpairs", "default_sigma"]

_DENSE_MAX_N = 1500
_BLOCK_MIN_N = 100_000  # from here on the block method beat ARPACK at every k measured


def default_sigma(M: sp.spmatrix) -> float:
    """Return the default shift of the shift-invert eigensolve.

    Parameters
    ----------
    M : (n, n) sparse matrix
        The mass matrix; its diagonal sum is taken as the surface area.

    Returns
    -------
    float
        A negative shift, a tenth of the Weyl estimate ``4 pi / area`` of the
        first non-zero eigenvalue.
    """
    # Weyl's law: lambda_j ~ 4 pi j / area.  A shift a tenth of the first
    # non-zero eigenvalue below 0 keeps L - sigma M positive definite and
    # well conditioned while staying close to the wanted end of the spectrum.
    area = float(M.diagonal().sum())
    return -0.1 * 4.0 * np.pi / area


def eigenpairs(L, M, k: int, *, sigma: float | None = None, tol: float | None = None, seed: int = 0,
               backend: str = "auto", method: str = "auto", labels: np.ndarray | None = None,
               start: np.ndarray | None = None, threads: int | None = 1,
               maxiter: int | None = None, progress=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Lowest ``k`` eigenpairs of ``L x = lambda M x`` for given operators.

    The work horse of :func:`compute_basis`, usable with any symmetric
    positive semi-definite ``L`` and positive definite ``M``.

    Parameters
    ----------
    L, M : (n, n) sparse matrices
    k : int
    sigma : float, optional
        Negative shift of ``L - sigma M``; default :func:`default_sigma`.
    tol : float, optional
        ARPACK's relative Ritz-value tolerance (default 1e-10), or the block
        solver's relative residual (default 1e-8); ignored by dense.
    seed : int
        Seed of the start vector(s).
    backend : {"auto", "cholmod", "superlu"}
        Factorisation of ``L - sigma M`` (:func:`~spectral_relief.operators.solve.factorize`).
    method : {"auto", "arpack", "block", "dense"}
        ``"auto"``: dense up to 1,500 vertices (or when ``k >= n - 1``),
        block for large problems with a diagonal ``M``, else ARPACK.
    labels : (n,) int array, optional
        Connected-component label per vertex; when given, the null space is
        replaced by normalised component indicators (see module notes).
    start : (n, j) float array, optional
        Start vectors for the block method.
    threads : int or None
        BLAS/OpenMP threads during the solve (threadpoolctl); ``None`` leaves
        the libraries' defaults.  One thread by default: numpy's OpenBLAS and
        CHOLMOD's BLAS each start their own pool, and on 2 shared cores they
        fight (measured: docs/benchmarks/docstring_timings.md).
        The factorisation before the solve runs alone and uses every core
        this process may use (at least ``threads``; ``OPENBLAS_NUM_THREADS``,
        ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` cap it); with ``None`` it
        too keeps the libraries' defaults.
    maxiter : int, optional
        ARPACK's restarts; for the block method, 8 * maxiter is the largest
        Krylov basis and maxiter the polishing iterations (default 100).
    progress : callable, optional
        Called with the name of each stage (factor, solve, count) as it starts.

    Returns
    -------
    eigenvalues : (k,) float array
    eigenvectors : (n, k) float array
    info : dict
        The method, backend, shift, timings, the solver's own figures and the
        ``completeness`` check.

    Raises
    ------
    ParameterError
        ``k >= n - 1`` for arpack or block, block with a non-diagonal ``M``,
        or dense on more than 20,000 vertices.
    SolverError
        The eigensolver did not converge (``.partial`` holds the pairs that
        did), the factorisation failed, or the completeness check found
        missing pairs that its repair could not find.
    """
    from threadpoolctl import threadpool_limits

    L = sp.csr_matrix(L, dtype=np.float64)
    M = sp.csr_matrix(M, dtype=np.float64)
    n = L.shape[0]
    if sigma is None:
        sigma = default_sigma(M)
    if method == "auto":
        if n <= _DENSE_MAX_N or k >= n - 1:
            method = "dense"
        elif (k >= 100 or n >= _BLOCK_MIN_N) and _is_diagonal(M):
            method = "block"
        else:
            method = "arpack"
    if method in ("arpack", "block") and k >= n - 1:
        raise ParameterError(f"method {method!r} needs k < n - 1 (got k={k}, n={n}); "
                             "use method='dense'")
    if method == "block" and not _is_diagonal(M):
        raise ParameterError("method 'block' needs a diagonal (lumped) mass matrix")
    if tol is None:
        tol = 1e-8 if method == "block" else 1e-10
    info: dict = {"method": method, "sigma": float(sigma), "tol": tol, "seed": seed}
    say = progress or (lambda stage: None)
    t0 = time.perf_counter()
    fac = None
    if method == "dense":
        import scipy.linalg

        if n > 20000:
            raise ParameterError(f"method 'dense' on {n} vertices would need "
                                 f"{8 * n * n / 2**30:.0f} GiB")
        say(f"dense eigensolve, {k} of {n} pairs")
        with threadpool_limits(limits=threads):
            lam, phi = scipy.linalg.eigh(L.toarray(), M.toarray(), subset_by_index=[0, k - 1])
        info["backend"] = "lapack"
    else:
        from ..operators.solve import factorize

        A = (L - sigma * M).tocsc()
        t1 = time.perf_counter()
        # The factorisation alone runs on every core (nothing else runs then):
        # 1.9-2.0 s instead of 2.9 s at 556k vertices on 2 cores.  The solver
        # after it keeps `threads`: on 2 cores the BLAS pools of numpy and
        # CHOLMOD fight (DESIGN.md section 11: 25 s vs 15 s at 134k vertices).
        say(f"factorising L - sigma M ({n} vertices)")
        with threadpool_limits(limits=_factor_threads(threads)):
            fac = factorize(A, backend=backend)
        info["backend"] = fac.backend
        info["factor_seconds"] = time.perf_counter() - t1
        say(f"{method} eigensolve, {k} pairs")
        with threadpool_limits(limits=threads):
            if method == "arpack":
                lam, phi = _arpack(L, M, k, sigma, fac, tol, seed, labels, info, maxiter)
            else:
                lam, phi = _block(L, M, k, sigma, fac, tol, seed, labels, info, maxiter, start)
    info["eig_seconds"] = time.perf_counter() - t0
    lam, phi = _finish(L, M, lam, phi, labels, seed)
    # Residuals cannot see a missing copy of a repeated eigenvalue: count them.
    from .completeness import complete_pairs

    say("counting eigenvalues (completeness check)")
    with threadpool_limits(limits=threads):
        lam, phi, check = complete_pairs(L, M, lam, phi, solve=None if fac is None else fac.solve,
                                         sigma=sigma, tol=tol, seed=seed)
    info["completeness"] = check
    if check["missed"]:
        lam, phi = _finish(L, M, lam, phi, labels, seed)  # signs of the repaired pairs
    return lam, phi, info


def _factor_threads(threads: int | None) -> int | None:
    """Return the BLAS threads for the one-off factorisation.

    The cores this process may use (its CPU affinity, as the BLAS library's
    own default), unless
    ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` caps
    them (as Dask does for its workers); never fewer than ``threads``.
    """
    if threads is None:
        return None
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        value = os.environ.get(var, "").split(",")[0].strip()
        if value.isdigit() and int(value) > 0:
            cores = min(cores, int(value))
    return max(int(threads), cores)


def _is_diagonal(M: sp.spmatrix) -> bool:
    M = sp.csr_matrix(M)
    rows = np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))
    return bool(np.all(M.indices == rows))  # every stored entry on the diagonal


def _block(L, M, k, sigma, fac, tol, seed, labels, info, maxiter, start):
    from .block import block_eigsh
    from .krylov import krylov_eigsh

    rtol = tol
    mdiag = M.diagonal()
    if start is None:
        max_dim = None if maxiter is None else 8 * maxiter
        locked = None
        if labels is not None:
            # the null space is known exactly: one indicator per component
            locked = _indicators(labels, mdiag, k)
        lam, phi, binfo = krylov_eigsh(L, mdiag, k, sigma=sigma, solve=fac.solve, tol=rtol,
                                       seed=seed, max_dim=max_dim, locked=locked)
        info.update(binfo)
        if binfo["converged"]:
            return lam, phi
        start = phi  # basis too large for memory: polish the Ritz vectors
    lam, phi, binfo = block_eigsh(L, mdiag, k, sigma=sigma, solve=fac.solve, tol=rtol, seed=seed,
                                  start=start, maxiter=maxiter or 100)
    info.update({f"polish_{key}": v for key, v in binfo.items()})
    info["converged"] = binfo["converged"]
    if not binfo["converged"]:
        nc = binfo["n_converged"]
        lam, phi = _finish(L, M, lam, phi, labels, seed)
        raise SolverError(f"block eigensolver: {nc} of {k} pairs converged; raise maxiter or "
                          "loosen tol", partial=(lam[:nc], phi[:, :nc], info))
    return lam, phi


def _arpack(L, M, k, sigma, fac, tol, seed, labels, info, maxiter):
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

    n = L.shape[0]
    OPinv = LinearOperator((n, n), matvec=fac.solve, dtype=np.float64)
    v0 = np.random.default_rng(seed).standard_normal(n)
    # ncv = 2k + 1 is ARPACK's usual choice, but its re-orthogonalisation cost
    # grows as ncv^2 n: on the 556k-vertex bunny at k = 50, ncv = 76 took 142
    # solves and less Gram-Schmidt time than ncv = 101 (154 solves).  A few
    # more than k vectors cut restarts on small k.
    ncv = min(n, max(3 * k // 2 + 1, k + 20))
    info["ncv"] = ncv
    try:
        lam, phi = eigsh(L, k=k, M=M, sigma=sigma, which="LM", OPinv=OPinv, v0=v0, tol=tol, ncv=ncv,
                         maxiter=maxiter)
    except ArpackNoConvergence as exc:
        lam, phi = exc.eigenvalues, exc.eigenvectors
        order = np.argsort(lam)
        lam, phi = _finish(L, M, lam[order], phi[:, order], labels, seed)
        raise SolverError(f"ARPACK did not converge: {lam.size} of {k} pairs found; "
                          "raise tol or lower k", partial=(lam, phi, info)) from exc
    order = np.argsort(lam)
    return lam[order], phi[:, order]


def _indicators(labels: np.ndarray, mdiag: np.ndarray, count: int) -> np.ndarray:
    """M-normalised indicators of the ``count`` largest components, (n, count)."""
    n = labels.size
    ncomp = int(labels.max()) + 1
    count = min(count, ncomp)
    area = np.bincount(labels, weights=mdiag, minlength=ncomp)
    rank = np.empty(ncomp, dtype=np.int64)
    rank[np.argsort(-area, kind="stable")] = np.arange(ncomp)  # largest component first
    r = rank[labels]
    sel = np.flatnonzero(r < count)
    out = np.zeros((n, count))
    out[sel, r[sel]] = 1.0 / np.sqrt(area[labels[sel]])
    return out


def _finish(L, M, lam, phi, labels, seed):
    """Null space by component indicators, M-normalisation, canonical signs."""
    lam = np.asarray(lam, dtype=np.float64).copy()
    # In place when the solver's array allows it (it is this module's own):
    # a copy of an n x k array costs its page faults, ~0.2 s at 556k x 50.
    phi = np.require(phi, np.float64, ["C_CONTIGUOUS", "WRITEABLE"])
    n = phi.shape[0]
    mdiag = M.diagonal()
    diagonal = _is_diagonal(M)
    if labels is not None and lam.size:
        ncomp = int(labels.max()) + 1
        nz = min(ncomp, lam.size)
        # The first `ncomp` eigenvalues are 0 (one per component); any
        # orthonormal basis of that space is valid, the indicators are exact.
        phi[:, :nz] = _indicators(labels, mdiag, nz)
        lam[:nz] = 0.0
    # Normalise in the M-norm (solvers return M-orthonormal vectors; this
    # removes the last round-off and makes cached and fresh bases agree).
    if diagonal:
        norms = np.sqrt(np.einsum("i,ij,ij->j", mdiag, phi, phi))
    else:
        norms = np.sqrt(np.einsum("ij,ij->j", phi, M @ phi))
    probe = np.random.default_rng(0x5EC7).standard_normal(n)
    s = np.sign((probe * mdiag) @ phi if diagonal else probe @ (M @ phi))
    s[s == 0] = 1.0
    phi *= s / norms  # one pass: the sign does not depend on the positive norm
    return lam, phi
