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

import time
from contextlib import AbstractContextManager
from functools import partial
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from ..errors import ParameterError
from ..spectral.subspace import Subspace, ritz, spectral_depth_split
from .constraint_types import Constraints, PseudoEdges
from .reduced_system import ReducedSystem
from .refinement import SchwarzRefinement
from .solvers import ReliefSolver

if TYPE_CHECKING:
    from .params import ReliefParams

__all__ = ["ReducedSystem", "SpectralSolver", "EXACT_BASIS_MAX_N", "basis_kind"]

EXACT_BASIS_MAX_N = 60_000


def basis_kind(n: int, basis: str) -> str:
    """Return the basis a spectral relief of ``n`` kept vertices computes.

    Parameters
    ----------
    n : int
        Vertices the relief's scene keeps.
    basis : {"auto", "exact", "proxy"}
        ``ReliefParams.basis``; ``auto`` is the mesh's own eigenbasis up to
        :data:`EXACT_BASIS_MAX_N` vertices, a basis lifted from a proxy above.

    Returns
    -------
    {"exact", "proxy"}
    """
    if basis == "auto":
        return "exact" if n <= EXACT_BASIS_MAX_N else "proxy"
    return basis


class SpectralSolver(ReliefSolver):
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
        kind = basis_kind(n_used, basis)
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
        self._refinement = SchwarzRefinement(L, Vs0)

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
            D = self._refinement.refine(D, Vs, cons, weight, pw, cycles, refine_patch, pairs,
                                        offsets, space, coarse)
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

    # -- the interface (solvers.ReliefSolver) ------------------------------------
    def solve_options(self, p: ReliefParams) -> dict[str, Any]:
        """Return the keyword options of :meth:`solve` that ``p`` sets.

        Parameters
        ----------
        p : ReliefParams
            Its ``basis_size``, ``refine`` and ``refine_patch`` are read.

        Returns
        -------
        dict
        """
        return {"basis_size": p.basis_size, "refine": p.refine, "refine_patch": p.refine_patch}

    def solve_context(self) -> AbstractContextManager[Any]:
        """Return the context a session's solve runs in: one BLAS thread.

        A spectral re-solve is a chain of small dense steps: on 2 cores
        numpy's and scipy's BLAS pools kept waking each other (a 300 x 300
        Cholesky took 31 ms instead of 1 ms).

        Returns
        -------
        threadpoolctl.threadpool_limits
            The limit holds from this call until the context exits.
        """
        from threadpoolctl import threadpool_limits

        return threadpool_limits(limits=1, user_api="blas")

    def budget_split(self, p: ReliefParams, diag: float
                     ) -> tuple[Callable[[np.ndarray], tuple] | None, float]:
        """Return the basis' split of the depth (:meth:`depth_split`) and the largest base scale.

        Parameters
        ----------
        p : ReliefParams
            Its ``detail_scale`` (heat time ``(detail_scale * diag)^2``),
            ``basis_size`` and ``spectral_compression`` are read.
        diag : float
            The scene's bounding-box diagonal.

        Returns
        -------
        split : callable
            ``split(z) -> (base, detail)``.
        s_max : float
            ``1 - spectral_compression``.
        """
        split = partial(self.depth_split, t=(p.detail_scale * diag) ** 2,
                        basis_size=p.basis_size)
        return split, 1.0 - float(p.spectral_compression)

    def budget_extras(self, p: ReliefParams) -> dict[str, Any]:
        """Return the figures the spectral split adds to the depth budget's report.

        Parameters
        ----------
        p : ReliefParams

        Returns
        -------
        dict
            ``spectral_compression``.
        """
        return {"spectral_compression": float(p.spectral_compression)}
