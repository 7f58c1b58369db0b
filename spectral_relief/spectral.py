"""Laplacian eigenbasis of a mesh: computation, caching, projection.

The basis solves the generalised eigenproblem ``L phi = lambda M phi``
(DESIGN.md section 3 and 5): ``L`` positive semi-definite (cotangent or
uniform), ``M`` the lumped mass matrix (identity for the uniform Laplacian),
eigenvalues ascending from 0, eigenvectors M-orthonormal
(``Phi^T M Phi = I``).  Projection uses the mass-matrix inner product,
``X = Phi^T M V``, never the plain transpose.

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
``sigma``, with ``OPinv`` from :func:`spectral_relief.solve.factorize` (CHOLMOD
when installed).  ``"block"``: block shift-invert Lanczos with full
re-orthogonalisation (:func:`spectral_block.krylov_eigsh`), 4 (k < 100) or 8
right-hand sides per solve, all orthogonalisation as matrix-matrix products,
Rayleigh-Ritz on the Lanczos matrix and residuals estimated from the Lanczos
relation (checked explicitly at the end), polished by a shift-invert LOBPCG
when its basis hits the memory cap; faster for many pairs and on large meshes
(556k-vertex bunny: k = 50 in 17.1 s, k = 200 in 57.1 s in docs/benchmarks/eigen.md;
ARPACK with the same CHOLMOD factor took 30.3-30.9 s at k = 50 in an earlier run).  ``"dense"``:
LAPACK on the full matrices, for small meshes (and the only way to get all
``n`` pairs).  ``"auto"`` picks dense for ``n <= 1500`` or ``k >= n - 1``,
block for ``k >= 100`` or ``n >= 100,000`` (with a lumped mass), else arpack.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ._validate import check_mesh_arrays
from .errors import ParameterError, SolverError

__all__ = [
    "SpectralBasis",
    "compute_basis",
    "eigenpairs",
    "residuals",
    "default_cache_dir",
    "mesh_hash",
]

_FORMAT_VERSION = 1
_DENSE_MAX_N = 1500
_BLOCK_MIN_N = 100_000  # from here on the block method beat ARPACK at every k measured


def mesh_hash(V: np.ndarray, F: np.ndarray) -> str:
    """SHA-256 of the mesh content, the same value as :meth:`Mesh.content_hash`."""
    from .mesh import Mesh

    return Mesh(V, F).content_hash()


def _frozen(a) -> np.ndarray:
    """A read-only float64 array: read-only input is kept as it is (views of a
    basis share its memory), anything writable is copied first, so a basis
    never aliases an array its caller can still change."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.flags.writeable:
        arr = arr.copy()
        arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class SpectralBasis:
    """The lowest ``k`` eigenpairs of ``L phi = lambda M phi`` on one mesh.

    Built once (costly), used many times: projection, reconstruction,
    filtering, reduced solves.  Arrays are read-only.

    Attributes
    ----------
    eigenvalues : (k,) float array
        Ascending, ``>= 0`` up to round-off.
    eigenvectors : (n, k) float array
        M-orthonormal columns (``Phi^T M Phi = I``), canonical signs.
    mass : (n, n) sparse matrix
        The mass matrix used (identity for the uniform Laplacian).
    laplacian_kind : str
        ``"cotan"`` or ``"uniform"``.
    mesh_hash : str
        SHA-256 of the mesh content (:meth:`Mesh.content_hash`).
    info : dict
        How the basis was computed (method, sigma, tol, seed, seconds, ...).
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    mass: sp.spmatrix
    laplacian_kind: str
    mesh_hash: str
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        lam = _frozen(self.eigenvalues).reshape(-1)
        phi = _frozen(self.eigenvectors)
        if phi.ndim != 2 or phi.shape[1] != lam.size:
            raise ParameterError(
                f"eigenvectors must have shape (n, {lam.size}), got {phi.shape}")
        mass = sp.csr_matrix(self.mass)
        if mass.shape != (phi.shape[0], phi.shape[0]):
            raise ParameterError(f"mass must be ({phi.shape[0]}, {phi.shape[0]}), got {mass.shape}")
        lam.setflags(write=False)
        phi.setflags(write=False)
        object.__setattr__(self, "eigenvalues", lam)
        object.__setattr__(self, "eigenvectors", phi)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "info", dict(self.info))

    # -- sizes -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of vertices."""
        return int(self.eigenvectors.shape[0])

    @property
    def k(self) -> int:
        """Number of eigenpairs."""
        return int(self.eigenvalues.size)

    def __repr__(self) -> str:
        return (f"<SpectralBasis {self.laplacian_kind}: {self.k} pairs on {self.n} vertices, "
                f"lambda in [{self.eigenvalues[0]:.4g}, {self.eigenvalues[-1]:.4g}]>")

    # -- projection --------------------------------------------------------
    def project(self, X) -> np.ndarray:
        """Spectral coefficients ``Phi^T M X`` of a per-vertex signal.

        Parameters
        ----------
        X : (n,) or (n, d) float array
            Coordinates or any per-vertex signal.

        Returns
        -------
        (k,) or (k, d) float array
        """
        X = self._signal(X)
        return self.eigenvectors.T @ (self.mass @ X)

    def reconstruct(self, coeffs) -> np.ndarray:
        """Signal ``Phi @ coeffs`` from spectral coefficients.

        Parameters
        ----------
        coeffs : (j,) or (j, d) float array, j <= k
            The first ``j`` coefficients (missing ones count as zero).
        """
        c = np.asarray(coeffs, dtype=np.float64)
        j = c.shape[0]
        if j > self.k:
            raise ParameterError(f"coeffs has {j} rows but the basis has only {self.k} pairs")
        return self.eigenvectors[:, :j] @ c

    def energy_spectrum(self, X) -> np.ndarray:
        """Energy per frequency and coordinate: squared coefficients ``(Phi^T M X)**2``.

        Returns
        -------
        (k,) or (k, d) float array
            Summed over frequencies this is the M-norm of the part of ``X``
            that the basis holds (Parseval).
        """
        return self.project(X) ** 2

    def truncate(self, m: int) -> "SpectralBasis":
        """The basis of the lowest ``m`` pairs (a view, no copy of the mass)."""
        if not 1 <= m <= self.k:
            raise ParameterError(f"m must be in [1, {self.k}], got {m}")
        return SpectralBasis(self.eigenvalues[:m], self.eigenvectors[:, :m], self.mass,
                             self.laplacian_kind, self.mesh_hash, {**self.info, "truncated_from": self.k})

    def _signal(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.shape[0] != self.n:
            raise ParameterError(f"signal has {X.shape[0]} rows but the mesh has {self.n} vertices")
        if not np.all(np.isfinite(X)):
            raise ParameterError("signal has NaN or infinite values")
        return X

    # -- files ---------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the basis to a ``.npz`` file atomically; returns the path."""
        from .io import atomic_path

        path = Path(path)
        mass = self.mass.tocsr()
        meta = {"format": _FORMAT_VERSION, "laplacian_kind": self.laplacian_kind,
                "mesh_hash": self.mesh_hash, "info": _jsonable(self.info)}
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, eigenvalues=self.eigenvalues, eigenvectors=self.eigenvectors,
                         mass_data=mass.data, mass_indices=mass.indices, mass_indptr=mass.indptr,
                         meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        return path

    @classmethod
    def load(cls, path) -> "SpectralBasis":
        """Read a basis written by :meth:`save`.

        Raises
        ------
        ParameterError
            When the file is missing, unreadable or not a basis file.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["meta"]).decode())
                lam = z["eigenvalues"]
                phi = z["eigenvectors"]
                n = phi.shape[0]
                mass = sp.csr_matrix((z["mass_data"], z["mass_indices"], z["mass_indptr"]), shape=(n, n))
            if meta.get("format") != _FORMAT_VERSION:
                raise ParameterError(f"{path}: basis format {meta.get('format')} is not supported "
                                     f"(expected {_FORMAT_VERSION}); recompute it")
            return cls(lam, phi, mass, meta["laplacian_kind"], meta["mesh_hash"], meta.get("info", {}))
        except ParameterError:
            raise
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ParameterError(f"{path}: not a readable spectral basis file ({exc})") from exc


def _jsonable(obj):
    """``info`` as JSON types (numpy scalars become Python numbers)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


# ---------------------------------------------------------------------------
# Computing a basis


def default_cache_dir() -> Path:
    """``$SPECTRAL_RELIEF_CACHE/bases`` or ``~/.cache/spectral_relief/bases``."""
    root = os.environ.get("SPECTRAL_RELIEF_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "spectral_relief"
    return base / "bases"


def _default_sigma(M: sp.spmatrix) -> float:
    # Weyl's law: lambda_j ~ 4 pi j / area.  A shift a tenth of the first
    # non-zero eigenvalue below 0 keeps L - sigma M positive definite and
    # well conditioned while staying close to the wanted end of the spectrum.
    area = float(M.diagonal().sum())
    return -0.1 * 4.0 * np.pi / area


def compute_basis(V, F, k: int, *, laplacian: str = "cotan", sigma: float | None = None,
                  tol: float | None = None, seed: int = 0, backend: str = "auto",
                  method: str = "auto", cache=None, start: "SpectralBasis | None" = None,
                  threads: int | None = 1, maxiter: int | None = None) -> SpectralBasis:
    """The lowest ``k`` eigenpairs of the mesh Laplacian.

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
        The eigensolver did not converge; ``.partial`` holds a SpectralBasis
        of the pairs that did.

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
                          "v": _FORMAT_VERSION}, sort_keys=True)
        cache_file = folder / f"{hashlib.sha256(key.encode()).hexdigest()[:32]}.npz"
        if cache_file.is_file():
            try:
                basis = SpectralBasis.load(cache_file)
                if basis.mesh_hash == h and basis.k == k:
                    return basis
            except ParameterError:
                pass  # a corrupt cache entry is recomputed and overwritten

    from .laplacian import laplacian as _operators

    # Unreferenced vertices have no area: leave them out of the eigenproblem
    # (their eigenvector rows and mass are 0; see the module notes).
    from .topology import drop_unreferenced, vertex_components

    Vs, Fs, used = drop_unreferenced(V, F)
    if k > Vs.shape[0]:
        raise ParameterError(f"k={k} exceeds the {Vs.shape[0]} vertices used by faces")
    t0 = time.perf_counter()
    L, M = _operators(Vs, Fs, kind=laplacian)
    t_ops = time.perf_counter() - t0
    labels = vertex_components(Vs.shape[0], Fs)[1]
    lam, phi, info = eigenpairs(L, M, k, sigma=sigma, tol=tol, seed=seed, backend=backend,
                                method=method, labels=labels,
                                start=None if start is None else start.eigenvectors[used],
                                threads=threads, maxiter=maxiter)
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


def eigenpairs(L, M, k: int, *, sigma: float | None = None, tol: float | None = None, seed: int = 0,
               backend: str = "auto", method: str = "auto", labels: np.ndarray | None = None,
               start: np.ndarray | None = None, threads: int | None = 1,
               maxiter: int | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Lowest ``k`` eigenpairs of ``L x = lambda M x`` for given operators.

    The work horse of :func:`compute_basis`, usable with any symmetric
    positive semi-definite ``L`` and positive definite ``M``.

    Parameters
    ----------
    L, M : (n, n) sparse matrices
    k : int
    labels : (n,) int array, optional
        Connected-component label per vertex; when given, the null space is
        replaced by normalised component indicators (see module notes).
    start : (n, j) float array, optional
        Start vectors for the block method.
    threads : int or None
        BLAS/OpenMP threads during the solve (threadpoolctl); ``None`` leaves
        the libraries' defaults.  One thread by default: numpy's OpenBLAS and
        CHOLMOD's BLAS each start their own pool, and on 2 shared cores they
        fight (a 2562 x 46 block update ran 45x slower with default threads).
        The factorisation before the solve runs alone and uses every core
        this process may use (at least ``threads``; ``OPENBLAS_NUM_THREADS``,
        ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` cap it); with ``None`` it
        too keeps the libraries' defaults.

    Returns
    -------
    eigenvalues : (k,) float array
    eigenvectors : (n, k) float array
    info : dict
    """
    from threadpoolctl import threadpool_limits

    L = sp.csr_matrix(L, dtype=np.float64)
    M = sp.csr_matrix(M, dtype=np.float64)
    n = L.shape[0]
    if sigma is None:
        sigma = _default_sigma(M)
    if method == "auto":
        if n <= _DENSE_MAX_N or k >= n - 1:
            method = "dense"
        elif (k >= 100 or n >= _BLOCK_MIN_N) and _is_diagonal(M):
            method = "block"
        else:
            method = "arpack"
    if method in ("arpack", "block") and k >= n - 1:
        raise ParameterError(f"method {method!r} needs k < n - 1 (got k={k}, n={n}); use method='dense'")
    if method == "block" and not _is_diagonal(M):
        raise ParameterError("method 'block' needs a diagonal (lumped) mass matrix")
    if tol is None:
        tol = 1e-8 if method == "block" else 1e-10
    info: dict = {"method": method, "sigma": float(sigma), "tol": tol, "seed": seed}
    t0 = time.perf_counter()
    if method == "dense":
        import scipy.linalg

        if n > 20000:
            raise ParameterError(f"method 'dense' on {n} vertices would need {8 * n * n / 2**30:.0f} GiB")
        with threadpool_limits(limits=threads):
            lam, phi = scipy.linalg.eigh(L.toarray(), M.toarray(), subset_by_index=[0, k - 1])
        info["backend"] = "lapack"
    else:
        from .solve import factorize

        A = (L - sigma * M).tocsc()
        t1 = time.perf_counter()
        # The factorisation alone runs on every core (nothing else runs then):
        # 1.9-2.0 s instead of 2.9 s at 556k vertices on 2 cores.  The solver
        # after it keeps `threads`: on 2 cores the BLAS pools of numpy and
        # CHOLMOD fight (DESIGN.md section 11: 25 s vs 15 s at 134k vertices).
        with threadpool_limits(limits=_factor_threads(threads)):
            fac = factorize(A, backend=backend)
        info["backend"] = fac.backend
        info["factor_seconds"] = time.perf_counter() - t1
        with threadpool_limits(limits=threads):
            if method == "arpack":
                lam, phi = _arpack(L, M, k, sigma, fac, tol, seed, labels, info, maxiter)
            else:
                lam, phi = _block(L, M, k, sigma, fac, tol, seed, labels, info, maxiter, start)
    info["eig_seconds"] = time.perf_counter() - t0
    lam, phi = _finish(L, M, lam, phi, labels, seed)
    return lam, phi, info


def _factor_threads(threads: int | None) -> int | None:
    """BLAS threads for the one-off factorisation: the cores this process may
    use (its CPU affinity, as the BLAS library's own default), unless
    ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` caps
    them (as Dask does for its workers); never fewer than ``threads``."""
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
    from .spectral_block import block_eigsh, krylov_eigsh

    rtol = tol
    mdiag = M.diagonal()
    if start is None:
        max_dim = None if maxiter is None else 8 * maxiter
        locked = None
        if labels is not None:
            # the null space is known exactly: one indicator per component
            locked = _indicators(labels, mdiag, k)
        lam, phi, binfo = krylov_eigsh(L, mdiag, k, sigma=sigma, solve=fac.solve, tol=rtol, seed=seed,
                                       max_dim=max_dim, locked=locked)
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
                          "loosen tol", partial=SpectralBasis(lam[:nc], phi[:, :nc], M, "unknown", "", info))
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
                          "raise tol or lower k", partial=SpectralBasis(lam, phi, M, "unknown", "", info)) from exc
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


def residuals(basis: SpectralBasis, L) -> np.ndarray:
    """Relative residual of every pair, ``|L phi - lambda M phi| / |lambda M phi|``.

    For zero eigenvalues the denominator uses the smallest non-zero eigenvalue
    of the basis instead of ``lambda`` (a relative residual of a zero pair is
    undefined).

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
    return np.linalg.norm(R, axis=0) / (np.maximum(np.abs(lam), floor) * np.linalg.norm(Mphi, axis=0))


def orthonormality_error(basis: SpectralBasis) -> float:
    """``max |Phi^T M Phi - I|``."""
    phi = basis.eigenvectors
    G = phi.T @ (basis.mass @ phi)
    return float(np.abs(G - np.eye(G.shape[0])).max())
