"""No steep flanks that the input does not have: a limit on the envelope's compressed slopes.

The envelope method (:mod:`~spectral_relief.relief.envelope`) compresses the
front map's slopes as the bas relief does (``log(1 + alpha x) / alpha``, cut
above the silhouette threshold) and scales the result to the depth.  The cut
edges carry much of the input's depth range (one part in front of another),
so the compressed relief spends its depth on the continuous shapes instead:
relative to its own depth, a continuous slope comes out a few times steeper
than in the input.  Where the input's surface turns away from the viewer (a
horse's belly and back seen from the side, the boss and the pin of a rocker
arm) this makes bands of steep flanks just inside the outline and along the
cuts, which the input, relative to its depth, does not have: measured on the
solids, nine tenths of issue 24's "steps" on the two views that missed the
criterion lay on triangles whose three corners are visible, in the compressed
map itself (docs/quality.md).

*Steep* is a slope above :data:`KAPPA` times the depth range (1-99 %) over the
figure's horizontal extent: with ``KAPPA = 12``, a neighbour jump of 3 % of
the depth on a grid of 400 points across the figure, which is how
``../shared/tools/reliefcheck.py`` counts a step.  :func:`limit_steep_slopes`
measures the share of steep grid steps in the input's front map (relative to
its range) and in the compressed map (relative to its own); when the
compressed share is more than :data:`GAMMA` times the input's (at least
:data:`SHARE_FLOOR`), it lowers
every compressed slope above a cap to the cap, and takes the largest cap
that brings the share within ``GAMMA`` of the input's (a few Poisson solves
of the map, on the views that need it).  A relief without an excess of steep
flanks is left as it is.
"""

from __future__ import annotations

import numpy as np

from ..basrelief.poisson import divergence_rhs, poisson_solve

__all__ = ["KAPPA", "GAMMA", "SHARE_FLOOR", "steep_share", "limit_steep_slopes"]

#: A slope is steep above KAPPA times the depth range over the figure's horizontal extent.
KAPPA = 12.0
#: The compressed map may have at most GAMMA times the input's share of steep steps.
GAMMA = 1.5
#: Shares below this count as this much: an input without steep steps still
#: allows a few in the relief (reliefcheck's steps gain has the same floor).
SHARE_FLOOR = 1e-4
#: Most trial caps (one Poisson solve each).
_TRIALS = 6
#: A trial whose share is within this factor below the bound ends the search.
_ACCEPT = 0.9


def _range(H: np.ndarray, mask: np.ndarray) -> float:
    v = H[mask]
    return float(np.percentile(v, 99) - np.percentile(v, 1))


def steep_share(H: np.ndarray, mask: np.ndarray, extent: float, *, stride: int = 2) -> float:
    """Return the share of the grid's steps inside the mask that are steep.

    Parameters
    ----------
    H : (H, W) float array
        Heights, in grid spacings.
    mask : (H, W) bool array
    extent : float
        The figure's horizontal extent, in grid spacings.
    stride : int, default 2
        Steps between pixels this far apart along rows and columns (all the
        pixels between them in the mask).

    Returns
    -------
    float
        Steps larger than ``stride * KAPPA * range / extent`` over all steps;
        ``range`` is the 1-99 % range of ``H`` on the mask.  0 without steps.
    """
    if not mask.any():
        return 0.0
    thr = stride * KAPPA * _range(H, mask) / extent
    jumps = pairs = 0
    for axis in (1, 0):
        n = H.shape[axis]
        if n <= stride:
            continue
        a = np.take(H, np.arange(stride, n), axis=axis)
        b = np.take(H, np.arange(n - stride), axis=axis)
        m = np.ones(a.shape, bool)
        for k in range(stride + 1):
            m &= np.take(mask, np.arange(k, n - stride + k), axis=axis)
        pairs += int(np.count_nonzero(m))
        jumps += int(np.count_nonzero(np.abs(a - b)[m] > thr))
    return jumps / max(pairs, 1)


def _edge_magnitudes(gx: np.ndarray, gy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slope magnitude on each edge: its own slope or its pixels' magnitude, the largest.

    A pixel's magnitude is the RMS of its edges along x and along y, combined.
    """
    shape = (gy.shape[0] + 1, gx.shape[1] + 1)
    ex = np.zeros(shape)
    ey = np.zeros(shape)
    cx = np.zeros(shape)
    cy = np.zeros(shape)
    for s, c, g, sl in ((ex, cx, gx ** 2, np.s_[:, 1:]), (ex, cx, gx ** 2, np.s_[:, :-1]),
                        (ey, cy, gy ** 2, np.s_[1:, :]), (ey, cy, gy ** 2, np.s_[:-1, :])):
        s[sl] += g
        c[sl] += 1.0
    mag = np.sqrt(ex / np.maximum(cx, 1.0) + ey / np.maximum(cy, 1.0))
    return (np.maximum(np.maximum(mag[:, 1:], mag[:, :-1]), np.abs(gx)),
            np.maximum(np.maximum(mag[1:, :], mag[:-1, :]), np.abs(gy)))


def _limited(gx, gy, mx, my, cap):
    return (gx * np.minimum(1.0, cap / np.maximum(mx, 1e-300)),
            gy * np.minimum(1.0, cap / np.maximum(my, 1e-300)))


def limit_steep_slopes(h: np.ndarray, mask: np.ndarray, gx: np.ndarray, gy: np.ndarray,
                       H0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Lower the compressed slopes where the relief would have an excess of steep flanks.

    Parameters
    ----------
    h : (H, W) float array
        The input's front map, in grid spacings.
    mask : (H, W) bool array
    gx : (H, W - 1) float array
    gy : (H - 1, W) float array
        The compressed slopes on the grid's edges (0 on cut edges and off the mask).
    H0 : (H, W) float array
        Their Poisson reintegration (background at 0).

    Returns
    -------
    gx, gy : float arrays
        The limited slopes (the inputs themselves when nothing is limited).
    H0 : (H, W) float array
        Their reintegration (``H0`` itself when nothing is limited).
    info : dict
        ``steep_input`` and ``steep_relief`` (the shares, the relief's after
        the limit) and ``slope_cap`` (the cap, a slope; None when nothing is
        limited).
    """
    cols = np.flatnonzero(mask.any(axis=0))
    if cols.size < 8:
        return gx, gy, H0, {"steep_input": 0.0, "steep_relief": 0.0, "slope_cap": None}
    extent = float(cols[-1] - cols[0] + 1)
    s_in = steep_share(h, mask, extent)
    s0 = steep_share(H0, mask, extent)
    info = {"steep_input": s_in, "steep_relief": s0, "slope_cap": None}
    target = GAMMA * max(s_in, SHARE_FLOOR)
    if s0 <= target:
        return gx, gy, H0, info
    # The largest cap that keeps the share within GAMMA of the input's, by
    # regula falsi (Illinois) on log(share) against log(cap), from the slope
    # that is steep in the unlimited map; one Poisson solve a trial.  A cap
    # whose share lands within ACCEPT below the bound ends the search.  When
    # no cap tried reaches the bound (all the depth in steep flanks: a cap
    # lowers the depth with them), the slopes are left as they are.
    mx, my = _edge_magnitudes(gx, gy)

    def trial(log_cap):
        lx, ly = _limited(gx, gy, mx, my, float(np.exp(log_cap)))
        H, _ = poisson_solve(mask, divergence_rhs(lx, ly), method="multigrid", tol=1e-10)
        s = steep_share(H, mask, extent)
        y = np.log(max(s, 1e-3 * target) / target)
        return y, (lx, ly, H, s, float(np.exp(log_cap)))

    x_hi, y_hi = np.log(float(max(mx.max(), my.max()))), np.log(s0 / target)
    x_lo = y_lo = None
    best = None
    x = np.log(KAPPA * _range(H0, mask) / extent)
    side = 0
    for _ in range(_TRIALS):
        y, out = trial(x)
        if y <= 0:
            best, x_lo, y_lo = out, x, y
            if y >= np.log(_ACCEPT):
                break
            y_hi = 0.5 * y_hi if side == -1 else y_hi   # Illinois: halve the stale end
            side = -1
        else:
            x_hi, y_hi = x, y
            y_lo = 0.5 * y_lo if (side == 1 and y_lo is not None) else y_lo
            side = 1
        if x_lo is None:
            x = x_hi - np.log(2.0)          # no satisfying cap yet: halve
        elif y_hi > y_lo:
            x = x_lo - y_lo * (x_hi - x_lo) / (y_hi - y_lo)
        else:
            x = 0.5 * (x_lo + x_hi)
    if best is None:
        return gx, gy, H0, info
    lx, ly, H, s, cap = best
    info.update(steep_relief=s, slope_cap=cap)
    return lx, ly, H, info
