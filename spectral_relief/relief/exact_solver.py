"""The exact solver of the high relief (stage 6, DESIGN.md 4.6).

One factorisation of the grounded operator per mesh; hard and soft
constraints solved exactly through the Green's functions of the constrained
vertices.  It answers the interface of
:class:`~spectral_relief.relief.solvers.ReliefSolver`.

With ``y = X_z - Vs_z`` the change of depth, constraint rows ``A`` (a unit row
per constrained vertex, ``e_i - e_j`` per pseudo-edge), their targets ``t``
and weights, the soft energy is ``|L y|^2 + sum_rows w^2 (A y - t)^2`` and its
minimiser is

    y = (L^+)^2 A^T lam + E a,
    [A (L^+)^2 A^T + W^-2   A E] [lam]   [t]
    [(A E)^T                 0 ] [ a ] = [0],

with ``E`` the indicator columns of L's connected components (its null
space).  The hard system (constrained rows pinned, pseudo-edges as springs)
is the same with ``L^+`` once and ``W^-2`` zero on the pinned rows.
``L^+ e_v`` (the Green's function of vertex v) comes from one factorisation
of the grounded operator (one vertex per component replaced by an identity
row), applied to ``e_v`` minus its component mean, then centred.  So a set
of r constrained vertices costs r triangular solves (kept for the set: new
target values on the same vertices solve none again; a set with any new
vertex solves all of its columns in one block, as a single relief does,
since CHOLMOD rounds a column differently beside other columns), an
(r + c) x (r + c) dense system and an n x r product (soft: one more
single-column solve).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import cast

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import ParameterError, SolverError
from ..operators.solve import factorize
from .constraint_types import Constraints, PseudoEdges
from .solvers import ReliefSolver

__all__ = ["ExactSolver", "operator_components"]


def operator_components(L: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """Label the connected components of the pattern of ``L``'s off-diagonal entries.

    Parameters
    ----------
    L : (n, n) sparse matrix

    Returns
    -------
    ncomp : int
        Number of components.
    labels : (n,) int array
        Component of each vertex.
    """
    L = sp.csr_matrix(L)
    G = sp.csr_matrix(((L.data != 0).astype(np.int8), L.indices, L.indptr), shape=L.shape)
    G.eliminate_zeros()
    return connected_components(G, directed=False)


class ExactSolver(ReliefSolver):
    """Hard and soft constraints from one factorisation of the grounded operator.

    Parameters
    ----------
    L : (s, s) sparse matrix
        The relief operator (PSD; its null space one constant per component).
    backend : str
        Sparse direct backend (:func:`~spectral_relief.operators.solve.factorize`).
    resolve : bool, default False
        Keep, for each set of rows, what a re-solve with new targets or
        weights needs, so that it costs a small dense solve, one n x r
        product and (soft constraints) one single-column solve; the result
        is the same, bit for bit, as without it.  Sessions turn it on; a
        single solve does not need it.

    Notes
    -----
    Caches the factor, the Green's function of every vertex it was asked for
    (least recently used first out beyond ``max_columns``), and, with
    ``resolve``, the matrices of the last two row sets.
    """

    name = "exact"
    #: Largest right-hand-side block of one CHOLMOD solve (see :meth:`pinv`).
    BLOCK_BYTES = 512 * 2**20

    def __init__(self, L, *, backend: str = "auto", resolve: bool = False,
                 max_columns: int = 512):
        t0 = time.perf_counter()
        L = sp.csr_matrix(L, dtype=np.float64)
        n = L.shape[0]
        self.n = n
        ncomp, comp = operator_components(L)
        self.ncomp, self.comp = int(ncomp), comp.astype(np.int64)
        self.count = np.bincount(self.comp, minlength=self.ncomp).astype(np.float64)
        self.ground = np.unique(self.comp, return_index=True)[1]
        self._E = sp.csr_matrix((np.ones(n), (np.arange(n), self.comp)), shape=(n, self.ncomp))
        # The grounded operator: the ground vertices' rows and columns replaced by identity.
        is_g = np.zeros(n, bool)
        is_g[self.ground] = True
        Lc = L.tocoo()
        keep = ~(is_g[Lc.row] | is_g[Lc.col])
        K = sp.coo_matrix((np.r_[Lc.data[keep], np.ones(self.ground.size)],
                           (np.r_[Lc.row[keep], self.ground], np.r_[Lc.col[keep], self.ground])),
                          shape=(n, n)).tocsc()
        self.factor = factorize(K, backend=backend)
        self.backend = self.factor.backend
        self.resolve = bool(resolve)
        self.max_columns = int(max_columns)
        self._green: OrderedDict = OrderedDict()  # vertex -> (n,) view of L^+ e_v
        self._sets: OrderedDict = OrderedDict()   # row-set key -> cached matrices
        self.factor_seconds = time.perf_counter() - t0
        self.solves = 0  # columns solved so far

    # -- L^+ -----------------------------------------------------------------
    def _centre(self, B: np.ndarray) -> np.ndarray:
        """``B`` minus its mean over each component (in place; (n, c))."""
        if self.ncomp == 1:
            B -= B.mean(axis=0)
        else:
            means = (self._E.T @ B) / self.count[:, None]
            B -= self._E @ means
        return B

    def _rhs(self, B: np.ndarray) -> np.ndarray:
        """``B`` (float64, Fortran order, modified) ready for the grounded factor."""
        self._centre(B)
        B[self.ground] = 0.0
        return B

    def _solve_blocks(self, c: int, block) -> np.ndarray:
        """Apply ``L^+`` to ``c`` columns, ``block(s, e)`` giving columns ``s:e``.

        The blocks come as from :meth:`_rhs`.  CHOLMOD's dense solve holds its workspace and result
        beside the right-hand side: at 2.2M vertices and 64 columns, 2.3 GB on
        top of the factor; column blocks of at most ``BLOCK_BYTES`` keep that
        to ~1.1 GB there (three blocks) for a few per cent more time.
        """
        nb = max(1, -(-c * 8 * self.n // self.BLOCK_BYTES))
        if nb == 1:
            X = np.asfortranarray(self.factor.solve(block(0, c)))
        else:
            X = np.empty((self.n, c), order="F")
            step = -(-c // nb)
            for s in range(0, c, step):
                e = min(c, s + step)
                X[:, s:e] = self.factor.solve(block(s, e))
        self.solves += c
        return self._centre(X)

    def pinv(self, B: np.ndarray) -> np.ndarray:
        """Apply ``L^+`` to a block (block solves of the grounded factor).

        Parameters
        ----------
        B : (n, c) or (n,) float array

        Returns
        -------
        (n, c) float array
            ``L^+ B``, centred per connected component.
        """
        B = self._rhs(np.array(B, dtype=np.float64, order="F").reshape(self.n, -1, order="F"))
        return self._solve_blocks(B.shape[1], lambda s, e: B[:, s:e])

    def green(self, U: np.ndarray) -> np.ndarray:
        """Return the Green's functions ``L^+ e_v`` of the vertices ``U``.

        Computed ones are cached (up to ``max_columns``, least recently used
        dropped first).

        Parameters
        ----------
        U : (u,) int array
            Vertex indices.

        Returns
        -------
        (n, u) float array
        """
        U = np.asarray(U, dtype=np.int64)
        missing = np.array([v for v in U.tolist() if v not in self._green], dtype=np.int64)
        if missing.size:
            # All of U in one go, as a single relief computes them: CHOLMOD's block
            # solve rounds a column differently with other columns beside it, and
            # the clip turns such round-off into other faces (a tune line after a
            # change of k must equal the relief command bit for bit).
            missing = U
            def unit(s, e):  # centring makes them dense: build them block by block
                B = np.zeros((self.n, e - s), order="F")
                B[missing[s:e], np.arange(e - s)] = 1.0
                return self._rhs(B)

            G_new = self._solve_blocks(missing.size, unit)
            for j, v in enumerate(missing.tolist()):
                self._green[v] = G_new[:, j]
            if missing.size == U.size and np.array_equal(missing, U):
                self._trim(U)
                return G_new
        for v in U.tolist():
            self._green.move_to_end(v)
        self._trim(U)
        return np.column_stack([self._green[v] for v in U.tolist()])

    def release_columns(self) -> None:
        """Forget the cached Green's functions and row sets (the factor stays)."""
        self._green.clear()
        self._sets.clear()

    def _trim(self, keep: np.ndarray) -> None:
        extra = len(self._green) - max(self.max_columns, keep.size)
        if extra > 0:
            for v in list(self._green)[:extra]:
                del self._green[v]

    # -- solve ---------------------------------------------------------------
    def solve(self, Vs: np.ndarray, cons: Constraints, pseudo: PseudoEdges | None, *,
              mode: str, weight: float) -> tuple[np.ndarray, dict]:
        """Solve the relief's depths for one set of constraints.

        Parameters
        ----------
        Vs : (s, 3) float array
            The deformed scene (its differential coordinates are kept).
        cons : Constraints
            The constrained vertices and their target depths.
        pseudo : PseudoEdges or None
            Springs between parts, or None.
        mode : {"hard", "soft"}
            Constraints met exactly, or as weighted rows.
        weight : float
            The weight of the soft constraint rows.

        Returns
        -------
        X : (s, 3) float array
            The relief.
        info : dict
            The solver's name and its backend or counts.

        Raises
        ------
        ParameterError
            A connected component of the operator has no constrained vertex
            (and no pseudo-edge to one).
        SolverError
            The dense system is singular, or the reconstruction not finite.
        """
        t0 = time.perf_counter()
        solves0 = self.solves
        z = Vs[:, 2]
        C = np.asarray(cons.vertices, dtype=np.int64)
        rows_v = [C]
        t_parts = [cons.depth - z[C]]
        winv2 = [np.full(C.size, 0.0 if mode == "hard" else 1.0 / float(weight) ** 2)]
        if pseudo is not None and len(pseudo):
            i, j = pseudo.pairs[:, 0], pseudo.pairs[:, 1]
            rows_v.append(pseudo.pairs.reshape(-1))
            t_parts.append(pseudo.offsets[:, 2] - (z[i] - z[j]))
            winv2.append(np.full(i.size, 1.0 / float(pseudo.weight) ** 2))
        U, inv = np.unique(np.concatenate(rows_v), return_inverse=True)
        # more than one row set only when pseudo is not None
        r, p = C.size, 0 if len(rows_v) == 1 else cast(PseudoEdges, pseudo).pairs.shape[0]
        # A_U: rows x u, a +1 per constrained row, +1/-1 per pseudo-edge.
        ri = np.r_[np.arange(r), np.repeat(r + np.arange(p), 2)]
        vals = np.r_[np.ones(r), np.tile([1.0, -1.0], p)]
        A = sp.csr_matrix((vals, (ri, inv)), shape=(r + p, U.size))
        key = (U.tobytes(), A.indices.tobytes(), mode)
        cached = self._sets.get(key)
        if cached is None:
            G = self.green(U)
            M = G.T @ G if mode == "soft" else G[U]
            cached = {"G": G, "M": 0.5 * (M + M.T)}
            if self.resolve:
                self._sets[key] = cached
                while len(self._sets) > 2:
                    self._sets.popitem(last=False)
        else:
            self._sets.move_to_end(key)
        G, M = cached["G"], cached["M"]
        AE = np.asarray((A @ self._E[U]).todense())
        present = np.flatnonzero(np.abs(AE).sum(0) > 0)
        if present.size < self.ncomp:
            sizes = np.sort(self.count[np.setdiff1d(np.arange(self.ncomp), present)])[::-1]
            raise ParameterError(
                f"{self.ncomp - present.size} of {self.ncomp} connected components have no "
                "constrained vertex (sizes in vertices: "
                f"{', '.join(str(int(s)) for s in sizes[:10])}); "
                "constrain at least one vertex in each, or join them with pseudo-edges")
        K = A @ np.asarray(A @ M).T  # A M A^T (M symmetric)
        K = 0.5 * (K + K.T) + np.diag(np.concatenate(winv2))
        m = r + p
        S = np.zeros((m + self.ncomp, m + self.ncomp))
        S[:m, :m] = K
        S[:m, m:] = AE
        S[m:, :m] = AE.T
        rhs = np.r_[np.concatenate(t_parts), np.zeros(self.ncomp)]
        try:
            sol = scipy.linalg.solve(S, rhs, assume_a="sym", check_finite=False)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise SolverError(f"the exact relief system ({m + self.ncomp} x {m + self.ncomp}) is "
                              f"singular: {exc}") from exc
        lam, a = sol[:m], sol[m:]
        coef = A.T @ lam  # (u,)
        if mode == "hard":
            y = G @ coef
        else:
            # One 1-column solve, in a session as in a single relief: a cached
            # (L^+)^2 A^T block gave the same y to 1e-14, but the clip and the
            # depth budget turn such round-off into other faces (issue 25:
            # tune's first bunny surface was 0.3 % of the depth off relief's).
            y = self.pinv(G @ coef)[:, 0]
        y += a[self.comp]
        if not np.all(np.isfinite(y)):
            raise SolverError("the exact reconstruction is not finite: the operator is too "
                              "ill-conditioned for this backend")
        X = Vs.copy()
        X[:, 2] += y
        return X, {"solver": self.name, "backend": self.backend, "rows": int(m),
                   "new_columns": int(self.solves - solves0),
                   "factor_seconds": self.factor_seconds,
                   "solve_seconds": time.perf_counter() - t0}
