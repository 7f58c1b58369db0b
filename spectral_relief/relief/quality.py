"""Quality figures of a relief that an artist would see (docs/quality.md).

- :func:`roughness`: RMS of a height map minus its Gaussian blur at 1% of the
  width, over its depth range (masked, normalised convolution);
- :func:`needle_count`: grid points standing more than a share of the depth
  above all 8 neighbours;
- :func:`dimple_depths`: each attenuation point's depth minus the mean of its
  2-ring, in median edge lengths;
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..meshops.topology import adjacency, unique_edges

__all__ = ["roughness", "needle_count", "dimple_depths", "height_grid_figures"]


def roughness(height: np.ndarray, mask: np.ndarray, *, blur: float = 0.01) -> float:
    """Measure the RMS of ``height - blur(height)`` over the mask, over the masked depth range.

    The blur is Gaussian with a standard deviation of ``blur`` times the
    map's longer side, normalised by the blurred mask so that the background
    does not pull the edges down.

    Parameters
    ----------
    height : (H, W) float array
    mask : (H, W) bool array
        The grid points on the object.
    blur : float
        Standard deviation of the blur, as a share of the longer side.

    Returns
    -------
    float
        NaN when fewer than 4 points are masked or the depth range is 0.
    """
    from scipy.ndimage import gaussian_filter

    m = mask.astype(np.float64)
    if m.sum() < 4:
        return float("nan")
    sigma = blur * max(height.shape)
    num = gaussian_filter(height * m, sigma, mode="constant")
    den = gaussian_filter(m, sigma, mode="constant")
    smooth = np.divide(num, den, out=np.zeros_like(num), where=den > 1e-6)
    h = height[mask]
    rng = float(h.max() - h.min())
    if rng <= 0:
        return float("nan")
    r = (height - smooth)[mask]
    return float(np.sqrt(np.mean(r * r)) / rng)


def needle_count(height: np.ndarray, mask: np.ndarray, *, share: float = 0.02) -> int:
    """Count the grid points more than ``share`` of the depth range above all 8 neighbours.

    Neighbours outside the map or the mask count at height 0 (the plate).

    Parameters
    ----------
    height : (H, W) float array
    mask : (H, W) bool array
    share : float
        Threshold, as a share of the masked depth range.

    Returns
    -------
    int
    """
    h = np.where(mask, height, 0.0)
    rng = float(h[mask].max() - h[mask].min()) if mask.any() else 0.0
    if rng <= 0:
        return 0
    P = np.pad(h, 1, mode="constant")
    H, W = h.shape
    neigh = np.full(h.shape, -np.inf)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                neigh = np.maximum(neigh, P[1 + di:1 + di + H, 1 + dj:1 + dj + W])
    return int(np.count_nonzero(mask & (h > neigh + share * rng)))


def _adjacency(n: int, F: np.ndarray) -> sp.csr_matrix:
    return adjacency(n, unique_edges(F))


def dimple_depths(z: np.ndarray, F: np.ndarray, points: np.ndarray, edge_length: float,
                  A: sp.csr_matrix | None = None) -> np.ndarray:
    """Compute ``(z_i - mean of z over the 2-ring of i) / edge_length`` for each point ``i``.

    Negative values are dimples (the point below its neighbourhood).

    Parameters
    ----------
    z : (n,) float array
        Depths of the mesh's vertices.
    F : (m, 3) int array
    points : (p,) int array
        The vertices measured.
    edge_length : float
        The length the depths are divided by.
    A : (n, n) sparse matrix, optional
        The vertex adjacency of ``F``, when already built.

    Returns
    -------
    (p,) float array
    """
    n = z.size
    A = _adjacency(n, F) if A is None else A
    R1 = A[points]
    R2 = (R1 @ A + R1).tocsr()
    R2.data[:] = 1.0
    R2 = R2 - sp.csr_matrix((np.ones(points.size), (np.arange(points.size), points)),
                            shape=R2.shape).multiply(R2)
    R2.eliminate_zeros()
    R2.data[:] = 1.0
    cnt = np.asarray(R2.sum(axis=1)).ravel()
    mean = (R2 @ z) / np.maximum(cnt, 1)
    return (z[points] - mean) / edge_length


def height_grid_figures(surface_V: np.ndarray, surface_F: np.ndarray, input_V: np.ndarray,
                        input_F: np.ndarray, *, resolution: int = 512, relief_grid=None) -> dict:
    """Compare the roughness of the relief's front envelope with the input's.

    The input's depth map is taken from the same view (both ray cast along -z
    on a grid of ``resolution`` points on the long side,
    :func:`~spectral_relief.geometry.solid.front_height_grid`), and the
    relief's needle count is added (``relief_grid``: the solid's grid, when
    made).

    Parameters
    ----------
    surface_V : (n, 3) float array
    surface_F : (m, 3) int array
        The relief's surface.
    input_V : (n0, 3) float array
    input_F : (m0, 3) int array
        The input scene in the relief frame.
    resolution : int
        Grid points on the long side.
    relief_grid : optional
        The solid's height grid, when the solid was made.

    Returns
    -------
    dict
        The roughness of input and output, their ratio ``roughness_gain``
        and the needle count.
    """
    from ..geometry.solid import front_height_grid

    hr, mr, _, _ = front_height_grid(surface_V, surface_F, resolution) if relief_grid is None \
        else relief_grid
    hi, mi, _, _ = front_height_grid(input_V, input_F, resolution)
    r_out, r_in = roughness(hr, mr), roughness(hi, mi)
    return {"roughness_in": r_in, "roughness_out": r_out,
            "roughness_gain": (r_out / r_in if r_in and np.isfinite(r_in) and r_in > 0
                               else float("nan")),
            "needles": needle_count(hr, mr)}
