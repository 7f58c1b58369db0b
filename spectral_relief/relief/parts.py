"""Scenes of several parts: pseudo-edges that tie each part to its nearest parts.

Used by the high-relief pipeline's ``connect="nearest"`` (DESIGN.md 4.7): weak
springs between nearby parts keep their relative placement when the relief
is rebuilt from differential coordinates.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["nearest_component_pairs"]


def nearest_component_pairs(V: np.ndarray, labels: np.ndarray, *, samples: int = 256,
                            neighbours: int = 8) -> np.ndarray:
    """Vertex pairs joining each connected part to its nearest other parts.

    Each part is tied to its nearest neighbouring part, and the part graph is
    made connected by a minimum spanning tree over the nearest pairs.  Parts
    are represented by up to ``samples`` of their vertices (evenly by index),
    so the cost is O(parts * samples * log), not O(n^2).

    Parameters
    ----------
    V : (n, 3) float array
    labels : (n,) int array
        Part label of each vertex.
    samples : int
        Vertices per part searched at most.
    neighbours : int
        Nearest neighbours queried per sample.

    Returns
    -------
    (p, 2) int array
        Vertex pairs ``(i, j)`` with ``labels[i] != labels[j]``.
    """
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial import cKDTree

    ncomp = int(labels.max()) + 1 if labels.size else 0
    if ncomp < 2:
        return np.zeros((0, 2), np.int64)
    order = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[order], np.arange(ncomp))
    ends = np.r_[starts[1:], order.size]
    picks = []
    for c in range(ncomp):  # loop over parts, not vertices
        members = order[starts[c]:ends[c]]
        step = max(1, members.size // samples)
        picks.append(members[::step])
    S = np.concatenate(picks)
    tree = cKDTree(V[S])
    kq = min(neighbours * 4, S.size)
    dist, nb = tree.query(V[S], k=kq)
    src = np.repeat(np.arange(S.size), kq)
    dst = nb.reshape(-1)
    d = dist.reshape(-1)
    other = labels[S[src]] != labels[S[dst]]
    src, dst, d = src[other], dst[other], d[other]
    if src.size == 0:
        # Parts far apart relative to the sampling: fall back to part centroids.
        cent = np.stack([V[order[starts[c]:ends[c]]].mean(0) for c in range(ncomp)])
        D = np.linalg.norm(cent[:, None] - cent[None], axis=2)
        np.fill_diagonal(D, np.inf)
        mst = minimum_spanning_tree(sp.csr_matrix(D + 1e-12 * (D == 0)))
        ii, jj = mst.nonzero()
        reps = [order[starts[c]] for c in range(ncomp)]
        return np.array([[reps[a], reps[b]] for a, b in zip(ii, jj)], np.int64)
    ca, cb = labels[S[src]], labels[S[dst]]
    # Best pair per (part a, part b).
    key = np.minimum(ca, cb) * ncomp + np.maximum(ca, cb)
    o = np.lexsort((d, key))
    key_s = key[o]
    first = o[np.r_[True, key_s[1:] != key_s[:-1]]]
    pa, pb, pd = ca[first], cb[first], d[first]
    G = sp.coo_matrix((pd + 1e-12, (np.minimum(pa, pb), np.maximum(pa, pb))), shape=(ncomp, ncomp))
    mst = minimum_spanning_tree(G.tocsr()).tocoo()
    # The pairs keyed by part pair (sorted by key: ``first`` follows key_s).
    pk = np.minimum(pa, pb) * ncomp + np.maximum(pa, pb)
    chosen = np.searchsorted(pk, mst.row.astype(np.int64) * ncomp + mst.col)
    # Each part's nearest neighbour as well: the closest pair that involves it.
    part = np.concatenate([pa, pb])
    dist2 = np.concatenate([pd, pd])
    which = np.tile(np.arange(pa.size), 2)
    o2 = np.lexsort((dist2, part))
    nearest = which[o2][np.r_[True, part[o2][1:] != part[o2][:-1]]]
    j = first[np.unique(np.concatenate([chosen, nearest]))]
    pairs = np.stack([S[src[j]], S[dst[j]]], axis=1)
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
