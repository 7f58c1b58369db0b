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

from dataclasses import dataclass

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
    n = X.shape[0]
    parts = _partition(F, vis)
    if not parts.front.any() or not parts.movable.any():
        return X, 0
    eye = np.asarray(eye, float).reshape(3)
    floor = _band_floor(X, F, parts, gap)
    out = X.copy()
    moved = np.zeros(n, bool)
    if z_ref is not None and parts.band.any():
        idx, by = _contour_band_moves(out, F, parts, floor, z_ref, eye)
        _move_back(out, moved, idx, by, eye)
    idx, by = _ahead_moves(out, F, parts, floor, eye, gap)
    _move_back(out, moved, idx, by, eye)

    referenced = np.zeros(n, bool)
    referenced[F.reshape(-1)] = True
    shown = np.flatnonzero(vis & referenced)
    diag = float(np.linalg.norm(X.max(0) - X.min(0))) or 1.0
    cand = None
    for _ in range(rounds):
        idx, by, covered, cand = _covering_moves(out, F, parts, floor, eye, shown, cand,
                                                 gap=gap, tol=tol, diag=diag)
        if not idx.size:
            break
        _move_back(out, moved, idx, by, eye)
        shown = shown[covered]  # the others stay uncovered
    if not moved.any():
        return X, 0
    if spread > 0:
        out = _spread_moves(X, out, F, vis | moved, eye, rings=spread, L=L_uniform)
    return out, int(np.count_nonzero(np.any(out != X, axis=1)))


@dataclass(frozen=True, eq=False)
class _Partition:
    """Which faces were seen and which vertices may move (:func:`_partition`).

    Attributes
    ----------
    seen_face : (f, 3) bool array
        The visibility of each face's corners in the input.
    front : (f,) bool array
        Faces whose three corners were visible: the visible surface.
    movable : (s,) bool array
        Hidden vertices of the other faces.
    band : (s,) bool array
        The contour band: movable vertices that share a face with a visible one.
    """

    seen_face: np.ndarray
    front: np.ndarray
    movable: np.ndarray
    band: np.ndarray


def _partition(F: np.ndarray, vis: np.ndarray) -> _Partition:
    """Split the faces into the visible surface and the rest, and find the movable vertices.

    Parameters
    ----------
    F : (f, 3) int array
    vis : (s,) bool array
        Visibility of each vertex in the input.

    Returns
    -------
    _Partition
    """
    n = vis.shape[0]
    seen_face = vis[F]
    front = seen_face.all(axis=1)
    movable = np.zeros(n, bool)
    movable[F[~front].reshape(-1)] = True
    movable &= ~vis
    band = np.zeros(n, bool)
    band[F[seen_face.any(axis=1)].reshape(-1)] = True
    band &= movable
    return _Partition(seen_face=seen_face, front=front, movable=movable, band=band)


def _band_floor(X: np.ndarray, F: np.ndarray, parts: _Partition, gap: float) -> np.ndarray:
    """Return the depth below which no vertex of the contour band may go.

    The band goes no deeper than ``gap`` behind the deepest visible vertex it
    shares a face with: deeper, its partly seen faces open a pit at the
    outline.

    Parameters
    ----------
    X : (s, 3) float array
        The relief before any move.
    F : (f, 3) int array
    parts : _Partition
    gap : float

    Returns
    -------
    (s,) float array
        The floor of each band vertex; ``-inf`` elsewhere (no floor).
    """
    seen_z = np.where(parts.seen_face, X[F, 2], np.inf).min(axis=1)
    floor = np.full(X.shape[0], np.inf)
    np.minimum.at(floor, F.reshape(-1), np.repeat(seen_z, 3))
    return np.where(parts.band, floor - gap, -np.inf)


def _room(P: np.ndarray, floor: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Return how far each point may move back along its ray before it reaches its floor.

    Parameters
    ----------
    P : (k, 3) float array
        The points.
    floor : (k,) float array
        Their floors (:func:`_band_floor`).
    eye : (3,) float array
        The viewpoint.

    Returns
    -------
    (k,) float array
        Distances along the rays; ``inf`` where a move back does not lower the point.
    """
    R = P - eye
    dz = R[:, 2] / np.linalg.norm(R, axis=1)  # depth change per unit of move
    return np.where(dz < 0, (P[:, 2] - floor) / np.maximum(-dz, 1e-12), np.inf)


def _move_back(out: np.ndarray, moved: np.ndarray, idx: np.ndarray, by: np.ndarray,
               eye: np.ndarray) -> None:
    """Move the vertices ``idx`` of ``out`` back by ``by`` along their rays from ``eye``, in place.

    Parameters
    ----------
    out : (s, 3) float array
        The relief being corrected.
    moved : (s,) bool array
        The vertices moved so far; ``idx`` is added.
    idx, by : (k,) int and float arrays
        Distinct vertices and their distances along the rays.
    eye : (3,) float array
    """
    R = out[idx] - eye
    out[idx] += R * (by / np.linalg.norm(R, axis=1))[:, None]
    moved[idx] = True


def _contour_band_moves(out: np.ndarray, F: np.ndarray, parts: _Partition, floor: np.ndarray,
                        z_ref: np.ndarray, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 0: the band vertices that were behind their visible neighbours go to their floor.

    A band vertex that was behind every visible vertex it shares a face with
    in the input (a contour turning away) keeps that place; otherwise it
    stands as a rim once the sheet behind it goes back.

    Parameters
    ----------
    out : (s, 3) float array
        The relief.
    F, parts, floor, eye
        As for :func:`_ahead_moves`.
    z_ref : (s,) float array
        Depth in the input.

    Returns
    -------
    idx, by : (k,) int and float arrays
        The vertices to move and how far, along their rays.
    """
    n = out.shape[0]
    ref = np.where(parts.seen_face, z_ref[F], np.inf).min(axis=1)
    ref_v = np.full(n, np.inf)
    np.minimum.at(ref_v, F.reshape(-1), np.repeat(ref, 3))
    b = np.flatnonzero(parts.band & (z_ref < ref_v) & (out[:, 2] > floor))
    by = _room(out[b], floor[b], eye)
    ok = np.isfinite(by)
    return b[ok], by[ok]


def _ahead_moves(out: np.ndarray, F: np.ndarray, parts: _Partition, floor: np.ndarray,
                 eye: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: hidden vertices in front of the visible surface go ``gap`` behind it.

    Parameters
    ----------
    out : (s, 3) float array
        The relief.
    F : (f, 3) int array
    parts : _Partition
    floor : (s,) float array
        :func:`_band_floor`.
    eye : (3,) float array
    gap : float

    Returns
    -------
    idx, by : (k,) int and float arrays
        The movable vertices whose ray meets the visible surface beyond them,
        and how far they go along their rays (capped at the floor).
    """
    from ..geometry.raycast import RayCaster

    hidden = np.flatnonzero(parts.movable)
    D = out[hidden] - eye
    dist = np.linalg.norm(D, axis=1)
    t, _ = RayCaster(out, F[parts.front]).cast(eye, D)  # the vertex is at t = 1
    ahead = np.isfinite(t) & (t > 1.0)
    h = hidden[ahead]
    by = (t[ahead] - 1.0) * dist[ahead] + gap
    return h, np.clip(np.minimum(by, _room(out[h], floor[h], eye)), 0.0, None)


def _covering_moves(out: np.ndarray, F: np.ndarray, parts: _Partition, floor: np.ndarray,
                    eye: np.ndarray, shown: np.ndarray, cand: np.ndarray | None, *, gap: float,
                    tol: float, diag: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Step 2, one round: the movable corners of faces that cover a visible vertex go back.

    Every move is back along the vertex's own ray: the image of each face stays
    the same and its depth along any ray through it only grows.  So a vertex
    uncovered stays uncovered, and the faces along a covered vertex's ray are
    the same in every round: after the first, the rounds cast only the covered
    vertices against only those faces (at 2.2M vertices each full round rebuilt
    Embree's tree over 4.4M faces, 5.4 s).

    Parameters
    ----------
    out : (s, 3) float array
        The relief as moved so far.
    F, parts, floor, eye, gap
        As for :func:`_ahead_moves`.
    shown : (v,) int array
        The visible vertices still to check.
    cand : (c,) int array or None
        The faces the covered vertices' rays cross in front of them (found in
        the first round, None before it).
    tol : float
        Visibility tolerance, as a fraction of ``diag``.
    diag : float
        The bounding-box diagonal of the relief.

    Returns
    -------
    idx, by : (k,) int and float arrays
        The corners to move (none when nothing is covered any more) and how
        far, along their rays.
    covered : (v,) bool array
        Which of ``shown`` are covered.
    cand : (c,) int array or None
        The candidate faces for the next rounds.
    """
    from ..geometry.raycast import RayCaster
    from ..spectral.prolongation import barycentric_coordinates

    D = out[shown] - eye
    dist = np.linalg.norm(D, axis=1)
    if cand is None:
        caster = RayCaster(out, F)
        t, tri = caster.cast(eye, D)
    else:
        t, sub = RayCaster(out, F[cand]).cast(eye, D)
        tri = np.where(sub >= 0, cand[np.maximum(sub, 0)], -1)
    covered = (tri >= 0) & (t < 1.0 - tol * diag / dist)
    covered &= parts.movable[F[np.maximum(tri, 0)]].any(axis=1)
    if not covered.any():
        return np.zeros(0, np.int64), np.zeros(0), covered, cand
    if cand is None:
        # the faces a covered vertex's ray crosses in front of it (t < 1)
        cand = caster.crossed_faces(eye, D[covered], tmax=1.0)
        del caster
    tri, depth = tri[covered], (1.0 - t[covered]) * dist[covered] + gap
    corners = F[tri]
    w = np.where(parts.movable[corners], np.clip(barycentric_coordinates(
        out[corners], eye + t[covered, None] * D[covered]), 0.0, None), 0.0)
    # Moving the movable corners by depth / share moves the hit point by depth; the
    # floor on share keeps a corner that carries little of it from going far back.
    by = np.where(w > 0, (depth / np.maximum(w.sum(axis=1), 0.5))[:, None], 0.0)
    need = np.zeros(out.shape[0])
    np.maximum.at(need, corners.reshape(-1), by.reshape(-1))
    idx = np.flatnonzero(need > 0)
    by = np.clip(np.minimum(need[idx], _room(out[idx], floor[idx], eye)), 0.0, None)
    keep = by > 1e-12 * diag
    return idx[keep], by[keep], covered, cand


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
