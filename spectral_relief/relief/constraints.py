"""Stages 4, 5 and 7 of the high relief: attenuation points and pseudo-edges.

The attenuation points, their migration, one constraint per part, and the
pseudo-edges between parts; the types they build (:class:`Constraints`,
:class:`PseudoEdges`) are in :mod:`spectral_relief.relief.constraint_types`.

Every function takes the arrays and the few numbers it uses.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .attenuation import Attenuation, cluster_xy, migrate
from .constraint_types import Constraints, PseudoEdges
from .parts import nearest_component_pairs

__all__ = ["Constraints", "PseudoEdges", "attenuation_constraints", "anchor_lost_parts",
           "nearest_pseudo_edges", "order_pseudo_edges", "push_parts_forward", "depth_ratio",
           "no_constraints"]


def attenuation_constraints(Vs: np.ndarray, vis: np.ndarray, part: np.ndarray, nparts: int, *,
                            k: int, beta, seed: int = 0, labels: np.ndarray | None = None
                            ) -> tuple[Constraints, np.ndarray]:
    """Build the constraints: attenuation points, their migration, one per part.

    k-means clusters (unless ``labels`` is given), attenuation points,
    migration, and a constraint for every part that got none.

    Parameters
    ----------
    Vs : (s, 3) float array
        The deformed scene in the relief frame.
    vis, part : (s,) arrays
        Visibility and part label of each vertex.
    nparts : int
    k, beta, seed :
        See :class:`~spectral_relief.relief.params.ReliefParams`.
    labels : (s,) int array, optional
        Cluster labels from an earlier call with the same ``k`` and ``seed``.

    Returns
    -------
    Constraints, labels
    """
    zs = Vs[:, 2]
    if labels is None:
        labels = cluster_xy(Vs[:, :2], k, seed=seed)
    att = migrate(np.maximum(zs, 0.0), labels, vis, k, beta=beta)
    C, C_depth = att.vertices, att.new_depth
    # Every part gets at least one constraint: its visible vertex closest to
    # the plane, migrated with its cluster's factor.
    has = np.zeros(nparts, bool)
    has[part[C]] = True
    extra_v = np.zeros(0, np.int64)
    if not has.all():
        vi = np.flatnonzero(vis & ~has[part])
        o = np.lexsort((vi, zs[vi], part[vi]))
        cs = part[vi][o]
        extra_v = vi[o][np.r_[True, cs[1:] != cs[:-1]]]
        cl_f = np.zeros(k)
        cl_f[att.clusters] = att.f
        beta_k = np.broadcast_to(np.asarray(beta, float), (k,))
        lab = labels[extra_v]
        extra_depth = (1.0 - cl_f[lab]) * beta_k[lab] * np.maximum(zs[extra_v], 0.0)
        C = np.concatenate([C, extra_v])
        C_depth = np.concatenate([C_depth, extra_depth])
    return Constraints(attenuation=att, vertices=C, depth=C_depth, extra=extra_v), labels


def no_constraints() -> Constraints:
    """Return an empty constraint set (a method without attenuation points: the envelope).

    Returns
    -------
    Constraints
        With no vertex.
    """
    e_i, e_f = np.zeros(0, np.int64), np.zeros(0)
    att = Attenuation(clusters=e_i, vertices=e_i, depth=e_f, mean_visible_depth=e_f, g=e_f,
                      f=e_f, beta=e_f, new_depth=e_f)
    return Constraints(attenuation=att, vertices=e_i, depth=e_f, extra=e_i)


def depth_ratio(Vs: np.ndarray, cons: Constraints, diag: float) -> float:
    """Return the migration's typical depth scale: median target over original depth.

    Parameters
    ----------
    Vs : (s, 3) float array
        The scene before the solve (its depths).
    cons : Constraints
        The migrated constraints (their ``depth`` targets).
    diag : float
        The scene's bounding-box diagonal (a floor on the depths divided by).

    Returns
    -------
    float
        In [0, 1].
    """
    zs = Vs[cons.vertices, 2]
    r = float(np.median(cons.depth / np.maximum(zs, 1e-12 * diag)))
    return min(max(r, 0.0), 1.0)


def nearest_pseudo_edges(Vs: np.ndarray, part: np.ndarray, cons: Constraints, *, diag: float,
                         weight: float, pairs: np.ndarray | None = None) -> PseudoEdges:
    """Build springs tying each part to its nearest parts.

    The springs keep the parts' offsets with the depth scaled as the migration
    scales it.

    Parameters
    ----------
    Vs : (s, 3) float array
        The deformed scene.
    part : (s,) int array
        Part label of each vertex.
    cons : Constraints
        The migrated constraints (they give the depth scale).
    diag : float
        The scene's diagonal.
    weight : float
        The springs' weight.
    pairs : (p, 2) int array, optional
        Earlier nearest-part pairs to reuse.

    Returns
    -------
    PseudoEdges
        Of kind ``"nearest"``.
    """
    if pairs is None:
        pairs = nearest_component_pairs(Vs, part)
    offsets = Vs[pairs[:, 0]] - Vs[pairs[:, 1]]
    offsets[:, 2] *= depth_ratio(Vs, cons, diag)
    return PseudoEdges(pairs=pairs, offsets=offsets, weight=float(weight), kind="nearest")


def overlap_pairs(Vs: np.ndarray, Fs: np.ndarray, vis: np.ndarray, part: np.ndarray,
                  viewpoint: np.ndarray, *, diag: float, per_pair: int = 16,
                  samples: int = 40000, seed: int = 0) -> np.ndarray:
    """Vertex pairs ``(front, behind)`` of different parts that overlap in the view.

    A ray from the viewer through a visible vertex is continued past it; when
    the next surface it meets belongs to another part, the visible vertex and
    the nearest corner of the triangle hit form a pair.  Visible vertices are
    sampled (at most ``samples``), and each ordered part pair keeps at most
    ``per_pair`` of its pairs, spread over the overlap (the closest gaps first).

    Parameters
    ----------
    Vs : (s, 3) float array
    Fs : (f, 3) int array
        The deformed scene.
    vis : (s,) bool array
        Visible vertices.
    part : (s,) int array
        Part label of each vertex.
    viewpoint : (3,) float array
        The eye.
    diag : float
        The scene's diagonal.
    per_pair : int
        Pairs kept per ordered part pair.
    samples : int
        Visible vertices cast at most.
    seed : int
        Seed of the sampling.

    Returns
    -------
    (p, 2) int64 array
        ``(front, behind)`` vertex pairs; none when no part covers another.
    """
    from ..geometry.raycast import RayCaster

    vi = np.flatnonzero(vis)
    if vi.size > samples:
        vi = np.sort(np.random.default_rng(seed).choice(vi, samples, replace=False))
    if not vi.size:
        return np.zeros((0, 2), np.int64)
    D = Vs[vi] - viewpoint
    dist = np.linalg.norm(D, axis=1)
    D = D / dist[:, None]
    start = Vs[vi] + D * (1e-4 * diag)
    t, tri = RayCaster(Vs, Fs).cast(start, D)
    hit = np.isfinite(t) & (tri >= 0)
    if not hit.any():
        return np.zeros((0, 2), np.int64)
    vi, t, tri, start, D = vi[hit], t[hit], tri[hit], start[hit], D[hit]
    corners = Fs[tri]
    p = start + t[:, None] * D
    dc = np.linalg.norm(Vs[corners] - p[:, None, :], axis=2)
    j = corners[np.arange(corners.shape[0]), dc.argmin(1)]
    other = part[j] != part[vi]
    vi, j = vi[other], j[other]
    if not vi.size:
        return np.zeros((0, 2), np.int64)
    gap = Vs[vi, 2] - Vs[j, 2]
    key = part[vi].astype(np.int64) * (int(part.max()) + 1) + part[j]
    o = np.lexsort((gap, key))
    key_s = key[o]
    starts = np.flatnonzero(np.r_[True, key_s[1:] != key_s[:-1]])
    counts = np.diff(np.r_[starts, key_s.size])
    # Up to per_pair evenly spread picks per part pair (smallest gap first).
    take = []
    for s0, c in zip(starts, counts):  # a loop over part pairs, not vertices
        m = min(c, per_pair)
        take.append(o[s0 + np.unique(np.linspace(0, c - 1, m).round().astype(np.int64))])
    sel = np.concatenate(take)
    return np.stack([vi[sel], j[sel]], axis=1).astype(np.int64)


def order_pseudo_edges(Vs: np.ndarray, Fs: np.ndarray, vis: np.ndarray, part: np.ndarray,
                       viewpoint: np.ndarray, cons: Constraints, *, diag: float, weight: float,
                       clearance: float, nearest: np.ndarray | None = None,
                       overlap: np.ndarray | None = None) -> PseudoEdges:
    """Springs that keep overlapping parts in their front-to-back order.

    Each overlap pair (:func:`overlap_pairs`) keeps a depth offset of its
    original gap scaled as the migration scales depth, and at least
    ``clearance`` times the visible depth range scaled the same way, so the
    part in front stays in front with a visible gap.  The nearest-part
    springs (:func:`nearest_pseudo_edges`) are included, so every part stays
    tied to the scene.

    Parameters
    ----------
    Vs, Fs, vis, part, viewpoint, cons, diag, weight
        As for :func:`overlap_pairs` and :func:`nearest_pseudo_edges`.
    clearance : float
        Least gap kept, as a share of the visible depth range.
    nearest : (p, 2) int array, optional
        Earlier nearest-part pairs to reuse.
    overlap : (q, 2) int array, optional
        Earlier :func:`overlap_pairs` to reuse.

    Returns
    -------
    PseudoEdges
    """
    near = nearest_pseudo_edges(Vs, part, cons, diag=diag, weight=weight, pairs=nearest)
    if overlap is None:
        overlap = overlap_pairs(Vs, Fs, vis, part, viewpoint, diag=diag)
    if not len(overlap):
        return near
    ratio = depth_ratio(Vs, cons, diag)
    zvis = Vs[vis, 2]
    min_gap = clearance * float(zvis.max() - zvis.min()) * ratio
    off = Vs[overlap[:, 0]] - Vs[overlap[:, 1]]
    off[:, 2] = np.maximum(off[:, 2] * ratio, min_gap)
    return PseudoEdges(pairs=np.concatenate([near.pairs, overlap]),
                       offsets=np.concatenate([near.offsets, off]), weight=float(weight),
                       kind="order", ordering=int(overlap.shape[0]))


def anchor_lost_parts(X: np.ndarray, Vs: np.ndarray, vis: np.ndarray, part: np.ndarray,
                      nparts: int, cons: Constraints, labels: np.ndarray, *, k: int, beta
                      ) -> Constraints | None:
    """Anchor the visible parts that the solve left wholly behind the plane.

    Such a part would vanish.  The constraints come back with each such part
    anchored by its visible vertex nearest the viewer at beta times its
    depth, or None when no part is lost.

    Parameters
    ----------
    X : (s, 3) float array
        The solve's relief, the plane at z = 0.
    Vs : (s, 3) float array
        The scene before the solve.
    vis : (s,) bool array
        The visible vertices.
    part : (s,) int array
        The part of each vertex, in ``[0, nparts)``.
    nparts : int
    cons : Constraints
        The constraints of the solve.
    labels : (s,) int array
        The k-means cluster of each vertex: an anchor takes its cluster's beta.
    k : int
        The number of clusters.
    beta : float or (k,) float array
        The depth scale per cluster.

    Returns
    -------
    Constraints or None
        ``cons`` with one anchor more per lost part that has a visible vertex
        not yet constrained; None when there is none.
    """
    C = cons.vertices
    zs = Vs[:, 2]
    part_front = np.full(nparts, -np.inf)
    np.maximum.at(part_front, part, X[:, 2])
    lost = np.flatnonzero(part_front <= 0)
    if not lost.size:
        return None
    vi = np.flatnonzero(vis & np.isin(part, lost) & ~np.isin(np.arange(Vs.shape[0]), C))
    o = np.lexsort((vi, -zs[vi], part[vi]))
    cs = part[vi][o]
    anchors = vi[o][np.r_[True, cs[1:] != cs[:-1]]] if vi.size else vi
    if not anchors.size:
        return None
    beta_k = np.broadcast_to(np.asarray(beta, float), (k,))
    return replace(cons, vertices=np.concatenate([C, anchors]),
                   depth=np.concatenate([cons.depth,
                                         beta_k[labels[anchors]] * np.maximum(zs[anchors], 0)]))


def push_parts_forward(X: np.ndarray, overlap: np.ndarray, part: np.ndarray, nparts: int, *,
                       min_gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Move parts forward, each as a whole, until they are in front where they overlap.

    For every overlap pair ``(front, behind)`` (:func:`overlap_pairs`) the
    front vertex's part must end at least ``min_gap`` in front of the behind
    vertex's part.  A part's depth translation costs nothing in the
    reconstruction's energy (it is in the null space of its Laplacian), so
    the parts are translated, not bent: pseudo-edges (``connect="order"``)
    reach the same order by bending the front part over the one behind (a
    flat sheet in front of a sphere took its imprint).  The shifts are the
    least ones, found by relaxing the constraints (at most ``nparts``
    rounds: a cycle of parts each in front of the next keeps the last
    round's shifts).

    Parameters
    ----------
    X : (s, 3) float array
        The reconstruction.
    overlap : (p, 2) int array
    part : (s,) int array
    nparts : int
    min_gap : float
        Least depth gap between overlapping parts (>= 0).

    Returns
    -------
    X_pushed : (s, 3) float array
    shift : (nparts,) float array
        The depth added to each part (>= 0).
    """
    shift = np.zeros(nparts)
    if not len(overlap) or nparts <= 1:
        return X, shift
    front, behind = overlap[:, 0], overlap[:, 1]
    pf, pb = part[front], part[behind]
    for _ in range(nparts):
        need = X[behind, 2] + shift[pb] + min_gap - X[front, 2]
        new = np.zeros(nparts)
        np.maximum.at(new, pf, need)
        if np.allclose(new, shift, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(X).max()))):
            break
        shift = new
    out = X.copy()
    out[:, 2] += shift[part]
    return out, shift
