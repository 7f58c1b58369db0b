"""Non-manifold vertices: the fans of faces around each vertex.

Two faces at a vertex belong to the same fan when they share an edge through
that vertex; a vertex whose faces form more than one fan is non-manifold
(MeshLab's count).  :mod:`spectral_relief.meshops.topology` calls
:func:`split_fan_vertices` with the edge sort it has already made.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["split_fan_vertices"]


def split_fan_vertices(n_vertices: int, F: np.ndarray, order: np.ndarray, ks: np.ndarray) -> int:
    """Count the vertices whose faces form more than one fan, from the sorted edge keys.

    By a walk around every vertex at once when each edge has at most two
    faces and no face repeats a vertex, else by the components of a graph of
    face corners (both give the same count where both apply).

    Parameters
    ----------
    n_vertices : int
    F : (m, 3) int64 array
    order : (3m,) int array
        Argsort of the half-edge keys ``min(i, j) * base + max(i, j)``
        (``base`` = largest index + 1) in topology's order: half-edge ``j m + f``
        runs from corner j of face f to corner j + 1.
    ks : (3m,) int64 array
        Those keys in sorted order.

    Returns
    -------
    int
    """
    runs = np.diff(np.flatnonzero(np.r_[True, ks[1:] != ks[:-1], True]))
    if runs.size and runs.max() <= 2 and not np.any(
            (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])):
        return _split_fans_by_walk(n_vertices, F, order, ks)
    return _split_fans_by_graph(n_vertices, F, order, ks)


def _split_fans_by_walk(n_vertices: int, F: np.ndarray, order: np.ndarray, ks: np.ndarray) -> int:
    """Count split fans by walking around every vertex at once.

    For meshes whose edges have at most two faces and whose faces have three
    distinct vertices.
    Half-edge ``h = j m + f`` runs from corner j of face f to corner j + 1.
    Leaving a corner of vertex v through one of its two half-edges at v, the
    twin half-edge (the other face on that edge) leads to the next corner of
    v around it; the walk stops at a boundary edge or back at its start.  v
    is one fan when the walk from a boundary end (or from any corner, when v
    has no boundary edge) visits all its corners and v has at most two
    boundary edges.  The loop runs (largest valence) times over the vertices
    still walking: O(3m) work, no 3m-node graph (at 4.4M faces 4x faster).
    """
    m = F.shape[0]
    M3 = 3 * m
    a = F.T.reshape(-1)                   # start vertex of each half-edge
    b = F[:, [1, 2, 0]].T.reshape(-1)     # end vertex
    same = np.flatnonzero(ks[1:] == ks[:-1])
    tw = np.full(M3, -1, np.int64)
    tw[order[same]] = order[same + 1]
    tw[order[same + 1]] = order[same]
    nxt = np.arange(M3, dtype=np.int64) + m
    nxt[nxt >= M3] -= M3
    prv = np.arange(M3, dtype=np.int64) - m
    prv[prv < 0] += M3
    corners = np.bincount(a, minlength=n_vertices)
    bnd = np.flatnonzero(tw < 0)
    nb = np.bincount(a[bnd], minlength=n_vertices) + np.bincount(b[bnd], minlength=n_vertices)
    # Start at a corner with a boundary half-edge (a path's end), leaving
    # through its other half-edge at v; without one, at any corner, leaving
    # through its outgoing half-edge (the corner's own id).
    start = np.full(n_vertices, -1, np.int64)
    start[a] = np.arange(M3)
    start[a[bnd]] = prv[bnd]   # boundary edge out of v: leave its corner the other way
    start[b[bnd]] = nxt[bnd]   # boundary edge into v
    walk = np.flatnonzero((corners > 0) & (nb <= 2))
    e0 = start[walk]
    e = e0.copy()
    seen = np.ones(walk.size, np.int64)
    done_seen = np.zeros(n_vertices, np.int64)
    v = walk
    while v.size:
        t = tw[e]
        stop = t < 0
        t = np.where(stop, 0, t)
        nxt_e = np.where(a[t] == v, prv[t], nxt[t])  # t starts at v: leave by its in-edge
        stop |= nxt_e == e0
        stop |= seen >= corners[v]
        done_seen[v[stop]] = seen[stop]
        keep = ~stop
        v, e, e0, seen = v[keep], nxt_e[keep], e0[keep], seen[keep] + 1
    one_fan = np.zeros(n_vertices, bool)
    one_fan[walk] = done_seen[walk] == corners[walk]
    return int(np.count_nonzero((corners > 0) & ~one_fan))


def _split_fans_by_graph(n_vertices: int, F: np.ndarray, order: np.ndarray, ks: np.ndarray) -> int:
    """Count split fans in general: connected components of the face corners."""
    m = F.shape[0]
    # Nodes are face corners, numbered as topology's half-edges:
    # corner j of face f is node j m + f, and half-edge j m + f runs from it to
    # corner j + 1 (node (j m + f + m) mod 3m).  Two half-edges on the same
    # undirected edge link the corners that hold the same vertex.
    a = F.T.reshape(-1)                     # vertex at each node
    same = np.flatnonzero(ks[1:] == ks[:-1])
    h1, h2 = order[same], order[same + 1]

    def nxt(h):
        h = h + m
        h[h >= 3 * m] -= 3 * m
        return h

    n1, n2 = nxt(h1), nxt(h2)
    aligned = a[h1] == a[h2]                # same direction: start matches start
    rows = np.concatenate([h1, n1])
    cols = np.concatenate([np.where(aligned, h2, n2), np.where(aligned, n2, h2)])
    G = sp.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(3 * m, 3 * m))
    count, fan = connected_components(G, directed=False)
    # Links only join corners of one vertex, so each fan belongs to one vertex.
    fan_vertex = np.empty(count, np.int64)
    fan_vertex[fan] = a
    fans_per_vertex = np.bincount(fan_vertex, minlength=n_vertices)
    return int(np.count_nonzero(fans_per_vertex > 1))
