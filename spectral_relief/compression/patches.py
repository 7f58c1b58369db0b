"""Patch partition and patch eigenbases, from the connectivity alone.

Karni and Gotsman (2000) code large meshes patch by patch: each patch gets
the eigenbasis of its own uniform (graph) Laplacian, a small dense
eigenproblem.  Encoder and decoder both compute the partition and the bases
from the faces, with the same code, so nothing of them is stored.

The partition is a recursive median bisection of every component in the
space of hop distances to three landmarks (farthest-point picks); the
parts that come out disconnected are split into their connected pieces.
Every patch is therefore connected and holds at most ``patch_size``
vertices, which bounds the dense eigenproblems' memory (``patch_size**2``
floats) whatever the mesh: the old farthest-point partition put every
vertex that no seed reached into patch 0, and the bunny's 1,113
unreferenced vertices made that one patch of 35k vertices (a 10 GB dense
matrix, the OOM of issue 18).

Speed (issue 27, measured at 0.56M vertices): a patch that keeps a single
coefficient needs no eigensolve (its lowest eigenvector is the constant);
at the rates that matter on large scans that is most patches, and the
decoder's 4.8 s of eigensolves fall to none.  The bisection splits all the
parts of a level with one sort and the hop distances come from breadth-first
orders: the same labels as before, 1.8x faster.  The graph is the mesh's
vertex adjacency of :mod:`spectral_relief.meshops.topology`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import cast

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from ..meshops.topology import adjacency, unique_edges

__all__ = ["partition", "PatchBases", "patch_bases", "coefficients_per_patch", "MAX_PATCH_SIZE"]

#: Largest allowed ``patch_size``: a dense patch Laplacian of 4096 vertices
#: is 128 MB, its eigenvectors as much again.
MAX_PATCH_SIZE = 4096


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


@dataclass(frozen=True, eq=False)
class PatchBases:
    """The partition and the lowest eigenpairs of every patch's graph Laplacian.

    Depends on the connectivity only; build once and reuse it for several
    encodings.  Holds, per patch, the first ``counts[p]`` eigenvectors.

    Attributes
    ----------
    labels : (n,) int array
        Patch of every vertex.
    members : list of (n_p,) int arrays
        Vertices of each patch, ascending.
    values : list of (j_p,) float arrays
        Eigenvalues, ascending.
    vectors : list of (n_p, j_p) float arrays
        Orthonormal eigenvectors, canonical signs (largest entry positive).
    constant : (P,) bool array
        Patches whose basis is the constant vector ``1/sqrt(n_p)`` alone
        (one coefficient kept): computed, not solved for.
    """

    labels: np.ndarray
    members: list
    values: list
    vectors: list
    constant: np.ndarray

    @property
    def n_patches(self) -> int:
        """Number of patches ``P``."""
        return len(self.members)

    @property
    def sizes(self) -> np.ndarray:
        """Vertices per patch, ``(P,)`` int64."""
        return np.array([m.size for m in self.members], dtype=np.int64)


def coefficients_per_patch(sizes: np.ndarray, k: int) -> np.ndarray:
    """Coefficients kept per patch for a total of ``k`` (at least 1, at most ``n_p``)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    n = int(sizes.sum())
    mp = np.maximum(1, np.rint(k * sizes / max(n, 1)).astype(np.int64))
    return np.minimum(mp, sizes)


def _patch_eigen(Ap: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    import scipy.linalg as la

    Lp = np.diag(Ap.sum(axis=1)) - Ap
    # One LAPACK driver (MRRR) for every call, so that encoder and decoder
    # run the same code on the same numbers and get the same bits.
    w, U = la.eigh(Lp, subset_by_index=[0, m - 1], driver="evr", check_finite=False)
    j = np.argmax(np.abs(U), axis=0)
    U = U * np.where(U[j, np.arange(U.shape[1])] < 0, -1.0, 1.0)
    return w, np.ascontiguousarray(U)


def patch_bases(n: int, F, *, k: int, patch_size: int = 300, workers: int = 2,
                constant_dc: bool = True) -> PatchBases:
    """Partition and the first ``coefficients_per_patch(sizes, k)`` eigenpairs per patch.

    Parameters
    ----------
    n : int
        Number of vertices.
    F : (m, 3) int array
    k : int
        Total coefficients per coordinate (sets how many eigenpairs each patch needs).
    patch_size : int
        Largest patch, vertices.
    workers : int
        Threads over patches.  Each patch's solve runs with one BLAS thread
        and depends on nothing else, so the result does not depend on it.
    constant_dc : bool
        A patch that keeps one coefficient gets the exact constant vector
        without an eigensolve (``.srz`` version 3); False solves every patch
        as version 2 did, so that version-2 files decode to the same bits.

    Returns
    -------
    PatchBases
    """
    from threadpoolctl import threadpool_limits

    F = np.asarray(F, dtype=np.int64)
    E = unique_edges(F)
    labels = partition(n, F, patch_size=patch_size, edges=E)
    P = int(labels.max()) + 1 if n else 0
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(P + 1))
    members = [order[bounds[p]:bounds[p + 1]] for p in range(P)]
    sizes = np.diff(bounds)
    mp = coefficients_per_patch(sizes, k)
    const = (mp == 1) if constant_dc else np.zeros(P, dtype=bool)
    # Intra-patch edges of the patches to solve, grouped by patch, in patch-local numbering.
    E = E[(labels[E[:, 0]] == labels[E[:, 1]]) & ~const[labels[E[:, 0]]]]
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n) - bounds[labels[order]]
    elab = labels[E[:, 0]]
    eo = np.argsort(elab, kind="stable")
    ecut = np.searchsorted(elab[eo], np.arange(P + 1))
    El = rank[E[eo]]

    def solve(p: int | np.integer) -> tuple[np.ndarray, np.ndarray]:
        if const[p]:
            # A patch is connected, so its lowest eigenvector is the constant
            # one (eigenvalue 0): no eigensolve.  At the rates that matter on
            # large scans most patches keep only this coefficient.
            return np.zeros(1), np.full((int(sizes[p]), 1), 1.0 / np.sqrt(sizes[p]))
        Ap = np.zeros((int(sizes[p]), int(sizes[p])))
        e = El[ecut[p]:ecut[p + 1]]
        Ap[e[:, 0], e[:, 1]] = 1.0
        Ap[e[:, 1], e[:, 0]] = 1.0
        return _patch_eigen(Ap, int(mp[p]))

    res: list[tuple[np.ndarray, np.ndarray] | None] = [None] * P
    dense = np.flatnonzero(~const)
    for p in np.flatnonzero(const):
        res[p] = solve(p)
    with threadpool_limits(limits=1):
        if workers > 1 and dense.size > 1:
            with ThreadPoolExecutor(max_workers=workers) as ex:
                for p, r in zip(dense, ex.map(solve, dense)):
                    res[p] = r
        else:
            for p in dense:
                res[p] = solve(p)
    done = cast("list[tuple[np.ndarray, np.ndarray]]", res)
    return PatchBases(labels, members, [r[0] for r in done], [r[1] for r in done], const)
