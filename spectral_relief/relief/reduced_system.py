"""The spectral solver's m x m reduced relief problem (DESIGN.md 5).

The relief's soft energy restricted to a basis ``Phi`` has the normal
equations ``(G + w^2 Phi_C^T Phi_C) Y = w^2 Phi_C^T (C' - V_C)`` with
``G = (L Phi)^T (L Phi)`` (plus the pseudo-edge rows):
:class:`~spectral_relief.relief.spectral_solver.SpectralSolver` solves them
here.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError, SolverError
from ..spectral.subspace import Subspace

__all__ = ["ReducedSystem"]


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
        pseudo_weight : float, default 0.1
            ``omega`` of the pseudo-edge rows.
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
