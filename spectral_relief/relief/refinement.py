"""The spectral solver's refinement: two-level Schwarz cycles on the full soft system.

The soft system is ``H D = b`` with ``H = L^T L + w^2 S + omega^2 B^T B``
(S: the constrained rows, B: the pseudo-edges).  The Galerkin solution in the
basis misses what no low-frequency function holds: the sharp part of each
constraint's response, which in turn shifts the basis coefficients (the
constraint rows see it).  A cycle solves ``H`` exactly on a patch around
every constraint (its ``size`` nearest vertices, ``size = refine_patch * n /
m``, so a patch spans about as much surface as the basis' finest function;
overlaps are averaged), then corrects the basis coefficients with the same
m x m matrix.  The exact solution is a fixed point: with m = n nothing
changes.
"""

from __future__ import annotations

import hashlib
from typing import Any, Callable

import numpy as np
import scipy.sparse as sp

from ..spectral.subspace import Subspace
from .constraint_types import Constraints

__all__ = ["SchwarzRefinement"]

_PATCH_MAX = 4000  # vertices per refinement patch, at most


class SchwarzRefinement:
    """The refinement of a spectral relief solve on one mesh.

    Parameters
    ----------
    L : (n, n) sparse matrix
        The relief's operator.
    points : (n, 3) float array
        The vertices the patches are found around (the deformed scene).

    Notes
    -----
    Caches, on first use, a k-d tree of ``points`` and ``L`` in CSC form, and
    the patch factors per constraint set (the last 4).
    """

    def __init__(self, L, points: np.ndarray):
        self.L = L
        self.points = points
        self._tree: Any = None
        self._L_csc: Any = None
        self._patches: dict = {}  # patch factors per constraint set (the last 4)

    def refine(self, D: np.ndarray, Vs: np.ndarray, cons: Constraints, weight: float,
               pseudo_weight: float, cycles: int, refine_patch: float, pairs: np.ndarray | None,
               offsets: np.ndarray | None, space: Subspace,
               coarse: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Run ``cycles`` two-level Schwarz cycles for the depth change ``D``.

        Parameters
        ----------
        D : (n,) float array
            The depth change of the Galerkin solve.
        Vs : (n, 3) float array
            The deformed scene.
        cons : Constraints
            The constrained vertices and their target depths.
        weight : float
            ``w`` of the constraint rows.
        pseudo_weight : float
            ``omega`` of the pseudo-edge rows.
        cycles : int
            Cycles to run.
        refine_patch : float
            Vertices per patch, in multiples of n / m.
        pairs : (p, 2) int array or None
            The pseudo-edges.
        offsets : (p,) float array or None
            Their depth offsets.
        space : Subspace
            The basis of the coarse level.
        coarse : callable
            ``r -> A^-1 r`` of the m x m reduced matrix
            (:meth:`~spectral_relief.relief.reduced_system.ReducedSystem.solve`).

        Returns
        -------
        (n,) float array
            The refined depth change.
        """
        from scipy.spatial import cKDTree

        from ..operators.solve import factorize

        L = self.L
        n = D.size
        C = np.asarray(cons.vertices)
        w2 = float(weight) ** 2
        sdiag = np.zeros(n)
        np.add.at(sdiag, C, w2)
        b = np.zeros(n)
        np.add.at(b, C, w2 * (cons.depth - Vs[C, 2]))
        Bop = BtB = None
        o2 = float(pseudo_weight) ** 2
        if pairs is not None and len(pairs):
            E = np.asarray(pairs)
            k = E.shape[0]
            Bop = sp.csr_matrix((np.tile([1.0, -1.0], k),
                                 (np.repeat(np.arange(k), 2), E.reshape(-1))), shape=(k, n))
            b += o2 * (Bop.T @ (offsets - (Vs[E[:, 0], 2] - Vs[E[:, 1], 2])))
            BtB = sp.csr_matrix(Bop.T @ Bop)

        def residual(x):
            r = b - L.T @ (L @ x) - sdiag * x
            if Bop is not None:
                r -= o2 * (Bop.T @ (Bop @ x))
            return r

        if self._tree is None:
            self._tree = cKDTree(self.points)
            self._L_csc = L.tocsc()
        # Capped: at 2.2M vertices and m = 300 the first 2-cycle solve, which
        # builds the 64 patch factors, took 18.2 s with 14.8k-vertex patches and
        # 7.1 s with 4000 (1.6 s once cached; measured beside the test suite).
        size = int(min(n, _PATCH_MAX, max(32, round(refine_patch * n / max(space.m, 1)))))
        centres = np.unique(C)
        # The patch factors depend on the constrained vertices, the weights and
        # the patch size only: a sweep over beta, depth or compression reuses them.
        key = (hashlib.sha1(np.sort(C).tobytes()).hexdigest(), w2, o2 if Bop is not None else None,
               None if Bop is None else hashlib.sha1(np.asarray(pairs).tobytes()).hexdigest(), size)
        cached = self._patches.get(key)
        if cached is None:
            _, idx = self._tree.query(self.points[centres], k=size)
            idx = np.sort(np.asarray(idx, dtype=np.int64).reshape(centres.size, size), axis=1)
            inv_count = 1.0 / np.maximum(np.bincount(idx.reshape(-1), minlength=n), 1.0)
            patches = []
            for rows in idx:
                Lp = self._L_csc[:, rows]
                Kp = sp.csr_matrix(Lp.T @ Lp) + sp.diags(sdiag[rows])
                if BtB is not None:
                    Kp = Kp + o2 * BtB[rows][:, rows]
                # a patch holding a whole unconstrained component is singular
                eps = 1e-12 * float(Kp.diagonal().mean() or 1.0)
                patches.append((rows, factorize(sp.csc_matrix(Kp + eps * sp.identity(size)))))
            if len(self._patches) >= 4:
                self._patches.pop(next(iter(self._patches)))
            cached = self._patches[key] = (patches, inv_count)
        patches, inv_count = cached
        for _ in range(int(cycles)):
            r = residual(D)
            dD = np.zeros(n)
            for rows, fac in patches:
                dD[rows] += fac.solve(r[rows])
            D = D + dD * inv_count
            D = D + space.apply(coarse(space.apply_t(residual(D))))
        return D
