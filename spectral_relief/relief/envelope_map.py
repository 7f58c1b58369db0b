"""The front map of the envelope relief.

The scene seen from +z on a grid, and the way its vertices read it.

The envelope method (:mod:`spectral_relief.relief.envelope`) compresses this
map as the bas relief compresses its depth image, then gives each vertex that
the map sees the compressed height at its own (x, y).  Everything here is
orthographic along -z in the relief frame: after the forced perspective the
viewer's image is the deformed scene's x and y, which the method never moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FrontMap", "front_map", "top_visible", "sample_map", "map_max", "openings"]

_DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True, eq=False)
class FrontMap:
    """The first hit from +z over the scene's x-y bounding box.

    Attributes
    ----------
    height : (H, W) float array
        z of the first hit along -z (0 where the ray misses); row 0 is the
        largest y.
    mask : (H, W) bool array
        Where a ray hit.
    pixel : float
        Grid spacing, in the scene's units.
    x0, y1 : float
        x of column 0 and y of row 0.
    top : float
        z of the ray origins (above every vertex).
    """

    height: np.ndarray
    mask: np.ndarray
    pixel: float
    x0: float
    y1: float
    top: float

    def cells(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Locate the grid cell of each point.

        Parameters
        ----------
        P : (p, 2) or (p, 3) float array
            Points; only x and y are read.

        Returns
        -------
        i0, j0 : (p,) int64 arrays
            Row and column of the cell's upper-left corner, clamped to the grid.
        ax, ay : (p,) float arrays
            Bilinear weights along x and y, in [0, 1].
        """
        H, W = self.height.shape
        fx = (P[:, 0] - self.x0) / self.pixel
        fy = (self.y1 - P[:, 1]) / self.pixel
        j0 = np.clip(np.floor(fx).astype(np.int64), 0, W - 2)
        i0 = np.clip(np.floor(fy).astype(np.int64), 0, H - 2)
        return i0, j0, np.clip(fx - j0, 0.0, 1.0), np.clip(fy - i0, 0.0, 1.0)


def front_map(V: np.ndarray, F: np.ndarray, resolution: int, *, caster=None,
              margin: int = 3) -> tuple[FrontMap, object]:
    """Cast one ray along -z per grid point over the x-y bounding box of ``(V, F)``.

    Not :func:`~spectral_relief.geometry.solid.front_height_grid`: that grid's
    median of nine rays drops features thinner than a cell (right for a
    printable solid, wrong for the visible surface, whose vertices all read
    the map), and it has no margin, which the outline fill needs.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    resolution : int
        Grid points on the long side of the bounding box (>= 2).
    caster : RayCaster, optional
        A caster of ``(V, F)``, when one exists.
    margin : int, default 3
        Empty grid points added on every side.

    Returns
    -------
    FrontMap
    caster : RayCaster
        The caster used (reused for :func:`top_visible`).
    """
    from ..geometry.raycast import RayCaster

    used = np.unique(F)
    lo, hi = V[used].min(axis=0), V[used].max(axis=0)
    ext = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    pix = ext / (resolution - 1)
    W = int(np.ceil((hi[0] - lo[0]) / pix)) + 1 + 2 * margin
    H = int(np.ceil((hi[1] - lo[1]) / pix)) + 1 + 2 * margin
    x0 = float(lo[0] - margin * pix)
    y1 = float(lo[1] + (H - 1 - margin) * pix)
    gx, gy = np.meshgrid(x0 + pix * np.arange(W), y1 - pix * np.arange(H))
    top = float(hi[2]) + 1.0 + float(np.linalg.norm(hi - lo))
    caster = caster if caster is not None else RayCaster(V, F)
    t, _ = caster.cast(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, top)], axis=1), _DOWN)
    mask = np.isfinite(t).reshape(H, W)
    height = np.where(mask, top - t.reshape(H, W), 0.0)
    return FrontMap(height=height, mask=mask, pixel=pix, x0=x0, y1=y1, top=top), caster


def top_visible(V: np.ndarray, F: np.ndarray, caster, top: float, tol: float) -> np.ndarray:
    """Find the vertices that are the first hit of the vertical ray through them.

    Within ``tol`` in z, among those used by a face.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    caster : RayCaster
        A caster of ``(V, F)``.
    top : float
        The height the vertical rays start from (above the mesh).
    tol : float
        Tolerance in z.

    Returns
    -------
    (n,) bool array
    """
    t, _ = caster.cast(np.c_[V[:, :2], np.full(V.shape[0], top)], _DOWN)
    used = np.zeros(V.shape[0], bool)
    used[F.reshape(-1)] = True
    return used & np.isfinite(t) & (V[:, 2] >= top - t - tol)


def _corners(fm: FrontMap, P: np.ndarray):
    i0, j0, ax, ay = fm.cells(P)
    for di, dj, w in ((0, 0, (1 - ax) * (1 - ay)), (0, 1, ax * (1 - ay)),
                      (1, 0, (1 - ax) * ay), (1, 1, ax * ay)):
        yield i0 + di, j0 + dj, w


def sample_map(fm: FrontMap, P: np.ndarray, h: np.ndarray, Hc: np.ndarray, tol_z: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Sample the maps ``h`` and ``Hc`` bilinearly at each point's (x, y).

    Only the cell corners whose ``h`` is within ``tol_z`` of the point's z
    take part.

    A vertex next to a depth discontinuity reads only the corners on its own
    side of it (with none, the corner nearest in z), so the far side's height
    does not bleed into it.  The maps are read everywhere (fill the
    background first).

    Parameters
    ----------
    fm : FrontMap
        The grid.
    P : (p, 3) float array
        The points.
    h, Hc : (H, W) float arrays
        The front map's heights and the compressed heights.
    tol_z : float
        The corners within this distance in z of the point are read.

    Returns
    -------
    Hs, hs : (p,) float arrays
        The samples of ``Hc`` and ``h``.
    """
    z = P[:, 2]
    acc_w = np.zeros(z.size)
    acc_H = np.zeros(z.size)
    acc_h = np.zeros(z.size)
    best = np.full(z.size, np.inf)
    best_H = np.zeros(z.size)
    best_h = np.zeros(z.size)
    for ii, jj, w in _corners(fm, P):
        hc, Hcc = h[ii, jj], Hc[ii, jj]
        dz = np.abs(hc - z)
        # The tiny floor keeps a corner that is exactly on the point in play.
        ww = np.where(dz <= tol_z, w + 1e-9, 0.0)
        acc_w += ww
        acc_H += ww * Hcc
        acc_h += ww * hc
        closer = dz < best
        best = np.where(closer, dz, best)
        best_H = np.where(closer, Hcc, best_H)
        best_h = np.where(closer, hc, best_h)
    have = acc_w > 0
    safe = np.maximum(acc_w, 1e-300)
    return np.where(have, acc_H / safe, best_H), np.where(have, acc_h / safe, best_h)


def map_max(fm: FrontMap, P: np.ndarray, Hc: np.ndarray) -> np.ndarray:
    """Return the highest value of ``Hc`` among the four cell corners around each point.

    Parameters
    ----------
    fm : FrontMap
    P : (p, 2) or (p, 3) float array
    Hc : (H, W) float array

    Returns
    -------
    (p,) float array
    """
    out = np.full(P.shape[0], -np.inf)
    for ii, jj, _ in _corners(fm, P):
        out = np.maximum(out, Hc[ii, jj])
    return out


def openings(hit: np.ndarray, h: np.ndarray, pixel: float, silhouette: float) -> np.ndarray:
    """Find the map points behind the plane that are seen through an opening of the figure.

    A ray through a narrow gap (between a teapot's lid and its rim) can hit
    surface behind the relief plane, where no visible vertex is.  Taken as
    background, such a point holds the compressed envelope at the plane and
    pulls a moat around the gap (the teapot from the top: -0.05 appearance).
    The bas relief keeps it as figure, behind cut slopes, so it floats at the
    height of what surrounds it; so does this.  Behind-plane points where the
    plane really cuts the figure (the surface crosses it without a
    discontinuity, or the region reaches the background) stay background.

    Parameters
    ----------
    hit : (H, W) bool array
        Where a ray hit the scene.
    h : (H, W) float array
        Height of the hit above the plane (negative: behind it).
    pixel : float
        Grid spacing.
    silhouette : float
        Slopes above this are depth discontinuities.

    Returns
    -------
    (H, W) bool array
        The points of every 4-connected region of hits behind the plane that
        touches neither a point without a hit nor the map's border and whose
        edges to the figure in front are at least half discontinuities.
    """
    from scipy import ndimage

    front = hit & (h >= 0)
    behind = hit & ~front
    lab, n = ndimage.label(behind)
    if n == 0:
        return np.zeros(hit.shape, bool)
    out_side = np.zeros(n + 1, bool)
    out_side[lab[ndimage.binary_dilation(~hit) & behind]] = True
    out_side[np.r_[lab[0], lab[-1], lab[:, 0], lab[:, -1]]] = True
    steep = np.zeros(n + 1)
    total = np.zeros(n + 1)
    for axis in (0, 1):
        hh, ll, ff = (np.moveaxis(a, axis, 0) for a in (h, lab, front))
        jump = np.abs(hh[1:] - hh[:-1]) > silhouette * pixel
        for lab_side, front_side in ((ll[1:], ff[:-1]), (ll[:-1], ff[1:])):
            edge = (lab_side > 0) & front_side
            np.add.at(steep, lab_side[edge], jump[edge])
            np.add.at(total, lab_side[edge], 1.0)
    keep = ~out_side & (2.0 * steep >= total) & (total > 0)
    keep[0] = False
    return keep[lab]
