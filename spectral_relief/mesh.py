"""The :class:`Mesh` type: an immutable, validated pair of arrays ``(V, F)``."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ._validate import check_mesh_arrays

__all__ = ["Mesh"]


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float array
        Vertex coordinates; stored as float64, must be finite.
    faces : (m, 3) int array
        Triangles as vertex indices in ``[0, n)``; stored as int64.
    name : str, optional
        Where the mesh came from (a file name), used in error messages.

    Raises
    ------
    MeshError
        When the shapes, dtypes, index range or coordinates are invalid.

    Notes
    -----
    The arrays are copied on construction and made read-only, so a ``Mesh``
    never changes and never aliases its caller's arrays.

    Examples
    --------
    >>> import numpy as np
    >>> m = Mesh(np.eye(3), [[0, 1, 2]])
    >>> m.n_vertices, m.n_faces
    (3, 1)
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        V, F = check_mesh_arrays(self.vertices, self.faces, name=self.name)
        V = V.copy()
        F = F.copy()
        V.setflags(write=False)
        F.setflags(write=False)
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "faces", F)

    @property
    def V(self) -> np.ndarray:
        """Vertex coordinates, ``(n, 3)`` float64 (read-only)."""
        return self.vertices

    @property
    def F(self) -> np.ndarray:
        """Triangles, ``(m, 3)`` int64 (read-only)."""
        return self.faces

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def content_hash(self) -> str:
        """SHA-256 of the vertex and face arrays (hex), for caches keyed by content."""
        h = hashlib.sha256()
        h.update(np.int64(self.vertices.shape[0]).tobytes())
        h.update(self.vertices.tobytes())
        h.update(self.faces.tobytes())
        return h.hexdigest()

    def with_vertices(self, vertices) -> "Mesh":
        """A new mesh with the same faces and new vertex coordinates."""
        return Mesh(vertices, self.faces, name=self.name)

    def __iter__(self):
        # Allows ``V, F = mesh``.
        yield self.vertices
        yield self.faces

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return f"<Mesh{label}: {self.n_vertices} vertices, {self.n_faces} faces>"
