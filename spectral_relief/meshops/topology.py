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

from .fans import split_fan_vertices

__all__ = [
    "sorted_triples",
    "adjacency",
    "unique_edges",
    "edge_face_counts",
    "vertex_components",
    "face_components",
    "boundary_edge_count",
    "non_manifold_edge_count",
    "non_manifold_vertex_count",
    "edge_checks",
    "edges_and_face_components",
    "euler_characteristic",
    "drop_unreferenced",
]


def drop_unreferenced(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop the vertices no face uses from ``(V, F)``; renumber the faces.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    V : (q, 3) array
        The used vertices, in their order.
    F : (m, 3) int array
        Faces indexing the kept vertices.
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


def _edge_keys(F: np.ndarray) -> tuple[np.ndarray, np.int64]:
    """Key each directed face edge by ``min * base + max`` (int64), with ``base``.

    Keys come in the order of :func:`_half_edges`; ``base`` is the largest
    index + 1.  ``np.minimum``/``np.maximum`` of the two columns, not a row
    sort: much faster (docs/benchmarks.md, timing notes).
    """
    F = np.asarray(F, dtype=np.int64)
    i = F.T.reshape(-1)                 # F[:, 0], F[:, 1], F[:, 2]
    j = F[:, [1, 2, 0]].T.reshape(-1)   # F[:, 1], F[:, 2], F[:, 0]
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    base = np.int64(hi.max()) + 1 if hi.size else np.int64(1)
    lo *= base
    lo += hi
    return lo, base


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
    key, base = _edge_keys(F)
    if key.size == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    # One int64 key per edge: a 1D unique is several times faster than axis=0.
    keys, counts = np.unique(key, return_counts=True)
    edges = np.stack([keys // base, keys % base], axis=1)
    return edges, counts.astype(np.int64)


def unique_edges(F: np.ndarray) -> np.ndarray:
    """Return the undirected edges of ``F`` as sorted pairs.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    (e, 2) int64 array
        ``edges[:, 0] < edges[:, 1]`` (for faces without repeated vertices), in
        lexicographic order, as :func:`edge_face_counts`.
    """
    return edge_face_counts(F)[0]


def vertex_components(n_vertices: int, F: np.ndarray) -> tuple[int, np.ndarray]:
    """Label the connected components of the vertex graph (vertices joined by face edges).

    Unreferenced vertices form components of their own.

    Parameters
    ----------
    n_vertices : int
    F : (m, 3) int array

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


def _shared_edge_face_pairs(F: np.ndarray, sort=None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of faces that share an edge (consecutive faces around each edge).

    ``sort``: ``(order, sorted keys)`` of :func:`_edge_keys`, when already made.
    """
    m = F.shape[0]
    if sort is None:
        key, _ = _edge_keys(F)
        order = np.argsort(key, kind="stable")
        ks = key[order]
    else:
        order, ks = sort
    k = np.flatnonzero(ks[1:] == ks[:-1])
    fa, fb = order[k], order[k + 1]
    fa %= m  # half-edge j m + f belongs to face f
    fb %= m
    return fa, fb


def edges_and_face_components(n_vertices: int, F: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    """Return :func:`unique_edges` and :func:`face_components` from one sort of the edges.

    Parameters
    ----------
    n_vertices : int
        Number of vertices (unused: the faces alone define both results).
    F : (m, 3) int array

    Returns
    -------
    edges : (e, 2) int64 array
        As :func:`unique_edges`.
    count : int
        Number of edge-connected face components.
    labels : (m,) int array
        Component per face, edge connectivity.
    """
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    if m == 0:
        return np.zeros((0, 2), np.int64), 0, np.zeros(0, np.int64)
    key, base = _edge_keys(F)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    fa, fb = _shared_edge_face_pairs(F, (order, ks))
    G = sp.coo_matrix((np.ones(fa.size, np.int8), (fa, fb)), shape=(m, m))
    count, labels = connected_components(G, directed=False)
    first = np.r_[True, ks[1:] != ks[:-1]]
    keys = ks[first]
    return np.stack([keys // base, keys % base], axis=1), int(count), labels


def face_components(
    n_vertices: int, F: np.ndarray, *, connectivity: str = "edge"
) -> tuple[int, np.ndarray]:
    """Label the connected components of the faces.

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

    Raises
    ------
    ValueError
        When ``connectivity`` is neither "edge" nor "vertex".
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
    """Count the edges used by exactly one face of ``F``.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    int
    """
    return int(np.count_nonzero(edge_face_counts(F)[1] == 1))


def non_manifold_edge_count(F: np.ndarray) -> int:
    """Count the edges used by more than two faces of ``F``.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    int
    """
    return int(np.count_nonzero(edge_face_counts(F)[1] > 2))


def non_manifold_vertex_count(n_vertices: int, F: np.ndarray) -> int:
    """Count the vertices whose incident faces of ``F`` form more than one fan.

    Two faces at a vertex belong to the same fan when they share an edge
    through that vertex.  Vertices on non-manifold edges are counted only when
    their fans are also split (as MeshLab counts them).

    Parameters
    ----------
    n_vertices : int
    F : (m, 3) int array

    Returns
    -------
    int
    """
    F = np.asarray(F, dtype=np.int64)
    if F.shape[0] == 0:
        return 0
    key, _ = _edge_keys(F)
    order = np.argsort(key)
    return split_fan_vertices(n_vertices, F, order, key[order])


def edge_checks(n_vertices: int, F: np.ndarray) -> tuple[int, int]:
    """Check the edges of ``F`` with one sort.

    Parameters
    ----------
    n_vertices : int
    F : (m, 3) int array

    Returns
    -------
    most : int
        The largest number of faces on an edge.
    split : int
        The non-manifold vertex count; -1 when ``most > 2`` (not computed).
    """
    F = np.asarray(F, dtype=np.int64)
    if F.shape[0] == 0:
        return 0, 0
    key, _ = _edge_keys(F)
    order = np.argsort(key)
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1], True])
    most = int(np.diff(starts).max())
    if most > 2:
        return most, -1
    return most, split_fan_vertices(n_vertices, F, order, ks)


def euler_characteristic(n_vertices: int, F: np.ndarray) -> int:
    """Return ``V - E + F`` of ``F`` over its referenced vertices.

    Parameters
    ----------
    n_vertices : int
        Number of vertices (unused: only referenced vertices count).
    F : (m, 3) int array

    Returns
    -------
    int
    """
    F = np.asarray(F, dtype=np.int64)
    referenced = np.unique(F).size if F.size else 0
    return int(referenced - unique_edges(F).shape[0] + F.shape[0])


def sorted_triples(F: np.ndarray) -> np.ndarray:
    """Return each face's indices in increasing order (min, middle, max).

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    (m, 3) int array
        Of ``F``'s dtype.
    """
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    return np.stack([lo, a + b + c - lo - hi, hi], axis=1)


def adjacency(n: int, E: np.ndarray) -> sp.csr_matrix:
    """Build the vertex adjacency matrix of undirected edges: ones, symmetric.

    Parameters
    ----------
    n : int
        Number of vertices.
    E : (e, 2) int array
        Undirected edges, each once (:func:`unique_edges`); self-loops are dropped.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
        ``A[i, j] = 1`` where ``{i, j}`` is an edge; int32 indices below 2**31
        vertices (they halve the memory traffic of what is built on it).
    """
    E = np.asarray(E, dtype=np.int64)
    E = E[E[:, 0] != E[:, 1]]
    idx = np.int32 if n < 2**31 - 1 else np.int64
    r = np.concatenate([E[:, 0], E[:, 1]]).astype(idx)
    c = np.concatenate([E[:, 1], E[:, 0]]).astype(idx)
    A = sp.csr_matrix((np.ones(r.size), (r, c)), shape=(n, n))
    A.data[:] = 1.0
    return A
