"""Grid figures of a relief that an artist would see (docs/quality.md).

On height maps, as :mod:`~spectral_relief.relief.fidelity` takes them from a
solid and its input:

- :func:`roughness`: RMS of a height map minus its Gaussian blur (4 grid
  points), inside the mask, over its 1-99 % depth range;
- :func:`step_share`: the share of grid-neighbour pairs that jump by more than
  3 % of the depth range;
- :func:`needle_count`: grid points standing more than 2 % of the depth range
  above all 8 neighbours;

and on the mesh, :func:`dimple_depths`: each attenuation point's depth minus
the mean of its 2-ring, in median edge lengths.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from ..meshops.topology import adjacency, unique_edges

__all__ = ["roughness", "step_share", "needle_count", "dimple_depths"]


def _depth_range(h: np.ndarray) -> float:
    """Return the 1-99 % percentile range: a figure's depth without its few extremes."""
    lo, hi = np.percentile(h, [1.0, 99.0])
    return float(hi - lo)


def roughness(height: np.ndarray, mask: np.ndarray, *, sigma: float = 4.0) -> float:
    """Measure the RMS of ``height - blur(height)`` inside the mask, over the depth range.

    The blur is Gaussian with a standard deviation of ``sigma`` grid points;
    only the points more than ``3 sigma + 2`` points inside the mask count, so
    that the outline's drop does not.  The depth range is the 1-99 %
    percentile range of the same points.

    Parameters
    ----------
    height : (H, W) float array
        Heights (any value off the mask).
    mask : (H, W) bool array
        The grid points on the object.
    sigma : float
        Standard deviation of the blur, in grid points.

    Returns
    -------
    float
        NaN when fewer than 100 points are inside or their depth range is 0.
    """
    inner = ndimage.binary_erosion(mask, iterations=int(3 * sigma) + 2)
    if np.count_nonzero(inner) < 100:
        return float("nan")
    filled = np.where(mask, height, float(np.mean(height[mask])))
    rng = _depth_range(height[inner])
    if rng <= 0:
        return float("nan")
    r = (filled - ndimage.gaussian_filter(filled, sigma))[inner]
    return float(np.sqrt(np.mean(r * r)) / rng)


def step_share(height: np.ndarray, mask: np.ndarray, *, share: float = 0.03) -> float:
    """Return the share of neighbour pairs in the mask whose heights differ by more than ``share``.

    ``share`` is taken of the masked 1-99 % depth range; a pair counts when
    both points are on the mask (rows and columns).

    Parameters
    ----------
    height : (H, W) float array
    mask : (H, W) bool array
    share : float
        The jump that counts as a step, as a share of the depth range.

    Returns
    -------
    float
        In [0, 1]; 0 without pairs.
    """
    if not mask.any():
        return 0.0
    step = share * _depth_range(height[mask])
    jumps = pairs = 0
    for axis in (0, 1):
        both = np.logical_and(np.delete(mask, 0, axis), np.delete(mask, -1, axis))
        diff = np.abs(np.diff(np.where(mask, height, 0.0), axis=axis))
        pairs += int(np.count_nonzero(both))
        jumps += int(np.count_nonzero(diff[both] > step))
    return jumps / max(pairs, 1)


def needle_count(height: np.ndarray, mask: np.ndarray, *, share: float = 0.02) -> int:
    """Count the grid points more than ``share`` of the depth range above all 8 neighbours.

    Neighbours off the mask or off the map do not count; the depth range is
    the masked 1-99 % percentile range.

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
    if not mask.any():
        return 0
    rng = _depth_range(height[mask])
    if rng <= 0:
        return 0
    h = np.where(mask, height, -np.inf)
    ring = np.ones((3, 3), bool)
    ring[1, 1] = False
    neigh = ndimage.maximum_filter(h, footprint=ring, mode="constant", cval=-np.inf)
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
