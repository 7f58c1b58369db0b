"""Combinatorial facts about a triangle mesh, computed with numpy and scipy.

These are the project's own measures (edges, boundary, components,
manifoldness, genus).  They are pure numpy, so the numeric modules can use
them without pymeshlab; the tests check them against pymeshlab's
``get_topological_measures``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = [
    "unique_edges",
    "edge_face_counts",
    "vertex_components",
    "face_components",
    "boundary_edge_count",
    "non_manifold_edge_count",
    "non_manifold_vertex_count",
    "euler_characteristic",
    "drop_unreferenced",
]


def drop_unreferenced(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V, F)`` without the vertices no face uses, faces renumbered.

    Returns
    -------
    V : (q, 3) array
    F : (m, 3) int array
    used : (n,) bool array
        Which input vertices were kept (all True: ``V`` and ``F`` are the inputs).
    """
    F = np.asarray(F)
    used = np.zeros(len(V), dtype=bool)
    used[F.reshape(-1)] = True
    if used.all():
        return V, F, used
    return V[used], (np.cumsum(used) - 1)[F], used


def _half_edges(F: np.ndarray) -> np.ndarray:
    """All 3m directed face edges as rows ``(i, j)``."""
    F = np.asarray(F, dtype=np.int64)
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=0)


def edge_face_counts(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges and how many faces use each.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    edges : (e, 2) int64 array
        Sorted vertex pairs, ``edges[:, 0] < edges[:, 1]``, in lexicographic order.
    counts : (e,) int64 array
        Number of faces incident to each edge (1 = boundary, 2 = interior,
        more = non-manifold).
    """
    he = np.sort(_half_edges(F), axis=1)
    if he.size == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    # One int64 key per edge: a 1D unique is several times faster than axis=0.
    base = np.int64(he.max()) + 1
    keys, counts = np.unique(he[:, 0] * base + he[:, 1], return_counts=True)
    edges = np.stack([keys // base, keys % base], axis=1)
    return edges, counts.astype(np.int64)


def unique_edges(F: np.ndarray) -> np.ndarray:
    """The undirected edges of ``F`` as sorted pairs, ``(e, 2)`` int64."""
    return edge_face_counts(F)[0]


def vertex_components(n_vertices: int, F: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the vertex graph (vertices joined by face edges).

    Unreferenced vertices form components of their own.

    Returns
    -------
    count : int
    labels : (n,) int array
        Component index per vertex, in ``[0, count)``.
    """
    he = _half_edges(F)
    A = sp.coo_matrix(
        (np.ones(he.shape[0], dtype=np.int8), (he[:, 0], he[:, 1])),
        shape=(n_vertices, n_vertices),
    ).tocsr()
    count, labels = connected_components(A, directed=False)
    return int(count), labels


def _shared_edge_face_pairs(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of faces that share an edge (consecutive faces around each edge)."""
    m = F.shape[0]
    he = np.sort(_half_edges(F), axis=1)
    key = he[:, 0] * (np.int64(he.max()) + 1) + he[:, 1]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    hf_s = np.tile(np.arange(m), 3)[order]
    k = np.flatnonzero(ks[1:] == ks[:-1])
    return hf_s[k], hf_s[k + 1]


def face_components(
    n_vertices: int, F: np.ndarray, *, connectivity: str = "edge"
) -> tuple[int, np.ndarray]:
    """Connected components of the faces.

    Parameters
    ----------
    n_vertices : int
    F : (m, 3) int array
    connectivity : {"edge", "vertex"}
        ``"edge"`` (default, as MeshLab counts parts): two faces are connected
        when they share an edge.  ``"vertex"``: when they share a vertex, which
        is what matters for a Laplacian's null space.

    Returns
    -------
    count : int
    labels : (m,) int array
        Component index per face, in ``[0, count)``.
    """
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    if m == 0:
        return 0, np.zeros(0, np.int64)
    if connectivity == "vertex":
        _, vlabels = vertex_components(n_vertices, F)
        uniq, dense = np.unique(vlabels[F[:, 0]], return_inverse=True)
        return int(uniq.size), dense.reshape(-1)
    if connectivity != "edge":
        raise ValueError(f"connectivity must be 'edge' or 'vertex', got {connectivity!r}")
    fa, fb = _shared_edge_face_pairs(F)
    G = sp.coo_matrix((np.ones(fa.size, np.int8), (fa, fb)), shape=(m, m))
    count, labels = connected_components(G, directed=False)
    return int(count), labels


def boundary_edge_count(F: np.ndarray) -> int:
    """Number of edges used by exactly one face."""
    return int(np.count_nonzero(edge_face_counts(F)[1] == 1))


def non_manifold_edge_count(F: np.ndarray) -> int:
    """Number of edges used by more than two faces."""
    return int(np.count_nonzero(edge_face_counts(F)[1] > 2))


def non_manifold_vertex_count(n_vertices: int, F: np.ndarray) -> int:
    """Number of vertices whose incident faces form more than one fan.

    Two faces at a vertex belong to the same fan when they share an edge
    through that vertex.  Vertices on non-manifold edges are counted only when
    their fans are also split (as MeshLab counts them).
    """
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    if m == 0:
        return 0
    # Nodes are face corners (3 f + j).  Half-edge j of face f runs from corner
    # j to corner j + 1; two half-edges on the same undirected edge link the
    # corners that hold the same vertex.
    a = F.reshape(-1)                       # vertex at corner 3 f + j
    b = F[:, [1, 2, 0]].reshape(-1)         # vertex at corner 3 f + j + 1
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (np.int64(n_vertices) + 1) + hi
    order = np.argsort(key, kind="stable")
    same = np.flatnonzero(key[order][1:] == key[order][:-1])
    h1, h2 = order[same], order[same + 1]   # half-edge ids = corner ids of their start
    nxt = lambda h: 3 * (h // 3) + (h % 3 + 1) % 3  # noqa: E731
    aligned = a[h1] == a[h2]                # same direction: start matches start
    rows = np.concatenate([h1, nxt(h1)])
    cols = np.concatenate([np.where(aligned, h2, nxt(h2)), np.where(aligned, nxt(h2), h2)])
    G = sp.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(3 * m, 3 * m))
    count, fan = connected_components(G, directed=False)
    # Links only join corners of one vertex, so each fan belongs to one vertex.
    fan_vertex = np.empty(count, np.int64)
    fan_vertex[fan] = a
    fans_per_vertex = np.bincount(fan_vertex, minlength=n_vertices)
    return int(np.count_nonzero(fans_per_vertex > 1))


def euler_characteristic(n_vertices: int, F: np.ndarray) -> int:
    """``V - E + F`` over referenced vertices."""
    F = np.asarray(F, dtype=np.int64)
    referenced = np.unique(F).size if F.size else 0
    return int(referenced - unique_edges(F).shape[0] + F.shape[0])
