"""Computing the Laplacian eigenbasis of a mesh, with its cache and its checks.

:func:`compute_basis` solves ``L phi = lambda M phi`` for the lowest ``k``
pairs and returns a :class:`~spectral_relief.spectral.basis.SpectralBasis`;
:func:`residuals` and :func:`orthonormality_error` are the checks a result
passes before it is used or written.

Conventions
-----------
- **Signs**: eigenvectors are only defined up to sign; each one is flipped so
  that its M-inner product with a fixed pseudo-random probe vector (seeded,
  independent of the solver) is positive.  The largest-magnitude entry would
  be ambiguous on symmetric meshes (a sphere has +- pairs of equal magnitude).
  With the seeded start vectors, a second run gives the same basis to
  round-off (not always bit for bit: OpenBLAS kernels round differently with
  the alignment of their work arrays).
- **Null space**: a mesh with ``c`` connected components has ``c`` zero
  eigenvalues.  Their eigenvectors are replaced by the normalised component
  indicators ``1_c / sqrt(area_c)``, so they are deterministic and exact.
  Eigenvectors of other repeated eigenvalues (the sphere's multiplicities)
  span the right eigenspace, but the basis inside it depends on the solver.
- **Unreferenced vertices** (used by no face) have no area: they are left
  out of the eigenproblem, their eigenvector rows and their mass are 0, so
  ``Phi^T M Phi = I`` still holds and smoothing leaves them where they are.

Solvers (``method``)
--------------------
``"arpack"``: scipy ``eigsh`` in shift-invert mode around a small negative
``sigma``, with ``OPinv`` from :func:`spectral_relief.operators.solve.factorize` (CHOLMOD
when installed).  ``"block"``: block shift-invert Lanczos with full
re-orthogonalisation (:func:`spectral_block.krylov_eigsh`), 4 (k < 100) or 8
right-hand sides per solve, all orthogonalisation as matrix-matrix products,
Rayleigh-Ritz on the Lanczos matrix and residuals estimated from the Lanczos
relation (checked explicitly at the end), polished by a shift-invert LOBPCG
when its basis hits the memory cap; faster for many pairs and on large meshes
(docs/benchmarks/eigen.md, docs/benchmarks/docstring_timings.md).  ``"dense"``:
LAPACK on the full matrices, for small meshes (and the only way to get all
``n`` pairs).  ``"auto"`` picks dense for ``n <= 1500`` or ``k >= n - 1``,
block for ``k >= 100`` or ``n >= 100,000`` (with a lumped mass), else arpack.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Literal, cast

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, SolverError
from ..mesh import check_mesh_arrays
from .basis import FORMAT_VERSION, SpectralBasis, mesh_hash
from .eigensolve import eigenpairs

__all__ = ["compute_basis", "residuals", "orthonormality_error", "default_cache_dir"]


def default_cache_dir() -> Path:
    """Return the folder of cached bases.

    Returns
    -------
    Path
        ``$SPECTRAL_RELIEF_CACHE/bases``, or ``~/.cache/spectral_relief/bases``
        when the variable is unset or empty.
    """
    root = os.environ.get("SPECTRAL_RELIEF_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "spectral_relief"
    return base / "bases"



def compute_basis(V, F, k: int, *, laplacian: str = "cotan", sigma: float | None = None,
                  tol: float | None = None, seed: int = 0, backend: str = "auto",
                  method: str = "auto", cache=None, start: "SpectralBasis | None" = None,
                  threads: int | None = 1, maxiter: int | None = None,
                  progress=None) -> SpectralBasis:
    """Compute the lowest ``k`` eigenpairs of the mesh Laplacian.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    k : int
        Number of pairs, ``1 <= k <= n``.
    laplacian : {"cotan", "uniform"}
        Cotangent Laplacian with Voronoi mass, or the graph Laplacian with ``M = I``.
    sigma : float, optional
        Shift (must be negative, so ``L - sigma M`` is positive definite);
        default a tenth of the Weyl estimate of the first non-zero eigenvalue.
    tol : float, optional
        Convergence tolerance: ARPACK's relative Ritz-value tolerance
        (default 1e-10), or the block solver's relative residual
        ``|L phi - lambda M phi| / |lambda M phi|`` (default 1e-8, which puts
        the eigenvalues' relative error near 1e-14).  Ignored by dense.
    seed : int
        Seed of the start vector(s): same input, same output.
    backend : {"auto", "cholmod", "superlu"}
        Sparse factorisation of ``L - sigma M`` (:func:`solve.factorize`).
    method : {"auto", "arpack", "block", "dense"}
        Eigensolver; see the module docstring.
    cache : None, True or path
        ``None``: no cache.  ``True``: :func:`default_cache_dir`.  A path: that
        folder.  The key is the mesh content and every parameter that changes
        the result (not the backend).
    start : SpectralBasis, optional
        Approximate eigenvectors (e.g. a coarse basis prolongated to this
        mesh) used as the block solver's start; ignored by other methods.
    threads : int or None
        BLAS threads during the solve; the factorisation uses every core
        (see :func:`eigenpairs`).
    maxiter : int, optional
        Iteration limit: ARPACK restarts; for the block solver, 8 * maxiter
        is the largest Krylov basis and maxiter the polishing iterations.
    progress : callable, optional
        Called with the name of each stage as it starts (a terminal shows it).

    Returns
    -------
    SpectralBasis

    Raises
    ------
    MeshError
        Invalid mesh.
    ParameterError
        Bad ``k``, ``sigma``, ``laplacian`` or ``method``.
    SolverError
        The eigensolver did not converge (``.partial`` holds a SpectralBasis
        of the pairs that did), or missed eigenvalues that its repair could
        not find (see :mod:`spectral_relief.spectral.completeness`).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.]])
    >>> B = compute_basis(V, [[0, 1, 2], [1, 3, 2]], 2)
    >>> B.eigenvalues.shape, bool(abs(B.eigenvalues[0]) < 1e-9)
    ((2,), True)
    """
    V, F = check_mesh_arrays(V, F)
    n = V.shape[0]
    if laplacian not in ("cotan", "uniform"):
        raise ParameterError(f"laplacian must be 'cotan' or 'uniform', got {laplacian!r}")
    if method not in ("auto", "arpack", "block", "dense"):
        raise ParameterError(f"method must be auto, arpack, block or dense, got {method!r}")
    k = int(k)
    if not 1 <= k <= n:
        raise ParameterError(f"k must be in [1, {n}] (the number of vertices), got {k}")
    if sigma is not None and not (np.isfinite(sigma) and sigma < 0):
        raise ParameterError(f"sigma must be a negative number (L - sigma M must be positive "
                             f"definite), got {sigma}")
    if tol is not None and not (0 < tol < 1):
        raise ParameterError(f"tol must be in (0, 1), got {tol}")

    h = mesh_hash(V, F)
    cache_file = None
    if cache is not None and cache is not False:
        folder = default_cache_dir() if cache is True else Path(cache)
        key = json.dumps({"mesh": h, "k": k, "laplacian": laplacian, "sigma": sigma, "tol": tol,
                          "seed": seed, "method": method, "maxiter": maxiter,
                          "v": FORMAT_VERSION}, sort_keys=True)
        cache_file = folder / f"{hashlib.sha256(key.encode()).hexdigest()[:32]}.npz"
        if cache_file.is_file():
            try:
                basis = SpectralBasis.load(cache_file)
                if basis.mesh_hash == h and basis.k == k:
                    return basis
            except ParameterError:
                pass  # a corrupt cache entry is recomputed and overwritten

    # Unreferenced vertices have no area: leave them out of the eigenproblem
    # (their eigenvector rows and mass are 0; see the module notes).
    from ..meshops.topology import drop_unreferenced, vertex_components
    from ..operators.laplacian import laplacian as _operators

    Vs, Fs, used = drop_unreferenced(V, F)
    if k > Vs.shape[0]:
        raise ParameterError(f"k={k} exceeds the {Vs.shape[0]} vertices used by faces")
    t0 = time.perf_counter()
    L, M = _operators(Vs, Fs, kind=cast(Literal["uniform", "cotan"], laplacian))
    t_ops = time.perf_counter() - t0
    labels = vertex_components(Vs.shape[0], Fs)[1]
    try:
        lam, phi, info = eigenpairs(L, M, k, sigma=sigma, tol=tol, seed=seed, backend=backend,
                                    method=method, labels=labels,
                                    start=None if start is None else start.eigenvectors[used],
                                    threads=threads, maxiter=maxiter, progress=progress)
    except SolverError as exc:
        if isinstance(exc.partial, tuple):  # eigenpairs' partial pairs, as a basis
            lam_p, phi_p, info_p = exc.partial
            partial = SpectralBasis(lam_p, phi_p, M, laplacian, h, info_p)
            raise SolverError(str(exc), partial=partial) from exc
        raise
    info = {**info, "laplacian_seconds": t_ops, "n": n, "k": k,
            "unreferenced_vertices": int(n - Vs.shape[0])}
    if not used.all():
        full = np.zeros((n, k))
        full[used] = phi
        phi = full
        idx = np.flatnonzero(used)
        M = M.tocoo()
        M = sp.csr_matrix((M.data, (idx[M.row], idx[M.col])), shape=(n, n))
    phi = np.ascontiguousarray(phi)
    phi.setflags(write=False)  # hand it over: SpectralBasis keeps read-only arrays uncopied
    basis = SpectralBasis(lam, phi, M, laplacian, h, info)
    if cache_file is not None:
        cache_file.parent.mkdir(parents=True, exist_ok=True)
        basis.save(cache_file)
    return basis



def residuals(basis: SpectralBasis, L) -> np.ndarray:
    """Relative residual of every pair, ``|L phi - lambda M phi| / |lambda M phi|``.

    For zero eigenvalues the denominator uses the smallest non-zero eigenvalue
    of the basis instead of ``lambda`` (a relative residual of a zero pair is
    undefined).

    Parameters
    ----------
    basis : SpectralBasis
    L : (n, n) sparse matrix
        The operator the basis was computed for.

    Returns
    -------
    (k,) float array
    """
    phi = basis.eigenvectors
    lam = basis.eigenvalues
    Mphi = basis.mass @ phi
    R = L @ phi - Mphi * lam
    pos = lam[lam > 1e-12 * max(1.0, float(np.abs(lam).max()))]
    floor = float(pos.min()) if pos.size else 1.0
    return np.linalg.norm(R, axis=0) / (np.maximum(np.abs(lam), floor)
                                        * np.linalg.norm(Mphi, axis=0))



def orthonormality_error(basis: SpectralBasis) -> float:
    """Measure how far the basis is from M-orthonormal: ``max |Phi^T M Phi - I|``.

    Parameters
    ----------
    basis : SpectralBasis

    Returns
    -------
    float
    """
    phi = basis.eigenvectors
    G = phi.T @ (basis.mass @ phi)
    return float(np.abs(G - np.eye(G.shape[0])).max())
