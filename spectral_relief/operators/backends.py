"""Sparse direct factorisations of symmetric matrices behind one small interface.

Two backends:

* ``"cholmod"`` -- CHOLMOD through scikit-sparse (optional; ``scikit-sparse<0.5``
  on Debian 12, which needs ``libsuitesparse-dev``).  AMD ordering, supernodal
  ``L L^T``.  When the matrix is not positive definite (a shifted Laplacian
  ``L + sigma M`` with a small negative ``sigma``, as an eigensolver's
  shift-invert operator uses), the factorisation is redone as a simplicial
  ``L D L^T`` without pivoting, which CHOLMOD computes for symmetric indefinite
  matrices whose leading minors are non-singular.  ``Factor.method`` says which.
* ``"superlu"`` -- scipy's SuperLU, called the way that suits symmetric matrices:
  ``SymmetricMode``, minimum-degree ordering on ``A^T + A``, and
  ``diag_pivot_thresh=0`` (no partial pivoting, so the symmetric ordering is
  kept).  DESIGN.md 11: 0.19 s instead of 49 s on the bunny's Laplacian.  The
  same options factor symmetric indefinite matrices (``Factor.method`` is
  ``"lu"`` either way).

``"auto"`` picks CHOLMOD when it imports, else SuperLU.
"""

from __future__ import annotations

import contextlib
import warnings

import numpy as np
import scipy.sparse as sp

from ..errors import DependencyError, ParameterError, SolverError

__all__ = ["Factor", "factorize", "available_backends", "inertia"]

_BACKENDS = ("cholmod", "superlu")


def _cholmod():
    try:
        from sksparse import cholmod  # noqa: PLC0415
    except ImportError:
        return None
    return cholmod


def available_backends() -> list[str]:
    """Backends that work in this environment, fastest first.

    Returns
    -------
    list of str
        A subset of ``["cholmod", "superlu"]``; SuperLU (scipy) is always there.
    """
    out = []
    if _cholmod() is not None:
        out.append("cholmod")
    out.append("superlu")
    return out


class Factor:
    """A factorisation of a sparse symmetric matrix ``A``, for many solves.

    Made by :func:`factorize`.  It caches the numeric factor (CHOLMOD's also
    holds its symbolic analysis and fill-reducing permutation); each
    :meth:`solve` is two triangular solves, no refactoring.

    Attributes
    ----------
    backend : str
        ``"cholmod"`` or ``"superlu"``.
    method : str
        ``"cholesky"`` (CHOLMOD ``L L^T``), ``"ldl"`` (CHOLMOD ``L D L^T``,
        used when ``A`` is not positive definite) or ``"lu"`` (SuperLU).
    shape : tuple of int
        ``(n, n)``.
    """

    __slots__ = ("backend", "method", "shape", "_solve", "_native")

    def __init__(self, backend: str, method: str, n: int, solve, native):
        self.backend = backend
        self.method = method
        self.shape = (n, n)
        self._solve = solve
        self._native = native

    def solve(self, B) -> np.ndarray:
        """Solve ``A X = B``.

        Parameters
        ----------
        B : (n,) or (n, k) float array

        Returns
        -------
        X : ndarray, same shape as ``B``, float64

        Raises
        ------
        ParameterError
            When ``B`` has the wrong number of rows.
        """
        B = np.asarray(B, dtype=np.float64)
        if B.ndim not in (1, 2) or B.shape[0] != self.shape[0]:
            raise ParameterError(f"Factor.solve: right-hand side has shape {B.shape}, "
                                 f"expected ({self.shape[0]},) or ({self.shape[0]}, k)")
        if B.ndim == 2 and B.shape[1] == 0:
            return np.zeros_like(B)
        return np.asarray(self._solve(B), dtype=np.float64).reshape(B.shape)

    __call__ = solve

    def refactor(self, A) -> "Factor":
        """Factor a new matrix with the same sparsity pattern, reusing what can be reused.

        CHOLMOD reuses its symbolic analysis (ordering and supernodes), which
        roughly halves the cost (DESIGN.md 11); SuperLU factors from scratch.
        Useful for a new shift ``sigma`` or new soft weights.  Returns a new
        :class:`Factor`; this one stays valid.

        Parameters
        ----------
        A : (n, n) sparse matrix
            Same shape and pattern as the matrix this factor was made from.

        Returns
        -------
        Factor
            CHOLMOD's Cholesky refactored, or, when ``A`` is not positive
            definite, a fresh CHOLMOD factorisation (LDL^T); SuperLU and LDL^T
            factors are factored again by :func:`factorize` on this backend.

        Raises
        ------
        ParameterError
            When ``A``'s shape differs from this factor's.
        SolverError
            When the backend cannot factor ``A``.
        """
        A = _as_csc(A)
        if A.shape != self.shape:
            raise ParameterError(
                f"Factor.refactor: A has shape {A.shape}, this factor is {self.shape}")
        if self.backend == "cholmod" and self.method == "cholesky":
            cholmod = _cholmod()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", cholmod.CholmodTypeConversionWarning)
                try:
                    f = self._native.cholesky(A)
                except cholmod.CholmodNotPositiveDefiniteError:
                    return _factor_cholmod(A)
                except cholmod.CholmodError as exc:
                    raise SolverError(f"CHOLMOD could not factor the {A.shape[0]} x {A.shape[0]} "
                                      f"matrix: {exc}") from exc
            return Factor("cholmod", "cholesky", A.shape[0], f.solve_A, f)
        return factorize(A, backend=self.backend)

    @property
    def native(self):
        """The backend's own factor object (sksparse ``Factor`` or scipy ``SuperLU``)."""
        return self._native

    def __repr__(self) -> str:
        return f"<Factor {self.backend}/{self.method} {self.shape[0]}x{self.shape[1]}>"


def _as_csc(A) -> sp.csc_matrix:
    if not sp.issparse(A):
        A = sp.csc_matrix(np.asarray(A, dtype=np.float64))
    A = sp.csc_matrix(A, dtype=np.float64)
    if not A.has_canonical_format:
        A = A.copy()  # never change the caller's matrix
        A.sum_duplicates()
    return A


def _limits(threads: int | None):
    if threads is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits  # noqa: PLC0415

    return threadpool_limits(limits=int(threads))


def _factor_cholmod(A: sp.csc_matrix) -> Factor:
    cholmod = _cholmod()
    n = A.shape[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cholmod.CholmodTypeConversionWarning)
        try:
            # Supernodal forces L L^T, so a matrix that is not positive definite
            # is detected here (CHOLMOD's "auto" may pick a simplicial LDL^T).
            f = cholmod.cholesky(A, mode="supernodal", ordering_method="amd")
            method = "cholesky"
        except cholmod.CholmodNotPositiveDefiniteError as not_pd:
            # Indefinite (shifted) matrix: simplicial LDL^T, no pivoting.
            try:
                f = cholmod.cholesky(A, mode="simplicial", ordering_method="amd")
            except cholmod.CholmodError as exc:
                raise SolverError(f"CHOLMOD could not factor the {n} x {n} matrix: {exc}") from exc
            d = f.D()
            if not np.all(np.isfinite(d)) or np.any(d == 0):
                raise SolverError(f"the {n} x {n} matrix is singular (a zero pivot in its "
                                  "L D L^T factorisation)") from not_pd
            method = "ldl"
        except cholmod.CholmodError as exc:
            raise SolverError(f"CHOLMOD could not factor the {n} x {n} matrix: {exc}") from exc
    return Factor("cholmod", method, n, f.solve_A, f)


def _factor_superlu(A: sp.csc_matrix) -> Factor:
    from scipy.sparse.linalg import splu  # noqa: PLC0415

    n = A.shape[0]
    try:
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options=dict(SymmetricMode=True))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise SolverError(f"SuperLU could not factor the {n} x {n} matrix: {exc}") from exc
    return Factor("superlu", "lu", n, lu.solve, lu)


def factorize(A, *, backend: str = "auto", threads: int | None = None) -> Factor:
    """Factor a sparse symmetric matrix once, for repeated solves.

    Parameters
    ----------
    A : (n, n) sparse matrix
        Symmetric; positive definite, or indefinite with non-singular leading
        minors (a Laplacian shifted by a small negative multiple of the mass
        matrix).  Only its values are used, in CSC form.
    backend : {"auto", "cholmod", "superlu"}
        ``"auto"``: CHOLMOD when scikit-sparse is installed, else SuperLU.
    threads : int, optional
        Limit BLAS/OpenMP thread pools to this many threads while factoring
        (threadpoolctl); default: leave them as they are.

    Returns
    -------
    Factor

    Raises
    ------
    ParameterError
        For a non-square matrix or an unknown backend.
    DependencyError
        When ``backend="cholmod"`` and scikit-sparse is not installed.
    SolverError
        When the matrix is singular or the backend fails.

    Examples
    --------
    >>> import scipy.sparse as sp, numpy as np
    >>> f = factorize(sp.identity(3, format="csc") * 2.0, backend="superlu")
    >>> f.solve(np.ones(3))
    array([0.5, 0.5, 0.5])
    """
    if backend not in ("auto",) + _BACKENDS:
        raise ParameterError(
            f"factorize: backend must be one of 'auto', 'cholmod', 'superlu', got {backend!r}")
    if not sp.issparse(A):
        A = sp.csc_matrix(np.asarray(A, dtype=np.float64))
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ParameterError(f"factorize: A must be square, got shape {A.shape}")
    if backend == "auto":
        backend = available_backends()[0]
    if backend == "cholmod" and _cholmod() is None:
        raise DependencyError("backend 'cholmod' needs scikit-sparse (pip install "
                              "'scikit-sparse<0.5'; on Debian it needs apt-get install "
                              "libsuitesparse-dev)")
    A = _as_csc(A)
    if A.shape[0] == 0:
        return Factor(backend, "empty", 0, lambda B: np.zeros_like(B), None)
    with _limits(threads):
        if backend == "cholmod":
            return _factor_cholmod(A)
        return _factor_superlu(A)


def inertia(A, *, backend: str = "auto") -> int:
    """Count the negative eigenvalues of a sparse symmetric matrix (Sylvester's law).

    ``A = P^T L D L^T P`` has as many negative eigenvalues as ``D`` has
    negative entries.  For a pencil, ``inertia(L - s M)`` with ``M`` positive
    definite is the number of eigenvalues of ``L x = lambda M x`` below ``s``,
    however they cluster: the check an eigensolver cannot fool.  The
    factorisation has no pivoting (CHOLMOD's simplicial ``L D L^T``, or
    SuperLU with a symmetric ordering and the diagonal as pivot), so it is
    exact for shifts that stay clear of an eigenvalue; a shift on an
    eigenvalue gives a zero pivot.

    Parameters
    ----------
    A : (n, n) sparse matrix
        Symmetric, with non-singular leading minors in the fill-reducing order.
    backend : {"auto", "cholmod", "superlu"}
        As in :func:`factorize`.

    Returns
    -------
    int

    Raises
    ------
    SolverError
        When a pivot is zero or not finite (``A`` singular, or a shift that
        hits an eigenvalue: move it).

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> inertia(sp.diags([2.0, -1.0, 3.0, -0.5]), backend="superlu")
    2
    """
    if backend not in ("auto",) + _BACKENDS:
        raise ParameterError("inertia: backend must be one of 'auto', 'cholmod', 'superlu', "
                             f"got {backend!r}")
    A = _as_csc(A)
    n = A.shape[0]
    if backend == "auto":
        backend = available_backends()[0]
    if backend == "cholmod":
        cholmod = _cholmod()
        if cholmod is None:
            raise DependencyError("backend 'cholmod' needs scikit-sparse "
                                  "(pip install 'scikit-sparse<0.5')")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", cholmod.CholmodTypeConversionWarning)
            try:
                # Simplicial mode factors L D L^T (supernodal would insist on L L^T).
                d = cholmod.cholesky(A, mode="simplicial", ordering_method="amd").D()
            except cholmod.CholmodError as exc:
                raise SolverError(f"CHOLMOD could not factor the {n} x {n} matrix for its "
                                  f"inertia: {exc}") from exc
    else:
        from scipy.sparse.linalg import splu  # noqa: PLC0415

        try:
            lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options=dict(SymmetricMode=True))
        except RuntimeError as exc:
            raise SolverError(f"SuperLU could not factor the {n} x {n} matrix: {exc}") from exc
        if not np.array_equal(lu.perm_r, lu.perm_c):  # a row pivot breaks the congruence
            raise SolverError(f"SuperLU pivoted off the diagonal of the {n} x {n} matrix; "
                              "its inertia is unknown (use backend='cholmod')")
        d = lu.U.diagonal()  # U = D L^T in the symmetric order
    if not np.all(np.isfinite(d)) or np.any(d == 0):
        raise SolverError(f"the {n} x {n} matrix is singular or the shift hits an eigenvalue "
                          "(a zero pivot in L D L^T); move the shift")
    return int(np.count_nonzero(d < 0))
