"""Hidden stays hidden.

The surface the viewer did not see must not come through the surface it saw.

The reconstruction keeps every vertex's differential coordinates, seen or not.
Where the scene is squeezed in depth, a hidden sheet (the back of a teapot's
rim, the far side of a handle) keeps its curvature and can end up in front of
the visible sheet it was behind; the viewer then sees a fold instead of the
surface that was there (teapot, front view: 28 of 1,248 visible vertices
covered after the reconstruction, most by triangles whose three corners were
hidden).  The hidden vertices do not show in the relief, so moving them back
along their ray from the viewer changes nothing the viewer is meant to see.
"""

from __future__ import annotations

import numpy as np

__all__ = ["keep_hidden_behind"]


def keep_hidden_behind(X: np.ndarray, F: np.ndarray, vis: np.ndarray, eye: np.ndarray, *,
                       gap: float, z_ref: np.ndarray | None = None, rounds: int = 4,
                       tol: float = 1e-4, spread: int = 3,
                       L_uniform=None) -> tuple[np.ndarray, int]:
    """Move hidden vertices that came in front of the visible surface back behind it.

    Each move is along the vertex's own ray from ``eye``, so its image in the
    view does not change:

    1. a hidden vertex whose ray meets the visible surface (the faces whose
       three corners were visible in the input) beyond the vertex goes to
       ``gap`` behind the hit;
    2. where a face with hidden corners now covers a visible vertex, those
       corners go back until the face passes ``gap`` behind the vertex
       (repeated up to ``rounds`` times, as a face moved back can uncover
       another that covers the vertex too).

    The contour band (hidden vertices that share a face with a visible one)
    goes no deeper than ``gap`` behind the deepest visible vertex it
    shares a face with: its faces are partly seen, and a deeper move opens a
    pit at the outline (seen on the cow's hooves).

    Parameters
    ----------
    X : (s, 3) float array
        The relief (after the depth budget).
    F : (f, 3) int array
    vis : (s,) bool array
        Visibility of each vertex in the input, seen from ``eye``.
    eye : (3,) float array
        The viewpoint, in the frame of ``X``.
    gap : float
        Distance behind the visible surface, along the ray (> 0).
    z_ref : (s,) float array, optional
        Depth in the input: a band vertex that was behind every visible vertex
        it shares a face with goes back behind them (step 0).
    rounds : int, default 4
    tol : float, default 1e-4
        Visibility tolerance, as a fraction of the bounding-box diagonal
        (that of :func:`~spectral_relief.relief.attenuation.visible_vertices`).

    spread : int, default 3
        Rings of hidden vertices around the moved ones that follow their
        moves smoothly (:func:`_spread_moves`); 0: none.
    L_uniform : (s, s) sparse matrix, optional
        The graph Laplacian of ``F``
        (:func:`~spectral_relief.operators.laplacian.uniform_laplacian`), when known: the
        spread uses it (built here otherwise).

    Returns
    -------
    X_out : (s, 3) float array
        ``X`` itself when no vertex moved, a corrected copy otherwise.
    moved : int
        Number of hidden vertices moved.
    """
    from ..geometry.raycast import RayCaster
    from ..spectral.prolongation import barycentric_coordinates

    n = X.shape[0]
    seen_face = vis[F]
    front = seen_face.all(axis=1)
    movable = np.zeros(n, bool)
    movable[F[~front].reshape(-1)] = True
    movable &= ~vis
    if not front.any() or not movable.any():
        return X, 0
    band = np.zeros(n, bool)
    band[F[seen_face.any(axis=1)].reshape(-1)] = True
    band &= movable
    eye = np.asarray(eye, float).reshape(3)
    out = X.copy()
    moved = np.zeros(n, bool)

    def back(idx: np.ndarray, by: np.ndarray) -> None:
        R = out[idx] - eye
        out[idx] += R * (by / np.linalg.norm(R, axis=1))[:, None]
        moved[idx] = True

    # The band goes no deeper than gap behind the deepest visible vertex it
    # shares a face with: deeper, its partly seen faces open a pit at the outline.
    seen_z = np.where(seen_face, X[F, 2], np.inf).min(axis=1)
    floor = np.full(n, np.inf)
    np.minimum.at(floor, F.reshape(-1), np.repeat(seen_z, 3))
    floor = np.where(band, floor - gap, -np.inf)

    def room(idx: np.ndarray) -> np.ndarray:  # move along the ray that reaches the floor
        R = out[idx] - eye
        dz = R[:, 2] / np.linalg.norm(R, axis=1)  # depth change per unit of move
        return np.where(dz < 0, (out[idx, 2] - floor[idx]) / np.maximum(-dz, 1e-12), np.inf)

    def capped(idx: np.ndarray, by: np.ndarray) -> np.ndarray:
        return np.clip(np.minimum(by, room(idx)), 0.0, None)

    # 0. The band keeps its place behind the visible vertices it shares faces with,
    # when it was behind all of them in the input (a contour turning away):
    # otherwise it stands as a rim once the sheet behind it goes back.
    if z_ref is not None and band.any():
        ref = np.where(seen_face, z_ref[F], np.inf).min(axis=1)
        ref_v = np.full(n, np.inf)
        np.minimum.at(ref_v, F.reshape(-1), np.repeat(ref, 3))
        b = np.flatnonzero(band & (z_ref < ref_v) & (out[:, 2] > floor))
        by = room(b)
        ok = np.isfinite(by)
        back(b[ok], by[ok])

    # 1. Hidden vertices in front of the visible surface.
    hidden = np.flatnonzero(movable)
    D = out[hidden] - eye
    dist = np.linalg.norm(D, axis=1)
    t, _ = RayCaster(out, F[front]).cast(eye, D)  # the vertex is at t = 1
    ahead = np.isfinite(t) & (t > 1.0)
    h = hidden[ahead]
    back(h, capped(h, (t[ahead] - 1.0) * dist[ahead] + gap))

    # 2. Faces with a movable corner that cover a visible vertex.
    referenced = np.zeros(n, bool)
    referenced[F.reshape(-1)] = True
    shown = np.flatnonzero(vis & referenced)
    diag = float(np.linalg.norm(X.max(0) - X.min(0))) or 1.0
    # Every move is back along the vertex's own ray: the image of each face stays
    # the same and its depth along any ray through it only grows.  So a vertex
    # uncovered stays uncovered, and the faces along a covered vertex's ray are
    # the same in every round: after the first, the rounds cast only the covered
    # vertices against only those faces (at 2.2M vertices each full round rebuilt
    # Embree's tree over 4.4M faces, 5.4 s).
    cand = None
    for _ in range(rounds):
        D = out[shown] - eye
        dist = np.linalg.norm(D, axis=1)
        if cand is None:
            caster = RayCaster(out, F)
            t, tri = caster.cast(eye, D)
        else:
            t, sub = RayCaster(out, F[cand]).cast(eye, D)
            tri = np.where(sub >= 0, cand[np.maximum(sub, 0)], -1)
        covered = (tri >= 0) & (t < 1.0 - tol * diag / dist)
        covered &= movable[F[np.maximum(tri, 0)]].any(axis=1)
        if not covered.any():
            break
        if cand is None:
            # the faces a covered vertex's ray crosses in front of it (t < 1)
            cand = caster.crossed_faces(eye, D[covered], tmax=1.0)
            del caster
        tri, depth = tri[covered], (1.0 - t[covered]) * dist[covered] + gap
        corners = F[tri]
        w = np.where(movable[corners], np.clip(barycentric_coordinates(
            out[corners], eye + t[covered, None] * D[covered]), 0.0, None), 0.0)
        # Moving the movable corners by depth / share moves the hit point by depth; the
        # floor on share keeps a corner that carries little of it from going far back.
        by = np.where(w > 0, (depth / np.maximum(w.sum(axis=1), 0.5))[:, None], 0.0)
        need = np.zeros(n)
        np.maximum.at(need, corners.reshape(-1), by.reshape(-1))
        idx = np.flatnonzero(need > 0)
        by = capped(idx, need[idx])
        idx, by = idx[by > 1e-12 * diag], by[by > 1e-12 * diag]
        if not idx.size:
            break
        back(idx, by)
        shown = shown[covered]  # the others stay uncovered
    if not moved.any():
        return X, 0
    if spread > 0:
        out = _spread_moves(X, out, F, vis | moved, eye, rings=spread, L=L_uniform)
    return out, int(np.count_nonzero(np.any(out != X, axis=1)))


def _spread_moves(X: np.ndarray, out: np.ndarray, F: np.ndarray, fixed: np.ndarray,
                  eye: np.ndarray, *, rings: int, L=None) -> np.ndarray:
    """Carry the moves over the hidden vertices near the moved ones.

    A moved vertex among unmoved hidden neighbours would stand as a spike (or
    leave them standing as one: the outline of a sheet moved back, seen on
    spot's and the teapot's solids).  The hidden vertices within ``rings``
    rings of a moved one take the harmonic interpolation of the moves (zero
    at visible vertices and beyond the rings), each along its own ray.
    """
    from ..operators.laplacian import uniform_laplacian
    from ..operators.solve import factorize

    dist = np.linalg.norm(out - eye, axis=1) - np.linalg.norm(X - eye, axis=1)  # >= 0
    L = (uniform_laplacian(X, F) if L is None else L).tocsr()
    A = (L != 0).astype(np.int32)  # the 1-ring and the vertex itself
    near = fixed & (dist > 0)
    for _ in range(rings):
        near = (A @ near.astype(np.int32)) > 0
    free = np.flatnonzero(near & ~fixed)
    if not free.size:
        return out
    Lff = L[free][:, free]
    rhs = -(L[free] @ dist)
    d = np.maximum(factorize(Lff.tocsc()).solve(rhs), 0.0)
    res = out.copy()
    R = X[free] - eye
    res[free] = X[free] + R * (d / np.linalg.norm(R, axis=1))[:, None]
    return res
