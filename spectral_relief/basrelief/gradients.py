"""The gradient field of a height map and its compression (Weyrich et al. 2007, sec. 3).

Gradients live on the pixel edges inside the mask, as slopes (height
difference / pixel size); :func:`compress_magnitude` is the attenuation
``C(x) = log(1 + alpha x) / alpha`` applied to the gradient *magnitude*
(each edge's perpendicular component is the mean of its four neighbours, so
tilted planes stay exact); unsharp masking of the field brings out detail.
"""

from __future__ import annotations

import numpy as np

__all__ = ["edge_gradients", "compress_magnitude", "compress_field", "unsharp", "normals",
           "compressed_gradients"]


def edge_gradients(h: np.ndarray, mask: np.ndarray, *, pixel_size: float = 1.0):
    """Compute forward differences of ``h`` on the pixel edges, as slopes.

    Parameters
    ----------
    h : (H, W) float array
        Height per pixel; values outside the mask may be anything (also
        non-finite), they are not used.
    mask : (H, W) bool array
        Object pixels.
    pixel_size : float, default 1.0
        Size of one pixel in the units of ``h``.

    Returns
    -------
    gx : (H, W - 1) float array
        ``(h[:, j+1] - h[:, j]) / pixel_size``; 0 where the edge is not
        inside the mask.
    gy : (H - 1, W) float array
        ``(h[i+1] - h[i]) / pixel_size`` (rows grow downward); 0 outside.
    vx, vy : bool arrays of the same shapes
        Edges with both pixels in the mask.
    """
    vx = mask[:, 1:] & mask[:, :-1]
    vy = mask[1:, :] & mask[:-1, :]
    with np.errstate(invalid="ignore", over="ignore"):
        gx = np.where(vx, (h[:, 1:] - h[:, :-1]) / pixel_size, 0.0)
        gy = np.where(vy, (h[1:, :] - h[:-1, :]) / pixel_size, 0.0)
    return gx, gy, vx, vy



def compress_magnitude(x: np.ndarray, alpha: float) -> np.ndarray:
    """Attenuate magnitudes by ``log(1 + alpha x) / alpha`` (the identity when alpha is 0).

    Applied to gradient *magnitudes* only: on signed values it is asymmetric
    and undefined below ``-1/alpha``.

    Parameters
    ----------
    x : float array, any shape
        Magnitudes, ``>= 0``.
    alpha : float
        Compression strength, ``>= 0``.

    Returns
    -------
    float64 array of the shape of ``x``
        A new array, also when ``alpha`` is 0.
    """
    x = np.asarray(x, dtype=np.float64)
    if alpha == 0:
        return x.copy()
    return np.log1p(alpha * x) / alpha



def _neighbour_mean(g: np.ndarray, valid: np.ndarray, shape_other: tuple[int, int],
                    axis: int) -> np.ndarray:
    """Mean of the (up to four) perpendicular edges around each edge of the other family.

    For ``axis=1`` (``g`` = vertical edges ``gy``, ``(H-1, W)``) the result is
    on the horizontal edges ``(H, W-1)``; for ``axis=0`` the roles swap.  Only
    valid edges count; edges with no valid neighbour get 0.
    """
    gv = np.where(valid, g, 0.0)
    w = valid.astype(np.float64)
    if axis == 1:  # vertical edges -> horizontal edge (i, j+1/2)
        pad_g = np.pad(gv, ((1, 1), (0, 0)))
        pad_w = np.pad(w, ((1, 1), (0, 0)))
        s = pad_g[:-1, :-1] + pad_g[:-1, 1:] + pad_g[1:, :-1] + pad_g[1:, 1:]
        c = pad_w[:-1, :-1] + pad_w[:-1, 1:] + pad_w[1:, :-1] + pad_w[1:, 1:]
    else:          # horizontal edges -> vertical edge (i+1/2, j)
        pad_g = np.pad(gv, ((0, 0), (1, 1)))
        pad_w = np.pad(w, ((0, 0), (1, 1)))
        s = pad_g[:-1, :-1] + pad_g[1:, :-1] + pad_g[:-1, 1:] + pad_g[1:, 1:]
        c = pad_w[:-1, :-1] + pad_w[1:, :-1] + pad_w[:-1, 1:] + pad_w[1:, 1:]
    return np.divide(s, c, out=np.zeros(shape_other), where=c > 0)



def compress_field(gx: np.ndarray, gy: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                   alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Compress the gradient magnitude on every edge, keeping its direction.

    Each edge carries one component of the gradient; the other component is
    the mean of the four perpendicular edges around it (the usual staggered
    grid interpolation), so a constant gradient field stays constant, and
    integrable, up to the image and mask borders.

    Parameters
    ----------
    gx : (H, W - 1) float array
        Slopes on the horizontal edges (:func:`edge_gradients`).
    gy : (H - 1, W) float array
        Slopes on the vertical edges.
    vx : (H, W - 1) bool array
        Horizontal edges that count as neighbours (inside the mask, not
        clipped as silhouettes).
    vy : (H - 1, W) bool array
        Vertical edges that count as neighbours.
    alpha : float
        Compression strength of :func:`compress_magnitude`, ``>= 0``.

    Returns
    -------
    gx, gy : float arrays of the input shapes
        The compressed slopes; the inputs themselves when ``alpha`` is 0.
    """
    if alpha == 0:
        return gx, gy
    oy = _neighbour_mean(gy, vy, gx.shape, axis=1)  # y component at horizontal edges
    ox = _neighbour_mean(gx, vx, gy.shape, axis=0)  # x component at vertical edges
    mx = np.hypot(gx, oy)
    my = np.hypot(gy, ox)
    with np.errstate(invalid="ignore", divide="ignore"):
        fx = np.where(mx > 0, compress_magnitude(mx, alpha) / mx, 1.0)
        fy = np.where(my > 0, compress_magnitude(my, alpha) / my, 1.0)
    return gx * fx, gy * fy



def unsharp(g: np.ndarray, valid: np.ndarray, *, strength: float, radius: float) -> np.ndarray:
    """Sharpen a gradient field: ``g + strength (g - blur(g))`` on the valid edges.

    The Gaussian blur is normalised over the valid edges: normalised
    convolution keeps the zero gradients of the background and of clipped
    silhouettes from bleeding into the detail.

    Parameters
    ----------
    g : (h, w) float array
        One family of edge slopes (``gx`` or ``gy``).
    valid : (h, w) bool array
        The edges that take part.
    strength : float
        Gain of the detail term, ``>= 0``.
    radius : float
        Standard deviation of the Gaussian, in pixels, ``> 0``.

    Returns
    -------
    (h, w) float64 array
        The sharpened slopes, 0 on the edges that are not valid.
    """
    from scipy.ndimage import gaussian_filter

    w = valid.astype(np.float64)
    num = gaussian_filter(g * w, radius, mode="constant")
    den = gaussian_filter(w, radius, mode="constant")
    blur = np.divide(num, den, out=np.zeros_like(num), where=den > 1e-12)
    return np.where(valid, g + strength * (g - blur), 0.0)



def normals(h: np.ndarray, mask: np.ndarray, pixel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """Compute unit normals of a height map at the pixels whose right and lower edges are valid.

    The normal of pixel ``(i, j)`` is ``(-gx, -gy, 1)`` normalised, from its
    right edge and its lower edge (:func:`edge_gradients`); ``gy`` grows with
    the row index, downward in the image.

    Parameters
    ----------
    h : (H, W) float array
        Height per pixel.
    mask : (H, W) bool array
        Object pixels.
    pixel_size : float
        Size of one pixel in the units of ``h``.

    Returns
    -------
    N : (k, 3) float64 array
        Unit normals of the ``k`` pixels marked in ``ok``, in row-major order.
    ok : (H, W) bool array
        Pixels that have a normal (the last row and column never do).
    """
    gx, gy, vx, vy = edge_gradients(h, mask, pixel_size=pixel_size)
    ok = np.zeros(mask.shape, bool)
    ok[:-1, :-1] = vx[:-1, :] & vy[:, :-1]
    nx = -gx[:-1, :][ok[:-1, :-1]]
    ny = -gy[:, :-1][ok[:-1, :-1]]
    N = np.stack([nx, ny, np.ones_like(nx)], axis=1)
    return N / np.linalg.norm(N, axis=1, keepdims=True), ok


def compressed_gradients(h: np.ndarray, mask: np.ndarray, *, pixel_size: float, alpha: float,
                         silhouette: float, detail_strength: float = 0.0,
                         detail_radius: float = 4.0):
    """Compute Weyrich et al.'s gradient field of a height map.

    Silhouettes cut, magnitudes compressed, detail sharpened (the bas
    relief's field, before reintegration).

    Parameters
    ----------
    h : (H, W) float array
        Height (larger = nearer the viewer), in the units of ``pixel_size``.
    mask : (H, W) bool array
        Object pixels.
    pixel_size : float
        Grid spacing (> 0), so that gradients are slopes.
    alpha : float
        Compression strength of ``C(x) = log(1 + alpha x) / alpha`` (>= 0; 0: none).
    silhouette : float
        Slopes steeper than this are depth discontinuities: set to 0.
    detail_strength, detail_radius : float
        Unsharp masking of the compressed field (:func:`unsharp`); strength 0: none.

    Returns
    -------
    gx : (H, W - 1) float array
    gy : (H - 1, W) float array
        The compressed field on the pixel edges (0 outside the mask and on cut edges).
    vx, vy : bool arrays of the same shapes
        Edges with both pixels in the mask.
    cx, cy : bool arrays of the same shapes
        The cut (silhouette) edges.
    sx, sy : float arrays of the same shapes
        The sign of the input slope on the cut edges (0 elsewhere): which side
        of a discontinuity was in front.
    """
    gx, gy, vx, vy = edge_gradients(h, mask, pixel_size=pixel_size)
    cx = vx & (np.abs(gx) > silhouette)
    cy = vy & (np.abs(gy) > silhouette)
    sx = np.where(cx, np.sign(gx), 0.0)
    sy = np.where(cy, np.sign(gy), 0.0)
    gx = np.where(cx, 0.0, gx)
    gy = np.where(cy, 0.0, gy)
    # Magnitude compression, directions kept (Weyrich et al. 2007, sec. 4).
    gx, gy = compress_field(gx, gy, vx & ~cx, vy & ~cy, alpha)
    if detail_strength > 0:
        gx = unsharp(gx, vx & ~cx, strength=detail_strength, radius=detail_radius)
        gy = unsharp(gy, vy & ~cy, strength=detail_strength, radius=detail_radius)
    return gx, gy, vx, vy, cx, cy, sx, sy
