"""The data the seed's constraint stages hand to the solvers.

:class:`Constraints` (the constrained vertices and their target depths) and
:class:`PseudoEdges` (springs between parts); built by
:mod:`spectral_relief.relief.constraints`, read by every solver
(:mod:`spectral_relief.relief.solvers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attenuation import Attenuation

__all__ = ["Constraints", "PseudoEdges"]


@dataclass(frozen=True, eq=False)
class Constraints:
    """Constrained vertices and their target depths.

    Attributes
    ----------
    attenuation : Attenuation
        Indices into the kept vertices.
    vertices : (c,) int array
        Attenuation points plus one vertex per part that had none (and
        anchors of parts the solve lost).
    depth : (c,) float array
        Their target depths.
    extra : (e,) int array
        The per-part extra vertices.
    """

    attenuation: Attenuation
    vertices: np.ndarray
    depth: np.ndarray
    extra: np.ndarray

    def targets(self, Vs: np.ndarray) -> np.ndarray:
        """Return the target positions: x and y stay, depth migrated.

        Parameters
        ----------
        Vs : (s, 3) float array
            The deformed scene.

        Returns
        -------
        (c, 3) float array
            One row per constrained vertex.
        """
        return np.column_stack([Vs[self.vertices, 0], Vs[self.vertices, 1], self.depth])


@dataclass(frozen=True, eq=False)
class PseudoEdges:
    """Weak springs between vertex pairs and the depth offsets they keep.

    Attributes
    ----------
    pairs : (p, 2) int array
    offsets : (p, 3) float array
        ``x_i - x_j`` to keep (x and y as in the scene, depth as planned).
    weight : float
    kind : str
    ordering : int
        How many of the pairs are ordering springs between overlapping parts.
    """

    pairs: np.ndarray
    offsets: np.ndarray
    weight: float
    kind: str
    ordering: int = 0

    def __len__(self) -> int:
        return int(self.pairs.shape[0])
