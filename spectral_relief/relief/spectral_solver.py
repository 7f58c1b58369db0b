"""The spectral solver of the high relief: the reconstruction in a truncated basis (DESIGN.md 5).

The relief is written ``V' = V + Phi Y`` with ``Phi`` (n x m) a low-frequency
basis (the mesh's own eigenbasis, or one lifted from a decimated proxy,
:mod:`spectral_relief.spectral.prolongation`); the detail the basis cannot hold is
kept as it is and only the low frequencies move.  The solve minimises the
seed's soft energy (the exact solver's ``constraints="soft"``) restricted to
the subspace, with the attenuation points as weighted rows:

    E(Y) = |L (V + Phi Y) - delta|^2 + w^2 sum_i |(V + Phi Y)_i - c'_i|^2
           (+ omega^2 sum over pseudo-edges |(V'_i - V'_j) - o_ij|^2),

whose normal equations are the m x m system
``(G + w^2 Phi_C^T Phi_C) Y = w^2 Phi_C^T (C' - V_C)``, ``G = (L Phi)^T (L Phi)``
(DESIGN.md's ``(Lambda^2 + w^2 Phi_C^T Phi_C) X = ...`` when ``Phi`` holds
eigenvectors of ``L`` with ``M = I``).  With ``m = n`` it is the exact soft
solve (tested).

Refinement: the Galerkin solution misses the sharp part of each constraint's
response; ``refine`` cycles of a two-level Schwarz method (exact soft solves
on a patch around every constrained vertex, then the m x m correction)
restore most of it.

Spectral depth compression: the depth splits in the basis into a smooth base
``Phi h(Lambda) Phi^T M z`` (heat gains ``1 / (1 + t lambda)``) and the
detail; ``spectral_compression`` flattens the base by up to that share before
the depth budget.  The knobs are documented in docs/solvers.md.
"""

from __future__ import annotations

import hashlib
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, SolverError
from ..spectral.subspace import Subspace, ritz, spectral_depth_split
from .constraints import Constraints, PseudoEdges

__all__ = ["ReducedSystem", "SpectralSolver", "EXACT_BASIS_MAX_N"]

EXACT_BASIS_MAX_N = 60_000
_PATCH_MAX = 4000  # vertices per refinement patch, at most


class ReducedSystem:
    """The m x m reduced relief problem on one mesh, for any constraints.

    Caches ``G = (L Phi)^T (L Phi)``; a solve forms ``Phi_C`` for the
    constrained rows (c x m), and solves one dense m x m system.

    Parameters
    ----------
    L : (n, n) sparse matrix
        The relief's operator.
    space : Subspace
        On the same n vertices.
    """

    def __init__(self, L, space: Subspace):
        if space.n != L.shape[0]:
            raise ParameterError(f"the basis has {space.n} rows, the operator {L.shape[0]}")
        self.space = space
        self.G = space.normal_gram(L)

    def solve(self, V: np.ndarray, constrained: np.ndarray, targets: np.ndarray, *,
              weight: float, pseudo_edges=None, pseudo_offsets=None,
              pseudo_weight: float = 0.1, return_solver: bool = False):
        """Coefficients ``Y`` (m,) of the depth change: ``z' = V[:, 2] + Phi Y``.

        Parameters
        ----------
        V : (n, 3) float array
            The scene (its differential coordinates are kept).
        constrained : (c,) int array
        targets : (c,) float array
            Target depths.
        weight : float
            ``w`` of the weighted rows.
        pseudo_edges : (p, 2) int array, optional
        pseudo_offsets : (p,) float array
            Depth offsets to keep along them.
        return_solver : bool
            Also return the function ``r -> A^-1 r`` of this system's m x m
            matrix (the coarse correction of the session's refinement).

        Returns
        -------
        Y : (m,) float array
            The coefficients.
        coarse : callable
            ``r -> A^-1 r``, only with ``return_solver``.

        Raises
        ------
        SolverError
            When the reduced solve is not finite.
        """
        sp_ = self.space
        Pc = sp_.rows(constrained)
        w2 = float(weight) ** 2
        A = self.G + w2 * (Pc.T @ Pc)
        rhs = w2 * (Pc.T @ (targets - V[constrained, 2]))
        if pseudo_edges is not None and len(pseudo_edges):
            E = np.asarray(pseudo_edges)
            Pb = sp_.rows(E[:, 0]) - sp_.rows(E[:, 1])
            o2 = float(pseudo_weight) ** 2
            A = A + o2 * (Pb.T @ Pb)
            rhs = rhs + o2 * (Pb.T @ (pseudo_offsets - (V[E[:, 0], 2] - V[E[:, 1], 2])))
        import scipy.linalg

        try:
            cf = scipy.linalg.cho_factor(A, check_finite=False)

            def coarse(r):
                return scipy.linalg.cho_solve(cf, r, check_finite=False)
        except np.linalg.LinAlgError:
            # Singular in the subspace (a part with no constraint the basis
            # can tell apart): the least-norm solution.
            pinv = np.linalg.pinv(A)

            def coarse(r):
                return pinv @ r
        Y = coarse(rhs)
        if not np.all(np.isfinite(Y)):
            raise SolverError("the reduced relief solve is not finite")
        return (Y, coarse) if return_solver else Y


class SpectralSolver:
    """The relief solved in a truncated spectral basis of the kept scene.

    Parameters
    ----------
    V, F : arrays
        The input mesh (its exact basis is cacheable by content).
    sub : (s,) int array
        The input vertices the scene keeps.
    Vs0 : (s, 3) float array
        The deformed scene (the operators' geometry).
    Fs : (fs, 3) int array
    L : (s, s) sparse matrix
        The relief operator.
    laplacian : {"uniform", "cotan"}
    basis : {"auto", "exact", "proxy"}
    basis_size : int
    proxy_vertices, proxy_method :
        See :func:`spectral_relief.spectral.prolongation.lifted_subspace`.
    cache :
        Passed to :func:`spectral_relief.spectral.basis.compute_basis`.
    space : Subspace, optional
        A basis on ``(V, F)`` to use instead of computing one.
    say : callable, optional
        Called with the name of each stage of the basis computation.

    Notes
    -----
    Caches the basis restricted to the kept vertices and rotated
    M-orthonormal (:func:`ritz` with the cotangent operator), the Galerkin
    matrix ``G``, the lumped mass and the refinement's patch factors per
    constraint set.
    """

    name = "spectral"

    def __init__(self, V, F, sub, Vs0, Fs, L, *, laplacian: str = "uniform", basis: str = "auto",
                 basis_size: int = 300, proxy_vertices: int = 20000,
                 proxy_method: str = "clustering", cache=None, space: Subspace | None = None,
                 say=None):
        from ..operators.laplacian import cotangent_laplacian, mass_matrix

        t0 = time.perf_counter()
        self.L = L
        self.points = Vs0
        n_used = sub.size
        kind = basis
        if kind == "auto":
            kind = "exact" if n_used <= EXACT_BASIS_MAX_N else "proxy"
        m = int(basis_size)
        if space is not None:
            if space.n != V.shape[0]:
                raise ParameterError(f"the basis has {space.n} rows, "
                                     f"the mesh {V.shape[0]} vertices")
            space = space.restrict(sub)
        elif kind == "exact":
            from ..spectral.compute import compute_basis

            if m > n_used:
                raise ParameterError(f"basis_size {m} exceeds the {n_used} vertices")
            progress = None if say is None else (lambda stage: say(f"basis: {stage}"))
            space = Subspace.from_basis(compute_basis(V, F, m, laplacian=laplacian, cache=cache,
                                                      progress=progress)).restrict(sub)
        else:
            from ..spectral.prolongation import lifted_subspace

            space = lifted_subspace(Vs0, Fs, m, laplacian=laplacian, L=L,
                                    proxy_vertices=proxy_vertices, method=proxy_method)
        self.basis_seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        Lc = L if laplacian == "cotan" else cotangent_laplacian(Vs0, Fs)
        Mm = mass_matrix(Vs0, Fs, kind="voronoi")
        self.mass_diag = np.asarray(Mm.diagonal())
        self.space = ritz(space, Lc, Mm)
        self.system = ReducedSystem(L, self.space)
        self.galerkin_seconds = time.perf_counter() - t0
        # the refinement's patch search, built on first use
        self._tree: Any = None
        self._L_csc: Any = None
        self._patches: dict = {}  # patch factors per constraint set (the last 4)

    @property
    def m(self) -> int:
        """Basis size held."""
        return self.space.m

    def _truncated(self, m: int):
        if m >= self.space.m:
            return self.space, self.system
        space = Subspace(self.space.W[:, :m], self.space.eigenvalues[:m],
                         prolongation=self.space.P, info=self.space.info)
        system = ReducedSystem.__new__(ReducedSystem)
        system.space, system.G = space, self.system.G[:m, :m]
        return space, system

    def solve(self, Vs: np.ndarray, cons: Constraints, pseudo: PseudoEdges | None, *,
              mode: str, weight: float, basis_size: int | None = None, refine: int | None = None,
              refine_patch: float = 2.0) -> tuple[np.ndarray, dict]:
        """Solve the relief in the basis (soft constraints only; see the class notes).

        Parameters
        ----------
        Vs, cons, pseudo, weight
            As for :meth:`~spectral_relief.relief.solvers.ExactSolver.solve`.
        mode : {"soft"}
            Only soft constraints are solved here.
        basis_size : int, optional
            Use the first ``basis_size`` vectors of the basis (all by default).
        refine : int, optional
            Two-level Schwarz cycles after the Galerkin solve (default 2 for an
            exact basis, 0 for a lifted one).
        refine_patch : float
            Vertices per refinement patch, in multiples of n / m.

        Returns
        -------
        X : (s, 3) float array
            The relief (only the depth changed).
        info : dict
            The solver, ``backend="dense"`` and the ``reduced`` solve's figures.

        Raises
        ------
        ParameterError
            For hard constraints, or a ``basis_size`` above the basis held.
        """
        if mode != "soft":
            raise ParameterError("the spectral solver solves soft constraints only "
                                 "(use --constraints soft, or --solver exact for hard ones)")
        t0 = time.perf_counter()
        m = self.space.m if basis_size is None else int(basis_size)
        if m > self.space.m:
            raise ParameterError(f"basis_size {m} is more than the basis held ({self.space.m}); "
                                 "start a new session")
        space, system = self._truncated(m)
        pairs = offsets = None
        pw = 1.0
        if pseudo is not None and len(pseudo):
            pairs, offsets, pw = pseudo.pairs, pseudo.offsets[:, 2], pseudo.weight
        cycles = refine if refine is not None else (2 if space.P is None else 0)
        Y, coarse = system.solve(Vs, cons.vertices, cons.depth, weight=weight, pseudo_edges=pairs,
                                 pseudo_offsets=offsets, pseudo_weight=pw, return_solver=True)
        D = space.apply(Y)
        t_refine = 0.0
        if cycles:
            t1 = time.perf_counter()
            D = self._refine(D, Vs, cons, weight, pw, cycles, refine_patch, pairs, offsets,
                             space, coarse)
            t_refine = time.perf_counter() - t1
        X = Vs.copy()
        X[:, 2] += D
        return X, {"solver": self.name, "backend": "dense",
                   "reduced": {"basis_size": m, "basis": self.space.info.get("kind"),
                               "solve_seconds": time.perf_counter() - t0, "refine": int(cycles),
                               "refine_seconds": t_refine,
                               "basis_info": {k: v for k, v in self.space.info.items()
                                              if isinstance(v, (int, float, str))}}}

    def depth_split(self, z: np.ndarray, t: float, basis_size: int | None = None):
        """Split the depth into a smooth base and detail (:func:`spectral_depth_split`).

        Parameters
        ----------
        z : (s,) float array
            The depth.
        t : float
            The heat time of the split.
        basis_size : int, optional
            Use the first ``basis_size`` vectors of the basis (all by default).

        Returns
        -------
        base, detail : (s,) float arrays
        """
        space, _ = self._truncated(self.space.m if basis_size is None else int(basis_size))
        return spectral_depth_split(z, space, self.mass_diag, t)

    def _refine(self, D, Vs, cons, weight, pseudo_weight, cycles, refine_patch, pairs, offsets,
                space, coarse) -> np.ndarray:
        """``cycles`` two-level Schwarz cycles on the full soft system for the depth change ``D``.

        The soft system is ``H D = b`` with ``H = L^T L + w^2 S + omega^2 B^T B``
        (S: the constrained rows, B: the pseudo-edges).  The Galerkin solution
        in the basis misses what no low-frequency function holds: the sharp
        part of each constraint's response, which in turn shifts the basis
        coefficients (the constraint rows see it).  A cycle solves ``H``
        exactly on a patch around every constraint (its ``size`` nearest
        vertices, ``size = refine_patch * n / m``, so a patch spans about as
        much surface as the basis' finest function; overlaps are averaged),
        then corrects the basis coefficients with the same m x m matrix.  The
        exact solution is a fixed point: with m = n nothing changes.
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
