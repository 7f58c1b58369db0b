"""The geometry kernel of a triangle mesh: face areas and normals, vertex normals.

Every module that needs a normal or an area takes it from here, so that a
degenerate face or vertex gets the same answer everywhere: a face of zero
area and a vertex whose faces have no area (or that no face uses) have no
normal.  :func:`face_normals` and :func:`vertex_normals` return a zero
vector there, or ``fallback`` when the caller needs a unit vector (the
renderer shades such a point as if it faced the viewer, +z).

Numpy only, importing nothing else of the package: it sits in layer 1 of
docs/architecture.md, beside ``meshio``, whose STL writer takes its facet
normals from here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cross_components", "face_cross", "face_areas", "face_normals", "vertex_normals"]

_BLOCK = 1 << 16  # faces per block: the temporaries stay in cache


def cross_components(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the three components of the row-wise cross product ``u x v``.

    The one formula of the package's face cross products (:func:`face_cross`,
    the Laplacian's face areas), so that they agree to the last bit.

    Parameters
    ----------
    u, v : (b, 3) float arrays

    Returns
    -------
    cx, cy, cz : (b,) float arrays
    """
    return (u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
            u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
            u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def face_cross(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(V1 - V0) x (V2 - V0)`` of every face: twice its area times its unit normal.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (m, 3) float64 array
        A transposed view of a ``(3, m)`` array: each coordinate is contiguous,
        which is what per-coordinate sums over faces want.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    m = F.shape[0]
    out = np.empty((3, m))
    # Blocks of faces keep the temporaries in cache: at 4.4M faces 1.5x faster
    # than whole-array gathers and np.cross.
    for s in range(0, m, _BLOCK):
        f = F[s:s + _BLOCK]
        p0 = V[f[:, 0]]
        u = V[f[:, 1]] - p0
        v = V[f[:, 2]] - p0
        out[0, s:s + _BLOCK], out[1, s:s + _BLOCK], out[2, s:s + _BLOCK] = cross_components(u, v)
    return out.T


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Compute the area of every triangle.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (m,) float64 array
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    out = np.empty(F.shape[0])
    # Chunks of 256k faces keep the temporaries small enough to be recycled:
    # 4.4M faces (2.2M-vertex bunny) took 0.45 s so, 1.7 s with whole-array
    # temporaries (fresh pages for each).
    for a in range(0, F.shape[0], 1 << 18):
        f = F[a:a + (1 << 18)]
        e1 = V[f[:, 1]] - V[f[:, 0]]
        e2 = V[f[:, 2]] - V[f[:, 0]]
        out[a:a + f.shape[0]] = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return out


def _unit(N: np.ndarray, fallback) -> np.ndarray:
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    out = np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)
    if fallback is not None:
        out[norm[:, 0] == 0] = np.asarray(fallback, dtype=np.float64)
    return out


def face_normals(V: np.ndarray, F: np.ndarray, *, fallback=None) -> np.ndarray:
    """Compute the unit normal of every face, oriented by the corner order.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    fallback : (3,) float array, optional
        The normal given to faces of zero area; default a zero vector.

    Returns
    -------
    (m, 3) float64 array
    """
    return _unit(np.ascontiguousarray(face_cross(V, F)), fallback)


def vertex_normals(V: np.ndarray, F: np.ndarray, *, fallback=None) -> np.ndarray:
    """Compute area-weighted unit vertex normals.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    fallback : (3,) float array, optional
        The normal of a vertex that no face of non-zero area uses; default a
        zero vector (the metrics leave such vertices out).

    Returns
    -------
    (n, 3) float64 array
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    fn = face_cross(V, F)  # 2 * area * normal
    n = V.shape[0]
    idx = F.reshape(-1)
    # bincount per coordinate: much faster than np.add.at on large meshes
    N = np.stack([np.bincount(idx, weights=np.repeat(fn[:, c], 3), minlength=n)
                  for c in range(3)], axis=1)
    return _unit(N, fallback)
