"""The outline of a mesh seen along -z, traced from the mesh's own edges.

The region a mesh covers in the x-y plane is the union of its projected
triangles.  Orient every projected triangle counter-clockwise: the number of
triangles over a point is then the winding number of the sum of their
boundaries, and in that sum an edge whose two faces lie on either side of it
cancels.  What is left (:func:`contour_edges`) is the free boundary, once, and
the silhouette edges, where both faces fold to the same side, twice: a closed
edge chain, a few per cent of the edges, whose region of positive winding
is exactly the covered region.  :func:`outline_polygons` chains it into loops
(:func:`edge_loops`) and lets Clipper2 (through
:mod:`~spectral_relief.geometry.booleans`) resolve their crossings, so the
outline is the mesh's to rounding, at any size and without a grid.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from ..meshops.normals import face_cross

__all__ = ["contour_edges", "edge_loops", "outline_polygons"]


def contour_edges(V, F) -> np.ndarray:
    """Find the directed edges that bound the mesh's projection onto the x-y plane.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (c, 2) int64 array
        Directed edges ``(i, j)`` with the covered side on their left seen
        from +z; an edge that bounds two layers (a silhouette) appears twice.
        Every vertex has as many edges in as out.  Faces seen edge-on (zero
        projected area) cover nothing and are left out.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    cross = face_cross(V, F)[:, 2]  # twice the projected, signed area
    # Only edges between two "open" vertices can be contour edges.  A vertex
    # is closed when all its faces project with one orientation and every
    # edge out of it comes back in another face (the multisets of the next
    # and the previous corners agree: compared through two sums of random
    # weights, O(m) by bincount).  Then each of its edges has two faces on
    # either side of it and cancels.  This leaves a few per cent of the
    # edges to the sort below: 2.2 s -> 0.3 s on 3M faces.
    n = V.shape[0]
    s = np.sign(cross).astype(np.int64)
    corners = F.reshape(-1)
    pos = np.bincount(corners, weights=np.repeat(s > 0, 3), minlength=n)
    neg = np.bincount(corners, weights=np.repeat(s < 0, 3), minlength=n)
    deg = np.bincount(corners, minlength=n)
    w = np.random.default_rng(0).uniform(1.0, 2.0, size=(2, n))
    nxt, prv = F[:, [1, 2, 0]].reshape(-1), F[:, [2, 0, 1]].reshape(-1)
    bal = [np.bincount(corners, weights=wk[nxt] - wk[prv], minlength=n) for wk in w]
    closed = ((pos == deg) | (neg == deg)) & (np.abs(bal[0]) < 1e-9) & (np.abs(bal[1]) < 1e-9)
    keep = (cross != 0) & ~(closed[F[:, 0]] & closed[F[:, 1]] & closed[F[:, 2]])
    Fo = F[keep]
    flip = cross[keep] < 0
    Fo[flip] = Fo[flip][:, [0, 2, 1]]           # every projected face counter-clockwise
    i = Fo.T.reshape(-1)
    j = Fo[:, [1, 2, 0]].T.reshape(-1)
    both_open = ~closed[i] & ~closed[j]       # all the faces of such an edge are kept
    i, j = i[both_open], j[both_open]
    n = np.int64(n)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    key = lo * n + hi
    sign = np.where(i < j, 1, -1).astype(np.int64)
    keys, inv = np.unique(key, return_inverse=True)
    net = np.bincount(inv.reshape(-1), weights=sign, minlength=keys.size).astype(np.int64)
    nz = np.flatnonzero(net)
    k, m = keys[nz], net[nz]
    lo, hi = k // n, k % n
    # net > 0: lo -> hi, |net| times (1 at a free boundary, 2 at a silhouette).
    src = np.where(m > 0, lo, hi)
    dst = np.where(m > 0, hi, lo)
    reps = np.abs(m)
    return np.stack([np.repeat(src, reps), np.repeat(dst, reps)], axis=1)


def edge_loops(E) -> list[np.ndarray]:
    """Split a directed edge set with in-degree = out-degree everywhere into closed loops.

    Parameters
    ----------
    E : (c, 2) int array
        Directed edges ``(i, j)``.

    Returns
    -------
    list of int64 arrays
        Vertex indices of each loop in order (the last joins the first).
        Where a vertex has several edges out, the pairing of edges in and
        out is arbitrary: the loops may touch themselves, never open.

    Raises
    ------
    MeshError
        When some vertex has a different number of edges in and out.
    """
    E = np.asarray(E, dtype=np.int64).reshape(-1, 2)
    c = E.shape[0]
    if c == 0:
        return []
    by_src = np.argsort(E[:, 0], kind="stable")
    by_dst = np.argsort(E[:, 1], kind="stable")
    # With equal degrees, the sorted targets and the sorted sources are the
    # same sequence of vertices: the k-th edge into v is followed by the k-th
    # edge out of v.
    if not np.array_equal(E[by_dst, 1], E[by_src, 0]):
        raise MeshError("the edges do not form closed loops: "
                        "some vertex has more edges in than out")
    nxt = np.empty(c, np.int64)
    nxt[by_dst] = by_src
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    A = coo_matrix((np.ones(c, np.int8), (np.arange(c), nxt)), shape=(c, c))
    count, label = connected_components(A, directed=False)
    # Rank each edge along its loop by pointer doubling (log c vectorised
    # rounds): cut each loop before its smallest edge, then count the steps
    # to the cut.
    head = np.full(count, c, np.int64)
    np.minimum.at(head, label, np.arange(c))
    ptr = nxt.copy()
    ptr[nxt == head[label]] = -1
    dist = (ptr >= 0).astype(np.int64)
    live = ptr >= 0
    while live.any():
        p = ptr[live]
        dist[live] += dist[p]
        ptr[live] = ptr[p]
        live = ptr >= 0
    order = np.lexsort((-dist, label))
    cuts = np.flatnonzero(np.diff(label[order])) + 1
    return [E[idx, 0] for idx in np.split(order, cuts)]


def outline_polygons(V, F, *, edges=None) -> list[np.ndarray]:
    """Trace the exact outline of a mesh's projection onto the x-y plane.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    edges : (c, 2) int array, optional
        ``contour_edges(V, F)`` when already computed.

    Returns
    -------
    list of (k, 2) float64 arrays
        Non-overlapping contours of the covered region: outer ones
        counter-clockwise, holes clockwise.  Their corners are projected
        mesh vertices or crossings of projected edges.

    Raises
    ------
    MeshError
        When the mesh covers no area seen from +z.
    """
    from .booleans import fill_positive

    V = np.asarray(V, dtype=np.float64)
    E = contour_edges(V, F) if edges is None else edges
    polys = fill_positive([V[L, :2] for L in edge_loops(E)])
    if not polys:
        raise MeshError("the mesh covers no area seen from +z: it has no outline")
    return polys

