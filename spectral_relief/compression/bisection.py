"""The patch partition of ``.srz`` versions 2 and 3: recursive bisection in hop space.

Each vertex gets three coordinates, its hop distances to three landmarks of
its connected component (farthest-point picks); each component is cut at
the median of its widest coordinate until no part exceeds ``patch_size``,
and parts that come out disconnected are split into their connected pieces.
Every patch is therefore connected and holds at most ``patch_size``
vertices, which bounds the dense eigenproblems' memory whatever the mesh:
the older farthest-point partition put every vertex that no seed reached
into patch 0, and the bunny's 1,113 unreferenced vertices made that one
patch of 35k vertices (a 10 GB dense matrix, the OOM of issue 18).

Kept to decode files of those versions; version 4 grows regions instead
(:mod:`.regions`: more compact patches, and several times faster).  The
bisection splits all the parts of a level with one sort and the hop
distances come from breadth-first orders (1.8x faster than the first
version, same labels); the graph is the mesh's vertex adjacency of
:mod:`spectral_relief.meshops.topology`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from ..meshops.topology import adjacency, unique_edges
from .format import MAX_PATCH_SIZE

__all__ = ["partition"]


def _hops(G: sp.csr_matrix, sources: np.ndarray) -> np.ndarray:
    """Hop distance of every vertex to the nearest source (float; inf where none reaches).

    One source (a connected mesh): a breadth-first order, in which both the
    levels and the positions of the parents are non-decreasing, so the level
    boundaries follow from one ``searchsorted`` per level; measured 2.5x
    faster than ``dijkstra(unweighted=True)`` at 0.56M vertices, same result.
    """
    from scipy.sparse.csgraph import breadth_first_order, dijkstra

    if sources.size != 1:
        return dijkstra(G, indices=sources, unweighted=True, min_only=True)
    # G is symmetric: no transpose
    order, pred = breadth_first_order(G, int(sources[0]), directed=True)
    pos = np.empty(G.shape[0], dtype=np.int64)
    pos[order] = np.arange(order.size)
    pp = pos[pred[order[1:]]]  # parent position of the i+1-th vertex, non-decreasing
    bounds = [0, 1]
    while bounds[-1] < order.size:
        bounds.append(int(np.searchsorted(pp, bounds[-1], side="left")) + 1)
    d = np.full(G.shape[0], np.inf)
    d[order] = np.repeat(np.arange(len(bounds) - 1, dtype=np.float64), np.diff(bounds))
    return d


def _farthest(d: np.ndarray, order: np.ndarray, starts: np.ndarray) -> np.ndarray:
    # Per component (vertices order[starts[c]:starts[c+1]], ascending), the
    # vertex of largest d, lowest index on ties.
    do = d[order]
    top = np.maximum.reduceat(do, starts)
    comp_of = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, order.size]))
    cand = np.where(do == top[comp_of], order, order.size)
    return np.minimum.reduceat(cand, starts)


def _bisect(
    X: np.ndarray, order: np.ndarray, starts: np.ndarray, patch_size: int
) -> tuple[np.ndarray, int]:
    """Leaf label per vertex of the recursive median bisection, leaves in depth-first order.

    All parts of one level are split at once (one sort per level, keyed by
    part, coordinate and vertex: no ties, so the result is deterministic);
    a part's code records its path (lower half 0, upper half 1), and sorting
    the leaves by code shifted to the deepest level gives the depth-first
    order of the recursive version.
    """
    n = X.shape[0]
    Xi = X.astype(np.int64)
    span = int(Xi.max()) + 1 if n else 1
    vert = order
    sizes = np.diff(np.r_[starts, n]).astype(np.int64)
    code = np.arange(sizes.size, dtype=np.int64)
    depth = 0
    leaf = np.empty(n, dtype=np.int64)
    leaf_key, leaf_depth = [], []
    nleaf = 0
    while vert.size:
        done = sizes <= patch_size
        if done.any():
            pid = np.repeat(np.arange(sizes.size), sizes)
            rank = np.cumsum(done) - 1 + nleaf
            sel = done[pid]
            leaf[vert[sel]] = rank[pid[sel]]
            leaf_key.append(code[done])
            leaf_depth.append(np.full(int(done.sum()), depth, dtype=np.int64))
            nleaf += int(done.sum())
            vert, sizes, code = vert[~sel], sizes[~done], code[~done]
        if not vert.size:
            break
        A = sizes.size
        st = np.r_[0, np.cumsum(sizes)[:-1]]
        pid = np.repeat(np.arange(A), sizes)
        Xs = Xi[vert]
        axis = np.argmax(np.maximum.reduceat(Xs, st) - np.minimum.reduceat(Xs, st), axis=1)
        coord = Xs[np.arange(vert.size), axis[pid]]
        if A * span * n < 2 ** 62:
            o = np.argsort(pid * (span * n) + coord * n + vert)
        else:  # huge meshes: three keys instead of one
            o = np.lexsort((vert, coord, pid))
        vert = vert[o]
        half = sizes // 2
        sizes = np.stack([half, sizes - half], axis=1).reshape(-1)
        code = (code[:, None] * 2 + np.arange(2)).reshape(-1)
        keep = sizes > 0
        sizes, code = sizes[keep], code[keep]
        depth += 1
    keys = np.concatenate(leaf_key) << (depth - np.concatenate(leaf_depth))
    rank = np.empty(nleaf, dtype=np.int64)
    rank[np.argsort(keys, kind="stable")] = np.arange(nleaf)
    return rank[leaf], nleaf


def partition(n: int, F, *, patch_size: int = 300, edges: np.ndarray | None = None) -> np.ndarray:
    """Patch label per vertex, from connectivity only (deterministic).

    Each vertex gets three coordinates: its hop distances to three landmarks
    of its connected component (farthest-point picks).  Each component is
    cut recursively at the median of its widest coordinate until no part
    exceeds ``patch_size`` (cuts along level sets of graph distances:
    compact, mostly connected parts), then parts that are not connected are
    split into their connected pieces.  Four breadth-first searches and two
    component labellings in all; the recursion is one sort per level.

    Parameters
    ----------
    n : int
        Number of vertices.
    F : (m, 3) int array
    patch_size : int
        Largest number of vertices in a patch, 16..4096.
    edges : (e, 2) int array, optional
        The undirected edges of ``F``, each once
        (:func:`~spectral_relief.meshops.topology.unique_edges`), when already computed.

    Returns
    -------
    (n,) int64 array
        Labels in ``[0, n_patches)``; every patch is connected and has at
        most ``patch_size`` vertices.
    """
    from scipy.sparse.csgraph import connected_components

    if not 16 <= int(patch_size) <= MAX_PATCH_SIZE:
        raise ParameterError(f"patch_size must be in [16, {MAX_PATCH_SIZE}], got {patch_size}")
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    E = unique_edges(F) if edges is None else edges
    G = adjacency(n, E)
    c, comp = connected_components(G, directed=False)
    order = np.argsort(comp, kind="stable")
    starts = np.searchsorted(comp[order], np.arange(c))
    d = _hops(G, order[starts])
    X = np.empty((n, 3))
    acc = np.full(n, np.inf)
    for i in range(3):
        marks = _farthest(d if i == 0 else acc, order, starts)
        X[:, i] = _hops(G, marks)
        acc = np.minimum(acc, X[:, i])
    labels, _ = _bisect(X, order, starts, int(patch_size))
    # Split parts that are not connected: one search over the intra-part edges.
    # The intra-part graph is G without its cross-part entries (a filter of
    # G's arrays, cheaper than building a second graph from edges).
    rows = np.repeat(np.arange(n), np.diff(G.indptr))
    keep = labels[rows] == labels[G.indices]
    indptr = np.r_[0, np.cumsum(np.bincount(rows[keep], minlength=n))]
    inner = sp.csr_matrix((G.data[keep], G.indices[keep], indptr), shape=G.shape)
    _, pieces = connected_components(inner, directed=False)
    # Number the pieces by (part, lowest vertex), so neighbouring parts keep near numbers.
    first = np.full(int(pieces.max()) + 1, n, dtype=np.int64)
    np.minimum.at(first, pieces, np.arange(n))
    part_of = labels[first]
    rank = np.empty_like(first)
    rank[np.lexsort((first, part_of))] = np.arange(first.size)
    return rank[pieces]
