"""Clipping a relief at its plane, and closing it into a printable solid.

- :func:`clip_at_plane` removes what lies behind the relief plane ``z = 0``
  and cuts the triangles that cross it, so the relief meets the plane on a
  clean curve.  New vertices are shared between the two triangles of a cut
  edge, so the cut keeps the mesh connected.
- :func:`front_height_grid` samples the relief's front envelope as seen by
  the viewer (ray cast straight along -z on a regular grid): the heights of
  the heightfield solid (:mod:`~spectral_relief.geometry.printable`, which
  closes a relief into a printable solid) and of the quality figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import check_mesh_arrays

__all__ = ["clip_at_plane", "ClipResult", "front_height_grid", "is_watertight"]


@dataclass(frozen=True)
class ClipResult:
    """The clipped mesh and how it relates to the input.

    Attributes
    ----------
    vertices, faces : arrays
        The clipped mesh: kept input vertices first (in input order), then the
        new vertices on the plane.
    kept : (n,) bool array
        Input vertices kept (``z >= 0`` and used by a kept face).
    vertex_map : (n,) int array
        New index of each input vertex, -1 where removed.
    cut_vertices : int
        Vertices created on the plane.
    """

    vertices: np.ndarray
    faces: np.ndarray
    kept: np.ndarray
    vertex_map: np.ndarray
    cut_vertices: int


def clip_at_plane(V, F, *, check: bool = True) -> ClipResult:
    """Keep the part of the mesh with ``z >= 0``; cut crossing triangles at ``z = 0``.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    check : bool, default True
        Validate the arrays first; False is for callers that pass arrays
        they validated already (the relief pipeline, once per re-solve).

    Returns
    -------
    ClipResult

    Notes
    -----
    A triangle with one vertex behind the plane becomes a quad (two
    triangles), one with two behind becomes a smaller triangle; orientation is
    kept.  Vertices exactly on the plane count as in front.  Fully vectorised.
    """
    if check:
        V, F = check_mesh_arrays(V, F)
    n = V.shape[0]
    z = V[:, 2]
    behind = z < 0
    fb = behind[F]                      # (m, 3)
    # corners behind per face; three int8 adds: 1 ms for 1.1M faces, where
    # fb.sum(axis=1) took 15 ms
    i8 = fb.view(np.int8)
    nb = i8[:, 0] + i8[:, 1] + i8[:, 2]
    # Faces with a repeated corner have no area and are dropped, as the cut
    # faces that collapse are below (three column compares: a few ms).
    keep_whole = F[(nb == 0) & (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    # Only faces with one or two corners behind are cut: work on those alone
    # (a few percent of the faces), not on every edge of the mesh.
    part = np.flatnonzero((nb > 0) & (nb < 3))
    Fp, fbp, nbp = F[part], fb[part], nb[part]
    mp = part.size
    # Cut edges: each edge with one end behind and one in front gets one new
    # vertex, shared by the faces on both sides of the edge.
    E = np.concatenate([Fp[:, [0, 1]], Fp[:, [1, 2]], Fp[:, [2, 0]]])
    crossing = behind[E[:, 0]] != behind[E[:, 1]]
    Ec = np.sort(E[crossing], axis=1)
    uniq, inv = np.unique(Ec, axis=0, return_inverse=True)
    uniq = uniq.reshape(-1, 2)
    za, zb = z[uniq[:, 0]], z[uniq[:, 1]]
    t = za / (za - zb)
    P = V[uniq[:, 0]] + t[:, None] * (V[uniq[:, 1]] - V[uniq[:, 0]])
    P[:, 2] = 0.0
    edge_vertex = np.full(E.shape[0], -1, dtype=np.int64)
    edge_vertex[np.flatnonzero(crossing)] = n + inv.reshape(-1)
    # An edge whose front end lies exactly on the plane is cut at that very
    # vertex: reuse it rather than make a duplicate (and zero-area faces).
    on_plane_end = np.where(za == 0.0, uniq[:, 0], np.where(zb == 0.0, uniq[:, 1], -1))
    reuse = on_plane_end >= 0
    if reuse.any():
        per_edge = on_plane_end[inv.reshape(-1)]
        hit = np.flatnonzero(crossing)[per_edge >= 0]
        edge_vertex[hit] = per_edge[per_edge >= 0]
    # ev[f, j]: new vertex on edge j of cut face f (edge j runs from corner j to j+1).
    ev = edge_vertex.reshape(3, mp).T

    new_faces = []
    for count in (1, 2):
        sel = np.flatnonzero(nbp == count)
        if sel.size == 0:
            continue
        corners = Fp[sel]
        flags = fbp[sel]
        # Rotate each face so that corner 0 is the odd one out: the single
        # vertex behind (count 1) or the single vertex in front (count 2).
        odd = flags if count == 1 else ~flags
        r = np.argmax(odd, axis=1)
        rot = (np.arange(3)[None, :] + r[:, None]) % 3
        c = np.take_along_axis(corners, rot, axis=1)
        e = np.take_along_axis(ev[sel], rot, axis=1)  # e0: c0-c1, e1: c1-c2, e2: c2-c0
        if count == 1:  # c0 behind: quad (e0, c1, c2, e2)
            new_faces.append(np.stack([e[:, 0], c[:, 1], c[:, 2]], 1))
            new_faces.append(np.stack([e[:, 0], c[:, 2], e[:, 2]], 1))
        else:           # only c0 in front: triangle (c0, e0, e2)
            new_faces.append(np.stack([c[:, 0], e[:, 0], e[:, 2]], 1))
    if new_faces:
        Fc = np.concatenate(new_faces)
        # Cut faces that collapsed onto a reused on-plane vertex have no area.
        Fc = Fc[(Fc[:, 0] != Fc[:, 1]) & (Fc[:, 1] != Fc[:, 2]) & (Fc[:, 2] != Fc[:, 0])]
        Fn = np.concatenate([keep_whole, Fc])
    else:
        Fn = keep_whole
    Vall = np.vstack([V, P])
    used = np.zeros(Vall.shape[0], bool)
    used[Fn.reshape(-1)] = True
    remap = np.full(Vall.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(int(used.sum()))
    kept = used[:n]
    return ClipResult(vertices=Vall[used], faces=remap[Fn], kept=kept,
                      vertex_map=remap[:n], cut_vertices=int(used[n:].sum()))


def front_height_grid(V, F, resolution: int = 512
                      ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Ray cast the front envelope of a mesh seen along -z, on a regular x-y grid.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    resolution : int
        Grid points on the long side of the x-y bounding box.

    Returns
    -------
    height : (H, W) float array
        Height of the first hit from above (0 where no ray hits), row 0 at
        the largest y.
    mask : (H, W) bool array
        Where a ray hit the mesh.
    pixel : float
        Grid spacing.
    lo : (3,) float array
        Bounding-box minimum (the grid's column 0 is at ``x = lo[0]``, its
        last row at ``y = lo[1]``).
    """
    from .raycast import RayCaster

    lo, hi = V.min(axis=0), V.max(axis=0)
    ext = np.maximum(hi[:2] - lo[:2], 1e-12)
    pixel = float(ext.max() / (resolution - 1))
    W = int(np.ceil(ext[0] / pixel)) + 1
    H = int(np.ceil(ext[1] / pixel)) + 1
    xs = lo[0] + pixel * np.arange(W)
    ys = lo[1] + pixel * (H - 1 - np.arange(H))   # row 0 is the top (largest y)
    gx, gy = np.meshgrid(xs, ys)
    top = float(hi[2]) + 1.0 + float(np.linalg.norm(hi - lo))
    caster = RayCaster(V, F)
    down = np.array([0.0, 0.0, -1.0])
    # Each grid point is the median of a 3 x 3 pattern of rays over its cell:
    # a wall or rim thinner than a cell (the open rim of a scan, a fold at a
    # silhouette) is hit by a single ray of a plain grid and stood out of the
    # solid as a one-point needle; the median keeps every feature that covers
    # at least half of a cell and drops what is thinner than the grid can hold.
    offsets = (np.arange(3) - 1.0) * (pixel / 3.0)
    samples = []
    for dy in offsets:
        for dx in offsets:
            origins = np.stack([gx.ravel() + dx, gy.ravel() + dy, np.full(gx.size, top)], axis=1)
            t, _ = caster.cast(origins, down)
            samples.append(np.where(np.isfinite(t), top - t, -np.inf))
    S = np.stack(samples)
    hits = np.isfinite(S).sum(axis=0)
    mask = (hits >= 5).reshape(H, W)
    S.sort(axis=0)  # misses (-inf) first; the median of the hits among the 9
    idx = 9 - hits + (hits - 1) // 2
    height = S[np.clip(idx, 0, 8), np.arange(S.shape[1])].reshape(H, W)
    height = np.where(mask, height, 0.0)
    return height, mask, pixel, lo


def is_watertight(V, F) -> bool:
    """Tell whether every edge has exactly two faces and every vertex one fan.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    bool
        True for a closed, edge- and vertex-manifold mesh.
    """
    from ..meshops import topology

    _, counts = topology.edge_face_counts(F)
    return bool(counts.size and np.all(counts == 2)
                and topology.non_manifold_vertex_count(len(V), F) == 0)
