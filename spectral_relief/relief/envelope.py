"""The envelope relief (the default high-relief method; issue 24).

The visible surface is the bas relief's gradient-domain compression
(Weyrich et al. 2007) of the scene's front envelope, carried onto the mesh;
the hidden surface is rebuilt behind it from its differential coordinates:

1. the deformed scene, in the relief frame, is seen from +z on a grid
   (:func:`~spectral_relief.relief.envelope_map.front_map`);
2. the map's slopes are compressed as the bas relief's are (silhouette edges
   cut, magnitudes ``log(1 + alpha x) / alpha``), a cut edge keeps a step of
   ``gap`` of the depth in the direction of the input's step, so a part that
   covers another across a depth gap stays in front of it; continuous contact
   has no cut edge and so no step; Poisson reintegration with the background
   at the plane; where that makes more of the figure steep than the input
   is, the steepest slopes are capped (:mod:`~spectral_relief.relief.steep`);
   scaled to the depth budget;
3. each vertex that is the first hit of the vertical ray through it takes the
   compressed height at its (x, y) plus its sub-grid detail (its depth minus
   the map there, times the compression ratio);
4. the other vertices solve ``L_hh z_h = s delta_h - L_hv z_v`` (uniform
   Laplacian, one factorisation per session, ``s`` the compression ratio):
   the hidden surface, undercuts and all, keeps its shape behind the new
   envelope, and is then held a little behind it.

Only z changes: the forced perspective's image (x, y) is kept exactly.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from ..basrelief.gradients import compressed_gradients
from ..basrelief.poisson import divergence_rhs, poisson_solve
from .envelope_map import FrontMap, front_map, map_max, openings, sample_map, top_visible
from .steep import limit_steep_slopes

__all__ = ["EnvelopeScene", "compress_envelope", "envelope_relief", "HIDDEN_CLAMP"]

#: Hidden vertices the rebuild brings in front of the compressed envelope go
#: this share of the depth behind it (proto24: 0.01).
HIDDEN_CLAMP = 0.01
#: A cut edge gets the ``gap`` step only where the map jumps by more than this
#: share of its depth range across it (an occlusion, not a steep slope).
JUMP = 0.02
# Sampling: a map corner is on a vertex's side of a step when their heights
# differ by less than this many pixels times the silhouette slope.
_SIDE_PIXELS = 2.0


def compress_envelope(h: np.ndarray, mask: np.ndarray, pixel: float, *, alpha: float,
                      silhouette: float, gap: float, target: float) -> tuple[np.ndarray, dict]:
    """Compress a height map as the bas relief does, with a step kept at its cuts.

    Parameters
    ----------
    h : (H, W) float array
        Heights, in the units of ``pixel`` (0 off the mask).
    mask : (H, W) bool array
    pixel : float
        Grid spacing.
    alpha : float
        Slope compression ``log(1 + alpha x) / alpha`` (>= 0; 0: none).
    silhouette : float
        Slopes above this are depth discontinuities (cut).
    gap : float
        Step kept across every cut edge, as a share of ``target``, in the
        direction of the input's step (>= 0).  It is imposed in the least-squares
        sense: where a cut is surrounded by continuous surface it spreads.
    target : float
        Height of the result's highest point (> 0); the background is at 0.

    Returns
    -------
    Hc : (H, W) float array
        In ``[0, target]`` on the mask, 0 off it.
    info : dict
        ``cut_edges``, ``poisson_iterations``, ``step_slope``, and
        :func:`~spectral_relief.relief.steep.limit_steep_slopes`'s
        ``steep_input``, ``steep_relief``, ``slope_cap``.
    """
    gx, gy, _, _, cx, cy, sx, sy = compressed_gradients(h, mask, pixel_size=pixel, alpha=alpha,
                                                        silhouette=silhouette)
    H0, i0 = poisson_solve(mask, divergence_rhs(gx, gy), method="multigrid", tol=1e-10)
    # No steep flanks that the input does not have (relief.steep, issue 24's steps).
    gx, gy, H0, steep = limit_steep_slopes(h / pixel, mask, gx, gy, H0)
    ncut = int(np.count_nonzero(cx) + np.count_nonzero(cy))
    iters = int(i0.get("iterations") or 0)
    g = 0.0
    if gap > 0 and ncut:
        # One step per crossing of a discontinuity: a steep wall spans several
        # cut edges in a row, and only the first of each run (same sign) gets
        # the step, so its size does not grow with the wall's width.
        # A part covering another jumps in one grid step; a steep but
        # continuous surface (a cheek seen near its outline) climbs by many
        # small ones: only jumps above JUMP of the depth range count.
        rng = float(np.ptp(h[mask]))
        jx = np.abs(np.diff(h, axis=1)) > JUMP * rng
        jy = np.abs(np.diff(h, axis=0)) > JUMP * rng
        ux = sx * jx * ~np.pad((sx[:, 1:] == sx[:, :-1]) & (sx[:, 1:] != 0), ((0, 0), (1, 0)))
        uy = sy * jy * ~np.pad((sy[1:, :] == sy[:-1, :]) & (sy[1:, :] != 0), ((1, 0), (0, 0)))
        # Poisson is linear: the solve with a slope g on those edges is
        # H0 + g H1 (heights in slope-times-pixel units, as the bas relief's).
        # After scaling to the target the step is g * target / span(g); the
        # fixed point g = gap * span(g) keeps it at gap * target.  The steps may
        # take at most half the span.
        H1, i1 = poisson_solve(mask, divergence_rhs(ux, uy), method="multigrid", tol=1e-10)
        iters += int(i1.get("iterations") or 0)
        a0, a1 = H0[mask], H1[mask]

        def span(g):
            v = a0 + g * a1
            return float(v.max() - min(0.0, float(v.min())))

        g_cap = span(0.0) / max(float(np.ptp(a1)), 1e-300)
        for _ in range(100):
            g_new = min(gap * span(g), g_cap)
            if abs(g_new - g) <= 1e-9 * max(g_new, 1e-300):
                break
            g = g_new
        H0 = H0 + g * H1
    lo = min(0.0, float(H0[mask].min()))
    Hc = np.where(mask, H0 - lo, 0.0)
    top = float(Hc[mask].max())
    Hc = Hc * (target / top) if top > 0 else Hc
    return Hc, {"cut_edges": ncut, "poisson_iterations": iters, "step_slope": g, **steep}


class EnvelopeScene:
    """What the envelope method reuses across solves of one scene.

    Caches the front map per grid resolution, the vertices seen from +z, and
    the factorisation of the hidden block ``L_hh`` of the uniform Laplacian
    (shifted by ``1e-9`` of its largest diagonal entry, so that a part with
    no vertex seen from +z keeps its own scaled depth instead of being
    singular).  The scene's z may be shifted between solves (the plane
    offset): the map follows by a constant.

    Parameters
    ----------
    V : (n, 3) float array
        The deformed scene in the relief frame.
    F : (m, 3) int array
    L : (n, n) sparse matrix
        The uniform Laplacian of ``(V, F)``.
    vis_tol : float
        Visibility tolerance, a share of the bounding-box diagonal.
    backend : str
        Sparse factorisation backend (:func:`~spectral_relief.operators.solve.factorize`).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, L, *, vis_tol: float = 1e-4,
                 backend: str = "auto"):
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.L = sp.csr_matrix(L)
        self.backend = backend
        self._maps: dict[int, FrontMap] = {}
        self._caster: object | None = None
        self.diag = float(np.linalg.norm(self.V.max(0) - self.V.min(0)))
        fm = self.front(64)
        self.visible = top_visible(self.V, self.F, self._caster, fm.top, vis_tol * self.diag)
        self.hidden = np.flatnonzero(~self.visible)
        self.fixed = np.flatnonzero(self.visible)
        self._factor: Any = None  # the backend's factor of L_hh, built on first use
        self._Lhv: Any = None

    def front(self, resolution: int) -> FrontMap:
        """Return the front map at this resolution (cached).

        Parameters
        ----------
        resolution : int
            Grid points on the long side.

        Returns
        -------
        FrontMap
        """
        if resolution not in self._maps:
            self._maps[resolution], self._caster = front_map(self.V, self.F, resolution,
                                                             caster=self._caster)
        return self._maps[resolution]

    def rebuild_hidden(self, z: np.ndarray, z_fixed: np.ndarray, scale: float) -> np.ndarray:
        """Solve the depths of every vertex from the fixed ones.

        The fixed ones are set to ``z_fixed``, the hidden ones come from
        ``L_hh z_h = scale delta_h - L_hv z_fixed`` with ``delta = L z``.

        Parameters
        ----------
        z : (n,) float array
            The scene's depths (the plane shift does not change ``delta``).
        z_fixed : (v,) float array
            New depths of ``self.fixed``.
        scale : float
            Scale of the hidden differential coordinates (the compression ratio).

        Returns
        -------
        (n,) float array
        """
        from ..operators.solve import factorize

        out = np.empty(z.size)
        out[self.fixed] = z_fixed
        h = self.hidden
        if h.size == 0:
            return out
        Lh = self.L[h]
        eps = 1e-9 * float(self.L.diagonal().max())
        if self._factor is None:
            A = (Lh[:, h] + eps * sp.identity(h.size, format="csr")).tocsc()
            self._factor = factorize(A, backend=self.backend)
            self._Lhv = Lh[:, self.fixed]
        delta = Lh @ z
        rhs = scale * delta - self._Lhv @ z_fixed + eps * scale * z[h]
        out[h] = self._factor.solve(rhs)
        return out


def envelope_relief(V: np.ndarray, F: np.ndarray, *, depth: float | None, alpha: float = 2.0,
                    silhouette: float = 5.0, gap: float = 0.02, resolution: int = 800,
                    L=None, scene: EnvelopeScene | None = None, backend: str = "auto"
                    ) -> tuple[np.ndarray, np.ndarray, dict]:
    """High relief whose visible surface is the compressed front envelope.

    Parameters
    ----------
    V : (n, 3) float array
        The deformed scene in the relief frame (the plane at ``z = 0``, the
        viewer on +z; :func:`~spectral_relief.relief.scene.place_plane`'s ``Vs``).
    F : (m, 3) int array
    depth : float or None
        Depth budget in the units of ``V`` (> 0).  The envelope spans
        ``[0, min(depth, visible depth range)]``: it uses the whole budget and
        is never deepened.  None: the visible depth range.
    alpha, silhouette, gap : float
        See :func:`compress_envelope` and
        :class:`~spectral_relief.relief.params.ReliefParams`.
    resolution : int, default 800
        Grid points on the long side of the map.
    L : (n, n) sparse matrix, optional
        The uniform Laplacian of ``(V, F)`` (built when not given, and when
        ``scene`` is given, ignored).
    scene : EnvelopeScene, optional
        The cached pieces of ``(V, F)`` (a session passes its own; the plane
        shift may differ).
    backend : str

    Returns
    -------
    X : (n, 3) float array
        The relief: ``X[:, :2] == V[:, :2]``, visible vertices in ``[0, depth]``.
    visible : (n,) bool array
        The vertices seen from +z (fixed on the envelope).
    info : dict
        Grid shape and pixel, cut edges, Poisson iterations, compression
        ratio, step slope, counts of visible, hidden and clamped vertices, and
        of the map points seen through openings
        (:func:`~spectral_relief.relief.envelope_map.openings`).
    """
    V = np.asarray(V, dtype=np.float64)
    if scene is None:
        from ..operators.laplacian import uniform_laplacian

        scene = EnvelopeScene(V, F, uniform_laplacian(V, F) if L is None else L, backend=backend)
    fm = scene.front(resolution)
    dz = float(np.mean(V[:, 2] - scene.V[:, 2]))     # the plane shift since the map was made
    h_all = np.where(fm.mask, fm.height + dz, 0.0)
    # What lies behind the plane is cut off: it is background for the map,
    # except where it is only seen through an opening of the figure: there it
    # is figure at the plane's height, behind cut slopes (as in the bas relief).
    front = fm.mask & (h_all >= 0)
    h = np.where(front, h_all, 0.0)
    seen_through = openings(fm.mask, h_all, fm.pixel, silhouette)
    mask = front | seen_through
    vis = scene.visible
    zv = V[vis, 2]
    h_rng = float(h[front].max() - h[front].min()) if front.any() else 0.0
    target = h_rng if depth is None else min(float(depth), h_rng)
    ratio = target / h_rng if h_rng > 0 else 1.0
    Hc, cinfo = compress_envelope(h, mask, fm.pixel, alpha=alpha, silhouette=silhouette,
                                  gap=gap, target=target)
    # Vertices on the outline lie between the last figure point and the
    # background: both maps are extended outward by their nearest figure point
    # (a wall at the outline; proto24: bringing them down to the plane made
    # more steps, and reading the background gave needles).
    from scipy.ndimage import distance_transform_edt

    _, (ii, jj) = distance_transform_edt(~mask, return_indices=True)
    h_f, H_f = h[ii, jj], Hc[ii, jj]
    tol_z = _SIDE_PIXELS * fm.pixel * silhouette
    Hs, hs = sample_map(fm, V[vis], h_f, H_f, tol_z)
    z_vis = Hs + ratio * np.clip(zv - hs, -tol_z, tol_z)
    # behind the plane: cut later
    z_vis = np.where(zv >= 0, np.clip(z_vis, 0.0, target), ratio * zv)
    # The map's peak is a grid point; the vertices read it between grid points,
    # a little lower (2e-4 of the depth measured): the relief uses all of it.
    top = float(z_vis.max()) if z_vis.size else 0.0
    if top > 0:
        z_vis = z_vis * (target / top)
    z = scene.rebuild_hidden(V[:, 2], z_vis, ratio)
    # Hidden stays hidden: no hidden vertex in front of the new envelope at its
    # (x, y) (the highest corner around it, so a thin rim of the envelope does
    # not let a fold through), less a small gap.
    hid = scene.hidden
    cap = map_max(fm, V[hid], H_f) - HIDDEN_CLAMP * target
    over = z[hid] > cap
    z[hid[over]] = cap[over]
    X = V.copy()
    X[:, 2] = z
    info = {"grid": list(fm.height.shape), "pixel": fm.pixel, "ratio": ratio,
            "visible": int(vis.sum()), "hidden": int(hid.size), "clamped": int(over.sum()),
            "opening_points": int(seen_through.sum()),
            **cinfo}
    return X, vis, info
