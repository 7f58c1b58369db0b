"""Patch partition and patch eigenbases, from the connectivity alone.

Karni and Gotsman (2000) code large meshes patch by patch: each patch gets
the eigenbasis of its own uniform (graph) Laplacian, a small dense
eigenproblem.  Encoder and decoder both compute the partition and the bases
from the faces, with the same code, so nothing of them is stored.  The
partition is :mod:`.regions` (version 4) or :mod:`.bisection` (versions 2
and 3); every patch is connected and holds at most ``patch_size`` vertices,
which bounds the dense eigenproblems' memory (``patch_size**2`` floats).

A patch that keeps a single coefficient needs no eigensolve (its lowest
eigenvector is the constant; version 3 on): at the rates that matter on
large scans that is most patches (issue 27: the decoder's 4.8 s of
eigensolves at 0.56M vertices fell to none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dcpredict import PatchGraph, patch_graph
from .format import MAX_PATCH_SIZE, VERSION
from .regions import Corners, grow_regions

__all__ = ["PatchBases", "patch_bases", "patch_labels", "coefficients_per_patch", "MAX_PATCH_SIZE"]


@dataclass(frozen=True, eq=False)
class PatchBases:
    """The partition and the lowest eigenpairs of every patch's graph Laplacian.

    Depends on the connectivity only; build once and reuse it for several
    encodings.  A patch that keeps one coefficient (``constant``) has the
    constant vector as its basis, which is not stored: its ``members`` and
    ``vectors`` entries are None (its vertices are ``labels == p``, its
    vector :meth:`basis`), so that a mesh of thousands of such patches costs
    no per-patch arrays.

    Attributes
    ----------
    labels : (n,) int array
        Patch of every vertex.
    sizes : (P,) int64 array
        Vertices per patch.
    constant : (P,) bool array
        Patches whose basis is the constant vector ``1/sqrt(n_p)`` alone.
    members : list of (n_p,) int arrays or None
        Vertices of each patch, ascending.
    values : list of (j_p,) float arrays
        Eigenvalues, ascending.
    vectors : list of (n_p, j_p) float arrays or None
        Orthonormal eigenvectors, canonical signs (largest entry positive).
    graph : PatchGraph or None
        The patch graph that predicts the DC coefficients (version 4; None
        before).
    """

    labels: np.ndarray
    sizes: np.ndarray
    constant: np.ndarray
    members: list
    values: list
    vectors: list
    graph: PatchGraph | None = None

    @property
    def n_patches(self) -> int:
        """Number of patches ``P``."""
        return int(self.sizes.size)

    def basis(self, p: int) -> np.ndarray:
        """Return patch ``p``'s basis, ``(n_p, j_p)`` (the constant vector computed)."""
        if self.constant[p]:
            return np.full((int(self.sizes[p]), 1), 1.0 / np.sqrt(self.sizes[p]))
        return self.vectors[p]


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


def _intra_edges(n: int, F, labels: np.ndarray, corners: Corners | None) -> np.ndarray:
    # Edges inside patches, repeats allowed (the Laplacians are built by assignment).
    if corners is not None:
        E = np.stack([np.repeat(np.arange(n), corners.degree()), corners.nbr], axis=1)
    else:
        from ..meshops.topology import unique_edges

        E = unique_edges(F)
    return E[labels[E[:, 0]] == labels[E[:, 1]]]


def patch_labels(n: int, F, *, patch_size: int, version: int = VERSION,
                 corners: Corners | None = None) -> np.ndarray:
    """Return the partition of a ``.srz`` file of ``version`` (see :func:`patch_bases`).

    Parameters
    ----------
    n : int
        Number of vertices.
    F : (m, 3) int array
    patch_size : int
        Largest patch, vertices.
    version : int
        4: :func:`.regions.grow_regions`; 2 and 3: :func:`.bisection.partition`
        (which needs scipy's sparse graphs, imported only then).
    corners : Corners, optional
        ``Corners(n, F)``, when already built (version 4).

    Returns
    -------
    (n,) int64 array
    """
    if version >= 4:
        return grow_regions(n, F, patch_size=patch_size, corners=corners)
    from .bisection import partition

    return partition(n, F, patch_size=patch_size)


def patch_bases(n: int, F, *, k: int, patch_size: int = 300, workers: int = 2,
                version: int = VERSION, labels: np.ndarray | None = None) -> PatchBases:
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
    version : int
        The ``.srz`` version whose bases to build: 4, regions grown from
        seeds (:func:`.regions.grow_regions`); 3, the bisection
        (:func:`.bisection.partition`) and the exact constant vector for a
        patch that keeps one coefficient; 2, the bisection and an eigensolve
        for every patch, so that version-2 files decode to the same bits.
    labels : (n,) int array, optional
        The partition, when already computed (:func:`patch_labels`).

    Returns
    -------
    PatchBases
    """
    F = np.asarray(F, dtype=np.int64)
    corners = Corners(n, F) if version >= 4 else None
    if labels is None:
        labels = patch_labels(n, F, patch_size=patch_size, version=version, corners=corners)
    P = int(labels.max()) + 1 if n else 0
    sizes = np.bincount(labels, minlength=P).astype(np.int64)
    mp = coefficients_per_patch(sizes, k)
    # A patch is connected, so its lowest eigenvector is the constant one
    # (eigenvalue 0): a patch that keeps one coefficient needs no eigensolve.
    const = (mp == 1) if version >= 3 else np.zeros(P, dtype=bool)
    zero = np.zeros(1)
    values: list = [zero] * P
    vectors: list = [None] * P
    members: list = [None] * P
    dense = np.flatnonzero(~const)
    if dense.size:
        # the vertices of the patches to solve, grouped by patch
        inside = np.flatnonzero(~const[labels])
        order = inside[np.argsort(labels[inside], kind="stable")]
        bounds = np.r_[0, np.cumsum(sizes[dense])]
        for i, p in enumerate(dense):
            members[p] = order[bounds[i]:bounds[i + 1]]
        for p, (w, U) in zip(dense, _solve_patches(n, F, labels, members, mp, dense, corners,
                                                   workers)):
            values[p], vectors[p] = w, U
    graph = patch_graph(labels, F) if corners is not None else None
    return PatchBases(labels, sizes, const, members, values, vectors, graph)


def _solve_patches(n: int, F, labels, members, mp, dense, corners, workers: int):
    """Solve for the eigenpairs of the patches ``dense``, in that order."""
    # scipy's LAPACK is loaded before the BLAS threads are limited: a library
    # loaded inside threadpool_limits is not limited, and its first solves
    # would then run on more threads and differ in their last bits from
    # every later call (a decoder in a fresh process against the encoder).
    from concurrent.futures import ThreadPoolExecutor

    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    P = mp.size
    solve_it = np.zeros(P, dtype=bool)
    solve_it[dense] = True
    E = _intra_edges(n, F, labels, corners)
    E = E[solve_it[labels[E[:, 0]]]]
    # patch-local numbering, edges grouped by patch
    rank = np.empty(n, dtype=np.int64)
    for p in dense:
        rank[members[p]] = np.arange(members[p].size)
    elab = labels[E[:, 0]]
    eo = np.argsort(elab, kind="stable")
    ecut = np.searchsorted(elab[eo], np.arange(P + 1))
    El = rank[E[eo]]

    def solve(p) -> tuple[np.ndarray, np.ndarray]:
        s = members[p].size
        Ap = np.zeros((s, s))
        e = El[ecut[p]:ecut[p + 1]]
        Ap[e[:, 0], e[:, 1]] = 1.0
        Ap[e[:, 1], e[:, 0]] = 1.0
        return _patch_eigen(Ap, int(mp[p]))

    with threadpool_limits(limits=1):
        if workers > 1 and dense.size > 1:
            with ThreadPoolExecutor(max_workers=workers) as ex:
                return list(ex.map(solve, dense))
        return [solve(p) for p in dense]
