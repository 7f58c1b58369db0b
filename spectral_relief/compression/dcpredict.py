"""Prediction of the patches' constant (DC) coefficients from their neighbours (version 4).

The DC coefficient of patch ``p`` is ``c_p = sqrt(n_p) x_p / step``, with
``x_p`` the patch's mean position: at the rates that matter on large scans
it is all a patch keeps, so its bits are most of the geometry.  Version 3
predicted it from the previous patch; version 4 predicts it from the
patch's neighbours in a breadth-first search over the patch graph (patches
that share an edge), level by level: from the mean position ``b`` of its
neighbours one level back, and the same mean ``bb`` of theirs, as
``b + (b - bb) / 2`` (the front moves on by about half its last step).
Measured on the 0.56M-vertex bunny (3,800 patches, bits 10): 8.4 bits a
coordinate against 12.2 from the previous patch, 8.7 from the mean of all
lower-numbered neighbours.  The first patch of each component (the
search's roots) is predicted from the previous root.

Encoder and decoder run the same per-level arithmetic on the same numbers
(sums in a fixed order), so the predictions agree bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PatchGraph", "patch_graph", "dc_residuals", "dc_values"]


@dataclass(frozen=True, eq=False)
class PatchGraph:
    """The breadth-first levels of the patch graph, as the DC prediction uses them.

    Attributes
    ----------
    sizes : (P,) int64 array
        Vertices per patch.
    level : (P,) int64 array
        Breadth-first level (0: a root, the lowest-numbered patch of its
        component).
    roots : (R,) int64 array
        The roots, ascending.
    back : (B, 2) int64 array
        Pairs ``(a, b)`` of neighbouring patches with ``level[a] = level[b] - 1``,
        sorted by ``(level[b], b, a)``.
    """

    sizes: np.ndarray
    level: np.ndarray
    roots: np.ndarray
    back: np.ndarray


def _distinct(x: np.ndarray) -> np.ndarray:
    # np.unique without its import of numpy.ma (0.03-0.07 s, measured)
    x = np.sort(x)
    return x[np.r_[True, x[1:] != x[:-1]]] if x.size else x


def patch_graph(labels: np.ndarray, F: np.ndarray) -> PatchGraph:
    """Build the patch graph (patches that share an edge of ``F``) and its levels.

    Parameters
    ----------
    labels : (n,) int array
        Patch of every vertex, ``[0, P)``.
    F : (m, 3) int array
        Faces.

    Returns
    -------
    PatchGraph
    """
    labels = np.asarray(labels, dtype=np.int64)
    P = int(labels.max()) + 1 if labels.size else 0
    L = labels[np.asarray(F)]
    keys = []
    for j in range(3):
        a, b = L[:, j], L[:, (j + 1) % 3]
        cross = a != b
        a, b = a[cross], b[cross]
        keys.append(np.minimum(a, b) * P + np.maximum(a, b))
    key = _distinct(np.concatenate(keys))
    lo, hi = key // P, key % P
    # symmetric CSR of the patch graph
    u, v = np.r_[lo, hi], np.r_[hi, lo]
    o = np.lexsort((v, u))
    u, v = u[o], v[o]
    start = np.searchsorted(u, np.arange(P + 1))
    level = np.full(P, -1, dtype=np.int64)
    roots = []
    nxt = 0
    while nxt < P:
        # a new component: breadth-first search from its lowest patch
        roots.append(nxt)
        level[nxt] = 0
        front, lv = np.array([nxt]), 0
        while front.size:
            lv += 1
            cnt = start[front + 1] - start[front]
            pos = np.arange(cnt.sum()) + np.repeat(start[front] - (np.cumsum(cnt) - cnt), cnt)
            w = _distinct(v[pos])
            front = w[level[w] == -1]
            level[front] = lv
        rest = np.flatnonzero(level[nxt:] == -1)
        nxt = nxt + int(rest[0]) if rest.size else P
    sizes = np.bincount(labels, minlength=P).astype(np.int64)
    back = np.stack([u, v], axis=1)
    back = back[level[back[:, 0]] == level[back[:, 1]] - 1]
    back = back[np.lexsort((back[:, 0], back[:, 1], level[back[:, 1]]))]
    return PatchGraph(sizes, level, np.asarray(roots, dtype=np.int64), back)


def _run(G: PatchGraph, c: np.ndarray, r: np.ndarray | None) -> np.ndarray:
    """Predictions of ``c`` (encoder, ``r`` None) or ``c`` itself from residuals ``r`` (decoder).

    Level by level; ``c`` is read (encoder) or filled (decoder) in place.
    """
    P = G.sizes.size
    root = np.sqrt(np.maximum(G.sizes, 1).astype(np.float64))
    pred = np.zeros((P, 3), dtype=np.int64)
    mean = np.zeros((P, 3))  # x_p / step of every decoded patch
    bmean = np.zeros((P, 3))  # the mean of its back neighbours' x (its own x for a root)
    # roots: from the previous root's mean position
    R = G.roots
    for i, p in enumerate(R):  # one per component
        if i:
            pred[p] = np.rint(mean[R[i - 1]] * root[p]).astype(np.int64)
        if r is not None:
            c[p] = r[p] + pred[p]
        mean[p] = c[p] / root[p]
        bmean[p] = mean[p]
    cut = np.searchsorted(G.level[G.back[:, 1]], np.arange(int(G.level.max(initial=0)) + 2))
    for lv in range(1, cut.size - 1):
        e = G.back[cut[lv]:cut[lv + 1]]
        if not e.size:
            continue
        b_of = e[:, 1]
        first = np.r_[0, np.flatnonzero(np.diff(b_of)) + 1]
        ps = b_of[first]
        cnt = np.diff(np.r_[first, b_of.size])[:, None]
        b = np.add.reduceat(mean[e[:, 0]], first, axis=0) / cnt
        bb = np.add.reduceat(bmean[e[:, 0]], first, axis=0) / cnt
        pred[ps] = np.rint((b + 0.5 * (b - bb)) * root[ps][:, None]).astype(np.int64)
        if r is not None:
            c[ps] = r[ps] + pred[ps]
        mean[ps] = c[ps] / root[ps][:, None]
        bmean[ps] = b
    return pred


def dc_residuals(c: np.ndarray, G: PatchGraph) -> np.ndarray:
    """Residuals ``c - prediction`` of the DC coefficients ``c`` ((P, 3) int64)."""
    c = np.asarray(c, dtype=np.int64)
    return c - _run(G, c.copy(), None)


def dc_values(r: np.ndarray, G: PatchGraph) -> np.ndarray:
    """Inverse of :func:`dc_residuals`: the DC coefficients from their residuals."""
    r = np.asarray(r, dtype=np.int64)
    c = np.zeros_like(r)
    _run(G, c, r)
    return c
