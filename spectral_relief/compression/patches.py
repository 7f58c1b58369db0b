"""Patch partition and patch eigenbases, from the connectivity alone.

Karni and Gotsman (2000) code large meshes patch by patch: each patch gets
the eigenbasis of its own uniform (graph) Laplacian, a small dense
eigenproblem.  Encoder and decoder both compute the partition and the bases
from the faces, with the same code, so nothing of them is stored.

The partition is a recursive graph bisection: a patch larger than
``patch_size`` is split at the median of the hop distance from a
pseudo-peripheral vertex (two breadth-first searches), and each half is split
into its connected components.  Every patch is therefore connected and holds
at most ``patch_size`` vertices, which bounds the dense eigenproblems' memory
(``patch_size**2`` floats) whatever the mesh: the old farthest-point
partition put every vertex that no seed reached into patch 0, and the
bunny's 1,113 unreferenced vertices made that one patch of 35k vertices
(a 10 GB dense matrix, the OOM of issue 18).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from ..meshops.topology import unique_edges

__all__ = ["partition", "PatchBases", "patch_bases", "coefficients_per_patch", "MAX_PATCH_SIZE"]

#: Largest allowed ``patch_size``: a dense patch Laplacian of 4096 vertices
#: is 128 MB, its eigenvectors as much again.
MAX_PATCH_SIZE = 4096


def _graph(size: int, E: np.ndarray) -> sp.csr_matrix:
    return sp.csr_matrix((np.ones(2 * E.shape[0]), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                         shape=(size, size))


def _farthest(d: np.ndarray, comp: np.ndarray, c: int) -> np.ndarray:
    # Per component, the vertex of largest d (lowest index on ties).
    o = np.lexsort((np.arange(d.size), -d, comp))
    return o[np.searchsorted(comp[o], np.arange(c))]


def partition(n: int, F, *, patch_size: int = 300, edges: np.ndarray | None = None) -> np.ndarray:
    """Patch label per vertex, from connectivity only (deterministic).

    Each vertex gets three coordinates: its hop distances to three landmarks
    of its connected component (farthest-point picks).  Each component is
    cut recursively at the median of its widest coordinate until no part
    exceeds ``patch_size`` (cuts along level sets of graph distances:
    compact, mostly connected parts), then parts that are not connected are
    split into their connected pieces.  Seven graph searches in all; the
    recursion itself is numpy on the coordinates.

    Parameters
    ----------
    n : int
        Number of vertices.
    F : (m, 3) int array
    patch_size : int
        Largest number of vertices in a patch, 16..4096.
    edges : (e, 2) int array, optional
        :func:`spectral_relief.meshops.topology.unique_edges` of ``F``, when already computed.

    Returns
    -------
    (n,) int64 array
        Labels in ``[0, n_patches)``; every patch is connected and has at
        most ``patch_size`` vertices.
    """
    from scipy.sparse.csgraph import connected_components, dijkstra

    if not 16 <= int(patch_size) <= MAX_PATCH_SIZE:
        raise ParameterError(f"patch_size must be in [16, {MAX_PATCH_SIZE}], got {patch_size}")
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    E = unique_edges(F) if edges is None else edges
    G = _graph(n, E)
    c, comp = connected_components(G, directed=False)
    order = np.argsort(comp, kind="stable")
    starts = np.searchsorted(comp[order], np.arange(c))
    d = dijkstra(G, indices=order[starts], unweighted=True, min_only=True)
    X = np.empty((n, 3))
    acc = np.full(n, np.inf)
    for i in range(3):
        marks = _farthest(d if i == 0 else acc, comp, c)
        X[:, i] = dijkstra(G, indices=marks, unweighted=True, min_only=True)
        acc = np.minimum(acc, X[:, i])
    labels = np.empty(n, dtype=np.int64)
    stack = np.split(order, starts[1:])[::-1]
    nxt = 0
    while stack:
        idx = stack.pop()
        if idx.size <= patch_size:
            labels[idx] = nxt
            nxt += 1
            continue
        Xi = X[idx]
        axis = int(np.argmax(Xi.max(axis=0) - Xi.min(axis=0)))
        o = np.lexsort((idx, Xi[:, axis]))  # by the coordinate, then vertex
        half = idx.size // 2
        stack.append(np.sort(idx[o[half:]]))
        stack.append(np.sort(idx[o[:half]]))
    # Split parts that are not connected: one search over the intra-part edges.
    inner = E[labels[E[:, 0]] == labels[E[:, 1]]]
    _, pieces = connected_components(_graph(n, inner), directed=False)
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
    """

    labels: np.ndarray
    members: list
    values: list
    vectors: list

    @property
    def n_patches(self) -> int:
        return len(self.members)

    @property
    def sizes(self) -> np.ndarray:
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


def patch_bases(n: int, F, *, k: int, patch_size: int = 300, workers: int = 2) -> PatchBases:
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
    # Intra-patch edges, grouped by patch, in patch-local numbering.
    E = E[labels[E[:, 0]] == labels[E[:, 1]]]
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n) - bounds[labels[order]]
    elab = labels[E[:, 0]]
    eo = np.argsort(elab, kind="stable")
    ecut = np.searchsorted(elab[eo], np.arange(P + 1))
    El = rank[E[eo]]

    def solve(p: int):
        Ap = np.zeros((int(sizes[p]), int(sizes[p])))
        e = El[ecut[p]:ecut[p + 1]]
        Ap[e[:, 0], e[:, 1]] = 1.0
        Ap[e[:, 1], e[:, 0]] = 1.0
        return _patch_eigen(Ap, int(mp[p]))

    with threadpool_limits(limits=1):
        if workers > 1 and P > 1:
            with ThreadPoolExecutor(max_workers=workers) as ex:
                res = list(ex.map(solve, range(P)))
        else:
            res = [solve(p) for p in range(P)]
    return PatchBases(labels, members, [r[0] for r in res], [r[1] for r in res])
