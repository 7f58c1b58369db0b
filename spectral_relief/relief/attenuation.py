"""Visibility, attenuation points and their migration (DESIGN.md 4.3-4.5).

- :func:`visible_vertices`: a vertex is visible from the viewpoint when the
  first hit of the ray from the viewpoint toward it is the vertex itself,
  within a tolerance relative to the scene size (open3d ray casting, one
  batch of rays).
- :func:`attenuation_points`: k-means on the vertices' (x, y) into k
  clusters (scikit-learn; MiniBatchKMeans above ``minibatch_above``
  vertices; seeded); in each cluster the attenuation point is the visible
  vertex closest to the relief plane (smallest depth).  Clusters without a
  visible vertex get none.
- :func:`migrate`: the log-regularised migration of the seed method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..mesh import check_mesh_arrays

__all__ = ["visible_vertices", "cluster_xy", "attenuation_points", "migration_factors",
           "migrate", "Attenuation"]


def visible_vertices(V, F, viewpoint, *, tol: float = 1e-4, caster=None,
                     vertices=None) -> np.ndarray:
    """Which vertices the viewpoint sees.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    viewpoint : (3,) float array
        Outside the mesh.
    tol : float, default 1e-4
        Tolerance as a fraction of the bounding-box diagonal: a vertex is
        visible when the first hit along the ray from the viewpoint lies no
        more than ``tol * diagonal`` before the vertex.
    caster : spectral_relief.geometry.raycast.RayCaster, optional
        A caster built on ``(V, F)``, to reuse.
    vertices : (q,) int array, optional
        Test only these vertices (one ray each); the answer for each is the
        one the whole test gives.

    Returns
    -------
    (n,) bool array, or (q,) with ``vertices``
        Unreferenced vertices are never visible.
    """
    from ..geometry.raycast import RayCaster

    V, F = check_mesh_arrays(V, F)
    u = np.asarray(viewpoint, dtype=np.float64).reshape(3)
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) or 1.0
    referenced = np.zeros(V.shape[0], bool)
    referenced[F.reshape(-1)] = True
    if vertices is not None:
        vertices = np.asarray(vertices, dtype=np.int64).reshape(-1)
        referenced = referenced[vertices]
        D = V[vertices] - u
    else:
        D = V - u
    dist = np.linalg.norm(D, axis=1)
    rc = caster if caster is not None else RayCaster(V, F)
    t, _ = rc.cast(u, D)  # t in units of |D|: the vertex itself is at t = 1
    eps = tol * diag / np.maximum(dist, 1e-300)
    vis = t >= 1.0 - eps
    return vis & referenced & (dist > 0)


def cluster_xy(xy, k: int, *, seed: int = 0, minibatch_above: int = 200_000) -> np.ndarray:
    """k-means labels of 2D points (scikit-learn), seeded and reproducible.

    Parameters
    ----------
    xy : (n, 2) float array
    k : int
        Number of clusters, ``1 <= k <= n``.
    seed : int
    minibatch_above : int
        Use MiniBatchKMeans when there are more points than this.

    Returns
    -------
    (n,) int array
        Cluster index per point, in ``[0, k)``.

    Raises
    ------
    ParameterError
        When ``k`` is not in ``[1, n]``.
    """
    xy = np.asarray(xy, dtype=np.float64)
    n = xy.shape[0]
    if not 1 <= k <= n:
        raise ParameterError(f"k must be in [1, {n}] (the number of points), got {k}")
    if k == 1:
        return np.zeros(n, np.int64)
    from sklearn.cluster import KMeans, MiniBatchKMeans
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):  # k-means on 2 cores: threads only fight
        if n > minibatch_above:
            # Fit on a seeded sample of the points, then label them all: the
            # centres of 2D k-means settle long before every point is seen.
            rng = np.random.default_rng(seed)
            sample = xy[rng.choice(n, size=minibatch_above, replace=False)]
            km = MiniBatchKMeans(n_clusters=k, random_state=seed, n_init=3,
                                 batch_size=max(4096, 20 * k)).fit(sample)
            return km.predict(xy).astype(np.int64)
        km = KMeans(n_clusters=k, random_state=seed, n_init=1)
        return km.fit_predict(xy).astype(np.int64)


def attenuation_points(depth, labels, visible, k: int) -> tuple[np.ndarray, np.ndarray]:
    """In each cluster, the visible vertex closest to the relief plane.

    Parameters
    ----------
    depth : (n,) float array
        Distance of each vertex to the plane (its z in the relief frame).
    labels : (n,) int array
        Cluster of each vertex, in ``[0, k)``.
    visible : (n,) bool array
    k : int

    Returns
    -------
    clusters : (p,) int array
        The clusters that have a visible vertex, ascending.
    vertices : (p,) int array
        The chosen vertex of each (ties: the lowest index).
    """
    depth = np.asarray(depth, dtype=np.float64)
    idx = np.flatnonzero(visible)
    if idx.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    lab = np.asarray(labels, dtype=np.int64)[idx]
    d = depth[idx]
    d = np.where(np.isnan(d), np.inf, d)  # NaN last, as a sort would put it
    # Each cluster's smallest depth, then its first vertex at that depth (idx
    # ascends): 2.5 ms where a three-key lexsort took 37 ms (556k vertices,
    # 40% visible, 64 clusters).
    lo = int(lab.min())
    slot = lab - lo  # any integer labels, negative ones too
    dmin = np.full(int(slot.max()) + 1, np.inf)
    np.minimum.at(dmin, slot, d)
    at_min = np.flatnonzero(d == dmin[slot])
    clusters, first = np.unique(lab[at_min], return_index=True)
    return clusters.astype(np.int64), idx[at_min[first]].astype(np.int64)


def migration_factors(g) -> np.ndarray:
    """Compute the migration factors ``f_i = log(1 + g_i - min g) / log(1 + max g - min g)``.

    Parameters
    ----------
    g : (p,) float array
        ``g_i = |mu_i - d_i|`` of each attenuation point.

    Returns
    -------
    (p,) float array
        In [0, 1]; all 0 when every ``g`` is equal.
    """
    g = np.asarray(g, dtype=np.float64)
    if g.size == 0:
        return g.copy()
    lo, hi = g.min(), g.max()
    if hi == lo:
        return np.zeros_like(g)
    return np.log1p(g - lo) / np.log1p(hi - lo)


@dataclass(frozen=True)
class Attenuation:
    """The attenuation points and their migrated depths.

    Attributes
    ----------
    clusters, vertices : (p,) int arrays
        Cluster and vertex of each point.
    depth : (p,) float array
        ``d_i``: the point's distance to the plane.
    mean_visible_depth : (p,) float array
        ``mu_i``: mean distance of the cluster's visible vertices.
    g, f : (p,) float arrays
        ``g_i = |mu_i - d_i|`` and the migration factor ``f_i``.
    beta : (p,) float array
    new_depth : (p,) float array
        ``(1 - f_i) beta_i d_i``.
    """

    clusters: np.ndarray
    vertices: np.ndarray
    depth: np.ndarray
    mean_visible_depth: np.ndarray
    g: np.ndarray
    f: np.ndarray
    beta: np.ndarray
    new_depth: np.ndarray


def migrate(depth, labels, visible, k: int, *, beta=0.1) -> Attenuation:
    """Choose the attenuation points and migrate them toward the plane.

    Parameters
    ----------
    depth : (n,) float array
    labels : (n,) int array
        k-means clusters (:func:`cluster_xy`).
    visible : (n,) bool array
    k : int
    beta : float or (k,) float array, default 0.1
        Depth scale per cluster, > 0 (seed: ``s_i = [1, 1, beta_i]``).

    Returns
    -------
    Attenuation

    Raises
    ------
    ParameterError
        When a ``beta`` is not finite and positive.

    Notes
    -----
    Seed eq.: ``c'_i = (1 - f_i) (c_i o s_i)``; only the depth is scaled
    (read literally the product would also pull x and y toward the origin,
    which no figure of the seed shows).  Rough clusters (large ``g_i``) go all
    the way to the plane, flat ones keep ``beta_i`` of their depth.
    """
    depth = np.asarray(depth, dtype=np.float64)
    labels = np.asarray(labels)
    visible = np.asarray(visible, dtype=bool)
    b = np.broadcast_to(np.asarray(beta, dtype=np.float64), (k,))
    if not np.all(np.isfinite(b)) or np.any(b <= 0):
        raise ParameterError(f"beta must be > 0, got {beta!r}")
    clusters, verts = attenuation_points(depth, labels, visible, k)
    vl = labels[visible]
    sums = np.bincount(vl, weights=depth[visible], minlength=k)
    counts = np.bincount(vl, minlength=k)
    mu = sums[clusters] / counts[clusters]
    d = depth[verts]
    g = np.abs(mu - d)
    f = migration_factors(g)
    bi = b[clusters]
    return Attenuation(clusters=clusters, vertices=verts, depth=d, mean_visible_depth=mu,
                       g=g, f=f, beta=bi.copy(), new_depth=(1.0 - f) * bi * d)
