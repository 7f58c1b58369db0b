"""Stage 6 of the high relief: the reconstruction from differential coordinates.

Every solver answers the calls of :class:`ReliefSolver`, so that the session
and the seed's stages never ask which one runs.  ``solver.solve(Vs, cons,
pseudo, mode=, weight=, **solver.solve_options(params))`` returns the relief
``X`` (the scene ``Vs`` with the depth changed) and a dict of what it did.
``Vs`` is the deformed scene, whose differential coordinates ``delta = L Vs``
are kept; the constraints keep the x and y of their vertices, so every solver
changes depth only.

- :class:`~spectral_relief.relief.exact_solver.ExactSolver` (DESIGN.md 4.6):
  one factorisation of the grounded operator per mesh, hard and soft
  constraints solved exactly through the Green's functions of the constrained
  vertices.
- :class:`DirectSolver`: a factorisation of the constrained system for each
  set of constrained vertices (:class:`~spectral_relief.operators.solve.ConstrainedSolver`),
  the reference the exact solver is tested against.
- :class:`~spectral_relief.relief.spectral_solver.SpectralSolver`: a truncated
  spectral basis.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from typing import TYPE_CHECKING, Any, Callable, Literal, Protocol, cast

import numpy as np
import scipy.sparse as sp

from ..operators.solve import ConstrainedSolver
from .constraint_types import Constraints, PseudoEdges

if TYPE_CHECKING:
    from .params import ReliefParams

__all__ = ["DirectSolver", "ReliefSolver"]


class ReliefSolver(Protocol):
    """The calls a relief solver answers (exact, direct and spectral alike).

    The method bodies here are the answers of a solver on the full operator
    (exact, direct): no options of its own, the depth budget's own split, no
    thread limit, nothing to release.  Those solvers subclass it; the
    spectral solver overrides what its basis changes.

    Attributes
    ----------
    name : str
        ``"exact"``, ``"direct"`` or ``"spectral"``: reported in the metrics.
    """

    name: str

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
        """
        ...

    def solve_options(self, p: ReliefParams) -> dict[str, Any]:
        """Return the keyword options of :meth:`solve` that ``p`` sets.

        Parameters
        ----------
        p : ReliefParams
            The solve's parameters; a solver reads only its own fields.

        Returns
        -------
        dict
            Empty here: the full operator has no options.
        """
        return {}

    def solve_context(self) -> AbstractContextManager[Any]:
        """Return the context a session's solve runs in.

        Returns
        -------
        context manager
            A null context here (no thread limit).
        """
        return nullcontext()

    def budget_split(self, p: ReliefParams, diag: float
                     ) -> tuple[Callable[[np.ndarray], tuple] | None, float]:
        """Return the depth budget's split of the depth and its largest base scale.

        Parameters
        ----------
        p : ReliefParams
            The solve's parameters.
        diag : float
            The scene's bounding-box diagonal.

        Returns
        -------
        split : callable or None
            ``split(z) -> (base, detail)``
            (:func:`~spectral_relief.relief.depth_budget.compress_depth`); None
            here: the budget's own heat split.
        s_max : float
            The largest scale of the base (1.0 here).
        """
        return None, 1.0

    def budget_extras(self, p: ReliefParams) -> dict[str, Any]:
        """Return the figures this solver adds to the depth budget's report.

        Parameters
        ----------
        p : ReliefParams
            The solve's parameters.

        Returns
        -------
        dict
            Empty here.
        """
        return {}

    def release_columns(self) -> None:
        """Free what only a re-solve would reuse (here nothing); the solver stays usable."""
        return None


class DirectSolver(ReliefSolver):
    """The constrained system factored for each set of constrained vertices.

    Parameters
    ----------
    L : (s, s) sparse matrix
    backend : str
    """

    name = "direct"

    def __init__(self, L, *, backend: str = "auto"):
        self.L = sp.csr_matrix(L)
        self.backend = backend
        self._last: tuple | None = None  # (key, ConstrainedSolver)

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
        """
        pairs = None if pseudo is None or not len(pseudo) else pseudo.pairs
        ps = cast(PseudoEdges, pseudo)  # read only where pairs is not None
        key = (cons.vertices.tobytes(), mode, float(weight),
               None if pairs is None else (pairs.tobytes(), ps.weight))
        if self._last is None or self._last[0] != key:
            solver = ConstrainedSolver(self.L, cons.vertices,
                                       mode=cast(Literal["hard", "soft"], mode), weight=weight,
                                       backend=self.backend, pseudo_edges=pairs,
                                       pseudo_weight=1.0 if pairs is None else ps.weight)
            self._last = (key, solver)
        solver = self._last[1]
        X = solver.solve(self.L @ Vs, cons.targets(Vs),
                         pseudo_offsets=None if pairs is None else ps.offsets)
        return X, {"solver": self.name, "backend": solver.backend}

