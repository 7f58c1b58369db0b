"""Validation of arrays at the package boundary.

Coordinates become float64 ``(n, 3)``, faces int64 ``(m, 3)``; each check
raises :class:`~spectral_relief.errors.MeshError` with a message that names
the input and the fix.  Inside the package, validated arrays are trusted.
"""

from __future__ import annotations

import numpy as np

from .errors import MeshError

__all__ = ["as_vertices", "as_faces", "check_mesh_arrays"]


def _where(name: str | None) -> str:
    return f"{name}: " if name else ""


def as_vertices(V, *, name: str | None = None) -> np.ndarray:
    """Return ``V`` as a C-contiguous float64 ``(n, 3)`` array of finite values."""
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
    """Return ``F`` as a C-contiguous int64 ``(m, 3)`` array of indices in ``[0, n)``."""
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
    """Validate a pair ``(V, F)``; return them as float64 and int64 arrays."""
    Vc = as_vertices(V, name=name)
    Fc = as_faces(F, Vc.shape[0], name=name)
    return Vc, Fc
