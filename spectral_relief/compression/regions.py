"""The patch partition of ``.srz`` version 4: regions grown from evenly spaced seeds.

Every ``s``-th vertex (``s = patch_size / 2``, in the coded vertex order) is
a seed, and each vertex joins the seed it is fewest edges away from (ties:
the lower seed), by one breadth-first search from all seeds at once.  Such
graph Voronoi cells are compact and connected; a cell larger than
``patch_size`` is split again from its seed and its vertex farthest from it,
until none is.  Vertices that no seed reaches (components without a seed)
get seeds of their own in further rounds, isolated vertices are a patch
each.  Nothing is stored: the decoder grows the same regions from the
faces.

Why not the bisection of version 3 (:mod:`.bisection`)?  Measured on the
0.56M-vertex bunny with patches of at most 300 vertices, a patch replaced
by its mean position is 0.77% of the diagonal off (RMS) with these cells
(3,800 patches) and 1.20% with the bisection's (3,618), whose parts are
slabs between level sets of hop distances; and this search is a few numpy
passes over the faces' corners (one stable sort groups them by vertex),
where the bisection needs four graph searches, a sort per level and scipy's
sparse graphs (whose import alone is 0.2-0.4 s).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

__all__ = ["grow_regions", "Corners"]

#: Rounds of seeding unreached components before every remaining local
#: minimum of the vertex order becomes a seed (which reaches every component
#: at once, at the price of small patches): only meshes of many tiny pieces
#: get there.
_SEED_ROUNDS = 8


class Corners:
    """The vertices that follow each vertex in its faces, grouped by vertex.

    For every face corner, the next vertex of that face (``F[f, (j + 1) % 3]``
    for corner ``j``); one stable sort groups them by corner vertex.  Around
    an interior vertex these are all its neighbours, each once; along a
    boundary one is missing, but a search still reaches every vertex of a
    connected component, because every face is a directed 3-cycle.  Half the
    entries of a full neighbour list, and no de-duplication.

    Attributes
    ----------
    start : (n + 1,) int64 array
        Vertex ``v``'s successors are ``nbr[start[v]:start[v + 1]]``.
    nbr : (3 m,) int32 array (int64 above 2**31 vertices)
    """

    def __init__(self, n: int, F: np.ndarray):
        idx = np.int32 if n < 2**31 - 1 else np.int64
        flat = np.asarray(F).reshape(-1).astype(idx)
        order = np.argsort(flat, kind="stable")
        # the next corner of corner c is c + 1, or c - 2 at a face's last corner
        nxt = order + 1
        nxt[order % 3 == 2] -= 3
        self.nbr = flat[nxt]
        self.start = np.r_[0, np.cumsum(np.bincount(flat, minlength=n))].astype(np.int64)

    def degree(self) -> np.ndarray:
        """Count the face corners at each vertex, ``(n,)`` int64."""
        return np.diff(self.start)

    def around(self, verts: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Successors of ``verts``, each with the value of the vertex it follows."""
        s = self.start[verts]
        cnt = self.start[verts + 1] - s
        pos = np.arange(int(cnt.sum())) + np.repeat(s - (np.cumsum(cnt) - cnt), cnt)
        return self.nbr[pos], np.repeat(values, cnt)


def _grow(C: Corners, lab: np.ndarray, depth: np.ndarray, seeds: np.ndarray) -> None:
    """Breadth-first search from ``seeds`` (already labelled) into the vertices labelled -1.

    Each reached vertex takes the smallest label among the vertices of the
    previous level it follows in a face; ``depth`` gets the level.  Labelled
    vertices are walls.  In place.
    """
    big = np.iinfo(lab.dtype).max
    tmp = np.full(lab.size, big, dtype=lab.dtype)
    reached = np.zeros(lab.size, dtype=bool)
    front, level = seeds, 0
    depth[seeds] = 0
    while front.size:
        level += 1
        v, lv = C.around(front, lab[front])
        keep = lab[v] == -1
        v = v[keep]
        if not v.size:
            break
        np.minimum.at(tmp, v, lv[keep])
        reached[v] = True
        front = np.flatnonzero(reached)
        reached[front] = False
        lab[front] = tmp[front]
        depth[front] = level
        tmp[front] = big


def _spread(candidates: np.ndarray, patch_size: int) -> np.ndarray:
    # Seeds among the (ascending) candidates, evenly spaced, the first included:
    # one every patch_size / 2, or one alone when they fit in a patch.
    c = candidates.size
    count = 1 if c <= patch_size else -(-c // max(1, patch_size // 2))
    return candidates[(np.arange(count) * c) // count]


def grow_regions(n: int, F, *, patch_size: int, corners: Corners | None = None) -> np.ndarray:
    """Patch label per vertex: connected regions of at most ``patch_size`` vertices.

    Parameters
    ----------
    n : int
        Number of vertices.
    F : (m, 3) int array
        Faces; the vertex order is the coded order (it places the seeds).
    patch_size : int
        Largest patch; the seeds are ``patch_size / 2`` vertices apart.
    corners : Corners, optional
        ``Corners(n, F)``, when already built.

    Returns
    -------
    (n,) int64 array
        Labels in ``[0, P)``, numbered by their seed vertex (ascending).
        The same faces give the same labels (integer arithmetic only).
    """
    if patch_size < 2:
        raise ParameterError(f"patch_size must be >= 2, got {patch_size}")
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    C = Corners(n, F) if corners is None else corners
    idx = C.nbr.dtype
    lab = np.full(n, -1, dtype=idx)
    depth = np.zeros(n, dtype=np.int64)
    isolated = np.flatnonzero(C.degree() == 0)
    linked = np.flatnonzero(C.degree() > 0)
    seeds = np.sort(np.r_[isolated, _spread(linked, patch_size)
                          if linked.size else np.zeros(0, np.int64)]).astype(np.int64)
    lab[seeds] = np.arange(seeds.size)
    _grow(C, lab, depth, seeds)
    rounds = 0
    while (lab == -1).any():
        # Components no seed reached: seed them too (their search cannot
        # enter labelled vertices, which are all in other components).
        rest = np.flatnonzero(lab == -1)
        rounds += 1
        if rounds <= _SEED_ROUNDS:
            new = _spread(rest, patch_size)
        else:
            # every vertex below all the vertices it follows: the lowest
            # vertex of each component is one
            v, before = C.around(rest, rest)
            low = np.full(n, n, dtype=np.int64)
            np.minimum.at(low, v, before)
            new = rest[rest < low[rest]]
        lab[new] = np.arange(seeds.size, seeds.size + new.size)
        seeds = np.r_[seeds, new]
        _grow(C, lab, depth, new)
    # Split cells above patch_size from their seed and their farthest vertex.
    while True:
        sizes = np.bincount(lab, minlength=seeds.size)
        big = np.flatnonzero(sizes > patch_size)
        if not big.size:
            break
        verts = np.flatnonzero(np.isin(lab, big))
        cell = lab[verts]
        # farthest vertex of each big cell: largest depth, then lowest index
        o = np.lexsort((verts, -depth[verts], cell))
        far = verts[o[np.r_[0, np.flatnonzero(np.diff(cell[o])) + 1]]]
        old = seeds[big]
        # Regrow those cells alone: the other cells' vertices are labelled, so
        # the search does not enter them.
        lab[verts] = -1
        lab[old] = big
        lab[far] = np.arange(seeds.size, seeds.size + far.size)
        seeds = np.r_[seeds, far]
        _grow(C, lab, depth, np.r_[old, far])
    # Number the patches by their seed vertex.
    rank = np.empty(seeds.size, dtype=np.int64)
    rank[np.argsort(seeds, kind="stable")] = np.arange(seeds.size)
    return rank[lab]
