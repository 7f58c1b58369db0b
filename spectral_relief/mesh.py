"""The :class:`Mesh` type and the validation of mesh arrays at the boundary.

A :class:`Mesh` is an immutable validated pair of arrays ``(V, F)``.

Coordinates become float64 ``(n, 3)``, faces int64 ``(m, 3)``; each check
raises :class:`~spectral_relief.errors.MeshError` with a message that names
the input and the fix.  Inside the package, validated arrays are trusted.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from .errors import MeshError

__all__ = ["Mesh", "as_vertices", "as_faces", "check_mesh_arrays"]


def _where(name: str | None) -> str:
    return f"{name}: " if name else ""


def as_vertices(V, *, name: str | None = None) -> np.ndarray:
    """Return ``V`` as a C-contiguous float64 ``(n, 3)`` array of finite values.

    Parameters
    ----------
    V : (n, 3) array_like
        Vertex coordinates, of any numeric dtype.
    name : str, optional
        Where the array came from (a file name), put in front of error messages.

    Returns
    -------
    (n, 3) float64 array
        ``V`` itself when it already has this form, else a converted copy.

    Raises
    ------
    MeshError
        When ``V`` is not numeric, not of shape ``(n, 3)``, or holds NaN or
        infinite coordinates.
    """
    try:
        arr = np.asarray(V, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{_where(name)}vertex coordinates are not numeric ({exc})") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise MeshError(f"{_where(name)}vertices must have shape (n, 3), got {arr.shape}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MeshError(
            f"{_where(name)}{int(bad.sum())} vertices have NaN or infinite coordinates "
            f"(first: vertex {first}); fix or remove them before use"
        )
    return np.ascontiguousarray(arr)


def as_faces(F, n_vertices: int, *, name: str | None = None) -> np.ndarray:
    """Return ``F`` as a C-contiguous int64 ``(m, 3)`` array of indices in ``[0, n)``.

    Parameters
    ----------
    F : (m, 3) array_like
        Triangles as vertex indices; an integer dtype, or floats holding whole
        numbers. An empty array becomes ``(0, 3)``.
    n_vertices : int
        The number of vertices ``n`` the indices refer to.
    name : str, optional
        Where the array came from (a file name), put in front of error messages.

    Returns
    -------
    (m, 3) int64 array
        The faces.

    Raises
    ------
    MeshError
        When ``F`` is not of shape ``(m, 3)``, its values are not integers, or
        an index is outside ``[0, n_vertices)``.
    """
    arr = np.asarray(F)
    if arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise MeshError(f"{_where(name)}faces must have shape (m, 3) (triangles), got {arr.shape}")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise MeshError(f"{_where(name)}face indices must be integers")
    elif arr.dtype.kind not in "iu":
        raise MeshError(f"{_where(name)}face indices must be integers, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr.size:
        bad = (arr < 0) | (arr >= n_vertices)
        if bad.any():
            rows = np.flatnonzero(bad.any(axis=1))
            worst = int(arr[bad][np.argmax(np.abs(arr[bad]))])
            raise MeshError(
                f"{_where(name)}{rows.size} faces reference vertex {worst} but the mesh has "
                f"{n_vertices} vertices (valid indices are 0..{n_vertices - 1})"
            )
    return arr


def check_mesh_arrays(V, F, *, name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate a pair ``(V, F)``; return them as float64 and int64 arrays.

    Parameters
    ----------
    V : (n, 3) array_like
        Vertex coordinates.
    F : (m, 3) array_like
        Triangles as vertex indices in ``[0, n)``.
    name : str, optional
        Where the arrays came from (a file name), put in front of error messages.

    Returns
    -------
    V : (n, 3) float64 array
        As :func:`as_vertices` returns it.
    F : (m, 3) int64 array
        As :func:`as_faces` returns it.

    Raises
    ------
    MeshError
        When either array is invalid (see :func:`as_vertices`, :func:`as_faces`).
    """
    Vc = as_vertices(V, name=name)
    Fc = as_faces(F, Vc.shape[0], name=name)
    return Vc, Fc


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
        """Number of vertices ``n``."""
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of triangles ``m``."""
        return int(self.faces.shape[0])

    def content_hash(self) -> str:
        """Hash the vertex and face arrays, for caches keyed by content.

        Returns
        -------
        str
            The SHA-256 hex digest of the vertex count, the vertex bytes and the
            face bytes (the name does not count).
        """
        h = hashlib.sha256()
        h.update(np.int64(self.vertices.shape[0]).tobytes())
        h.update(self.vertices.tobytes())
        h.update(self.faces.tobytes())
        return h.hexdigest()

    def with_vertices(self, vertices) -> "Mesh":
        """Return a new mesh with the same faces and new vertex coordinates.

        Parameters
        ----------
        vertices : (n, 3) float array
            The new coordinates, one row per vertex of this mesh.

        Returns
        -------
        Mesh
            A mesh with these vertices, this mesh's faces and its name.

        Raises
        ------
        MeshError
            When ``vertices`` is invalid for these faces.
        """
        return Mesh(vertices, self.faces, name=self.name)

    def __iter__(self):
        # Allows ``V, F = mesh``.
        yield self.vertices
        yield self.faces

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return f"<Mesh{label}: {self.n_vertices} vertices, {self.n_faces} faces>"
