"""Constrained reconstruction from differential coordinates (DESIGN.md 4.6).

Given a Laplacian ``L`` (uniform or cotangent, PSD), a set of constrained
vertices ``C`` and differential coordinates ``delta``, find ``X``:

* **hard** (default): ``X_C = targets`` exactly and
  ``L_ff X_f = delta_f - L_fC X_C`` on the free vertices (symmetric positive
  definite when every connected component has a constraint);
* **soft**: minimise ``|L X - delta|^2 + sum_i w_i^2 |X_i - target_i|^2``
  (the seed's energy) through its normal equations
  ``(L^T L + S^T W^2 S) X = L^T delta + S^T W^2 targets``.

:class:`ConstrainedSolver` factors once and then solves for any number of
right-hand sides (x, y, z together) and any new target values.  The sparse
direct backends (:func:`factorize`, :class:`Factor`, :func:`available_backends`)
live in :mod:`spectral_relief.operators.backends` and are re-exported here.

Pseudo-edges (DESIGN.md 4.7)
----------------------------
A scene of several parts can be held together by weak springs between chosen
vertex pairs ``(i, j)`` (for example the closest vertices of neighbouring
components).  Each adds ``omega^2 |(x_i - x_j) - o_ij|^2`` to the energy, with
``o_ij`` the offset to keep (typically ``v_i - v_j`` of the input), given at
solve time.  In hard mode this adds the weighted graph Laplacian ``P`` of the
pseudo-edges to ``L`` (the hard system is the stationarity condition of
``X^T L X / 2 - X^T delta``, so ``P`` and ``B^T Omega^2 o`` enter it the same
way); in soft mode ``P`` is added to the normal matrix.  Components joined by
pseudo-edges count as one for the constraint check.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import ParameterError, SolverError
from .backends import Factor, available_backends, factorize

__all__ = ["ConstrainedSolver", "Factor", "factorize", "available_backends"]


def _as_index_array(idx, n: int, what: str) -> np.ndarray:
    a = np.asarray(idx)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.size == 0:
        a = a.astype(np.int64).reshape(0)
    if a.dtype.kind == "b":
        if a.shape != (n,):
            raise ParameterError(f"{what}: a boolean mask must have shape ({n},), got {a.shape}")
        return np.flatnonzero(a).astype(np.int64)
    if a.dtype.kind not in "iu":
        raise ParameterError(f"{what}: indices must be integers, got dtype {a.dtype}")
    if a.ndim != 1:
        raise ParameterError(f"{what}: indices must be one-dimensional, got shape {a.shape}")
    a = a.astype(np.int64)
    if a.size and (a.min() < 0 or a.max() >= n):
        bad = a[(a < 0) | (a >= n)][0]
        raise ParameterError(f"{what}: index {bad} is out of range for {n} vertices")
    return a


def _pseudo_laplacian(n: int, E: np.ndarray, w2: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Incidence ``B`` (p, n) (+1 at i, -1 at j) and ``P = B^T diag(w2) B``."""
    p = E.shape[0]
    rows = np.repeat(np.arange(p), 2)
    B = sp.csr_matrix((np.tile([1.0, -1.0], p), (rows, E.reshape(-1))), shape=(p, n))
    P = sp.csr_matrix(B.T @ sp.diags(w2) @ B)
    return B, P


def _split(K: sp.csr_matrix, free: np.ndarray, C: np.ndarray
           ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Blocks ``K_ff`` and ``K_fC`` (columns in the order of ``C``) of a CSR matrix.

    One masked pass over the entries; measured ~10x faster than scipy's fancy
    indexing ``K[free][:, free]`` at 0.5M vertices.
    """
    n = K.shape[0]
    is_free = np.zeros(n, dtype=bool)
    is_free[free] = True
    new = np.full(n, -1, dtype=np.int64)
    new[free] = np.arange(free.size)
    pos = np.full(n, -1, dtype=np.int64)
    pos[C] = np.arange(C.size)
    rows = np.repeat(np.arange(n), np.diff(K.indptr))
    keep_row = is_free[rows]
    col_free = is_free[K.indices]

    def block(mask, colmap, ncols):
        r = new[rows[mask]]
        indptr = np.zeros(free.size + 1, dtype=np.int64)
        np.cumsum(np.bincount(r, minlength=free.size), out=indptr[1:])
        # Rows stay in order (the mask keeps CSR order), so r is sorted.
        M = sp.csr_matrix((K.data[mask], colmap[K.indices[mask]], indptr), shape=(free.size, ncols))
        return M

    return block(keep_row & col_free, new, free.size), block(keep_row & ~col_free, pos, C.size)


class ConstrainedSolver:
    """Prefactored constrained reconstruction ``L X ~ delta`` with fixed vertices.

    Parameters
    ----------
    L : (n, n) sparse matrix
        Symmetric positive semi-definite Laplacian (:mod:`spectral_relief.operators.laplacian`).
    constrained : (c,) int array or (n,) bool mask
        Constrained vertices, without repeats.
    mode : {"hard", "soft"}
        ``"hard"`` (default): constrained rows equal their targets exactly.
        ``"soft"``: least squares with weight ``weight`` on the constraints.
    weight : float or (c,) float array
        Soft-constraint weights ``w`` (positive); ignored in hard mode.
    backend : {"auto", "cholmod", "superlu"}
        Sparse direct backend (:func:`factorize`).
    pseudo_edges : (p, 2) int array, optional
        Vertex pairs joined by weak springs (see the module notes).
    pseudo_weight : float or (p,) float array
        Spring weights ``omega`` (positive).
    threads : int, optional
        Thread limit while factoring (see :func:`factorize`).

    Raises
    ------
    ParameterError
        Bad indices or weights, or connected components of ``L`` (with the
        pseudo-edges) without any constrained vertex; the message names how
        many and their sizes.
    SolverError
        When the factorisation fails.

    Notes
    -----
    Caches the factor of the reduced (hard) or normal (soft) matrix and the
    coupling block ``L_fC`` (hard) or ``S^T W^2`` (soft); nothing depends on the
    targets, so :meth:`solve` with new targets costs two triangular solves per
    column.

    Examples
    --------
    >>> import numpy as np
    >>> from spectral_relief.operators.laplacian import uniform_laplacian
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> L = uniform_laplacian(V, F)
    >>> s = ConstrainedSolver(L, [0, 3])
    >>> np.allclose(s.solve(L @ V, V[[0, 3]]), V)
    True
    """

    def __init__(self, L, constrained, *, mode: Literal["hard", "soft"] = "hard",
                 weight=1.0, backend: str = "auto", pseudo_edges=None, pseudo_weight=1.0,
                 threads: int | None = None):
        if not sp.issparse(L) or L.ndim != 2 or L.shape[0] != L.shape[1]:
            raise ParameterError(f"ConstrainedSolver: L must be a square sparse matrix, got "
                                 f"{type(L).__name__} of shape {getattr(L, 'shape', None)}")
        if mode not in ("hard", "soft"):
            raise ParameterError(f"ConstrainedSolver: mode must be 'hard' or 'soft', got {mode!r}")
        L = sp.csr_matrix(L, dtype=np.float64)
        n = L.shape[0]
        C = _as_index_array(constrained, n, "ConstrainedSolver: constrained")
        if np.unique(C).size != C.size:
            raise ParameterError("ConstrainedSolver: constrained vertices repeat; give each once")
        c = C.size
        try:
            w = np.broadcast_to(np.asarray(weight, dtype=np.float64), (c,)).copy()
        except ValueError as exc:
            raise ParameterError(f"ConstrainedSolver: weight must be a number or one per "
                                 f"constrained vertex ({c}), got shape {np.shape(weight)}") from exc
        if mode == "soft" and (not np.all(np.isfinite(w)) or np.any(w <= 0)):
            raise ParameterError("ConstrainedSolver: soft weights must be positive and finite")

        # Pseudo-edges: a weighted graph Laplacian P added to the system.
        self._B = None
        P = None
        if pseudo_edges is not None:
            E = np.asarray(pseudo_edges)
            if E.size == 0:
                E = np.zeros((0, 2), np.int64)
            if E.ndim != 2 or E.shape[1] != 2 or E.dtype.kind not in "iu":
                raise ParameterError("ConstrainedSolver: pseudo_edges must be a (p, 2) int array, "
                                     f"got shape {E.shape}, dtype {E.dtype}")
            E = E.astype(np.int64)
            _as_index_array(E.reshape(-1), n, "ConstrainedSolver: pseudo_edges")
            if np.any(E[:, 0] == E[:, 1]):
                raise ParameterError("ConstrainedSolver: a pseudo-edge joins a vertex to itself")
            try:
                om = np.broadcast_to(np.asarray(pseudo_weight, dtype=np.float64),
                                     (E.shape[0],)).copy()
            except ValueError as exc:
                raise ParameterError("ConstrainedSolver: pseudo_weight must be a number or one per "
                                     f"pseudo-edge ({E.shape[0]})") from exc
            if not np.all(np.isfinite(om)) or np.any(om <= 0):
                raise ParameterError("ConstrainedSolver: pseudo_weight must be positive and finite")
            self._B, P = _pseudo_laplacian(n, E, om * om)
            self._om2 = om * om

        self._check_components(L if P is None else L + P, C)

        self.n = n
        self.mode = mode
        self.constrained = C
        self.constrained.setflags(write=False)
        self.weight = w
        self.weight.setflags(write=False)
        self.pseudo_edges = None if self._B is None else E
        self._L = L
        if mode == "hard":
            K = L if P is None else sp.csr_matrix(L + P)
            free = np.ones(n, dtype=bool)
            free[C] = False
            self.free: np.ndarray | None = np.flatnonzero(free)
            self._A, self._coupling = _split(K, self.free, C)  # K_ff, K_fC
        else:
            self.free = None
            S = sp.csr_matrix((w * w, (C, C)), shape=(n, n))  # S^T W^2 S
            A = sp.csr_matrix(L.T @ L) + S
            if P is not None:
                A = A + P
            self._A = sp.csr_matrix(A)
            self._coupling = sp.csr_matrix((w * w, (C, np.arange(c))), shape=(n, c))  # S^T W^2
        self.factor: Factor = factorize(self._A, backend=backend, threads=threads)
        self.backend = self.factor.backend

    @staticmethod
    def _check_components(K: sp.csr_matrix, C: np.ndarray) -> None:
        # The pattern of the non-zero entries (explicit zeros join nothing;
        # the diagonal does not matter for connectivity).
        G = sp.csr_matrix(((K.data != 0).astype(np.int8), K.indices, K.indptr), shape=K.shape)
        G.eliminate_zeros()
        count, labels = connected_components(G, directed=False)
        has = np.zeros(count, dtype=bool)
        has[labels[C]] = True
        if has.all():
            return
        sizes = np.bincount(labels, minlength=count)[~has]
        sizes = np.sort(sizes)[::-1]
        shown = ", ".join(str(int(s)) for s in sizes[:10]) + (", ..." if sizes.size > 10 else "")
        raise ParameterError(
            f"{sizes.size} of {count} connected components have no constrained vertex "
            f"(sizes in vertices: {shown}); the solution is not unique: constrain at least one "
            "vertex in each component, or join them to constrained ones with pseudo_edges")

    def solve(self, delta, targets, *, pseudo_offsets=None) -> np.ndarray:
        """Reconstruct the vertices.

        Parameters
        ----------
        delta : (n,) or (n, d) float array
            Differential coordinates (``L @ V`` of the shape to keep).
        targets : (c,) or (c, d) float array
            Positions of the constrained vertices, in the order given at construction.
        pseudo_offsets : (p,) or (p, d) float array
            Offsets ``x_i - x_j`` to keep along the pseudo-edges; required when
            the solver has pseudo-edges.

        Returns
        -------
        X : ndarray, the shape of ``delta``
            In hard mode ``X[constrained] == targets`` exactly.

        Raises
        ------
        ParameterError
            For shapes that do not match.
        SolverError
            When the solution is not finite.
        """
        delta = np.asarray(delta, dtype=np.float64)
        targets = np.asarray(targets, dtype=np.float64)
        n, c = self.n, self.constrained.size
        if delta.ndim not in (1, 2) or delta.shape[0] != n:
            raise ParameterError(
                f"solve: delta has shape {delta.shape}, expected ({n},) or ({n}, d)")
        if targets.shape != (c,) + delta.shape[1:]:
            raise ParameterError(f"solve: targets have shape {targets.shape}, expected "
                                 f"{(c,) + delta.shape[1:]} (one row per constrained vertex)")
        if not (np.all(np.isfinite(delta)) and np.all(np.isfinite(targets))):
            raise ParameterError("solve: delta and targets must be finite")
        rhs_full = delta
        if self._B is not None:
            if pseudo_offsets is None:
                raise ParameterError("solve: this solver has pseudo-edges; give pseudo_offsets "
                                     "(p,) or (p, d), e.g. V[i] - V[j] of the input")
            o = np.asarray(pseudo_offsets, dtype=np.float64)
            if o.shape != (self._B.shape[0],) + delta.shape[1:]:
                raise ParameterError(f"solve: pseudo_offsets have shape {o.shape}, expected "
                                     f"{(self._B.shape[0],) + delta.shape[1:]}")
            extra = self._B.T @ (self._om2.reshape((-1,) + (1,) * (o.ndim - 1)) * o)
        if self.mode == "hard":
            if self._B is not None:
                rhs_full = delta + extra
            rhs = rhs_full[self.free] - self._coupling @ targets
            X = np.empty_like(delta)
            X[self.free] = self.factor.solve(rhs)
            X[self.constrained] = targets
        else:
            rhs = self._L.T @ delta + self._coupling @ targets
            if self._B is not None:
                rhs = rhs + extra
            X = self.factor.solve(rhs)
        if not np.all(np.isfinite(X)):
            raise SolverError("the reconstruction is not finite: the system is singular or "
                              "too ill-conditioned for this backend")
        return X

    def __repr__(self) -> str:
        return (f"<ConstrainedSolver {self.mode} n={self.n} constrained={self.constrained.size} "
                f"{self.factor.backend}/{self.factor.method}>")
