"""Quality metrics of a relief (DESIGN.md section 9).

All functions take plain arrays; :func:`relief_metrics` gathers them into
the dictionary that every relief result carries.
"""

from __future__ import annotations

import numpy as np

__all__ = ["normal_deviation", "depth_order_preserved",
           "differential_residual", "depth_range", "PeakMemory"]


def normal_deviation(N_ref: np.ndarray, N: np.ndarray, mask=None) -> dict:
    """Measure the angle between two sets of unit normals, in degrees.

    Parameters
    ----------
    N_ref, N : (n, 3) float arrays
        Unit normals; zero rows (degenerate vertices) are left out.
    mask : (n,) bool array, optional
        The rows compared (all by default).

    Returns
    -------
    dict
        ``mean_deg`` and ``p95_deg`` (the 95th percentile); NaN when no row
        is compared.
    """
    ok = (np.linalg.norm(N_ref, axis=1) > 0) & (np.linalg.norm(N, axis=1) > 0)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    if not ok.any():
        return {"mean_deg": float("nan"), "p95_deg": float("nan")}
    c = np.clip(np.einsum("ij,ij->i", N_ref[ok], N[ok]), -1.0, 1.0)
    ang = np.degrees(np.arccos(c))
    return {"mean_deg": float(ang.mean()), "p95_deg": float(np.percentile(ang, 95))}


def depth_order_preserved(edges: np.ndarray, z_ref: np.ndarray, z: np.ndarray, mask=None,
                          *, tol: float = 0.0) -> float:
    """Measure the share of edges ``(i, j)`` whose depth order (sign of ``z_i - z_j``) is kept.

    Edges whose reference depths differ by at most ``tol`` (ties) are left out.

    Parameters
    ----------
    edges : (e, 2) int array
    z_ref, z : (n,) float arrays
        Depths before and after.
    mask : (n,) bool array, optional
        Only edges with both ends in the mask count.
    tol : float
        Tie tolerance on ``z_ref``.

    Returns
    -------
    float
        In [0, 1]; NaN when no edge counts.
    """
    i, j = edges[:, 0], edges[:, 1]
    ok = np.abs(z_ref[i] - z_ref[j]) > tol
    if mask is not None:
        m = np.asarray(mask, bool)
        ok &= m[i] & m[j]
    if not ok.any():
        return float("nan")
    return float(np.mean(np.sign(z_ref[i] - z_ref[j])[ok] == np.sign(z[i] - z[j])[ok]))


def differential_residual(L, X: np.ndarray, delta: np.ndarray, mask=None) -> float:
    """Compute the relative RMS residual ``|L X - delta| / |delta|`` over the rows in ``mask``.

    Parameters
    ----------
    L : (n, n) sparse matrix
    X : (n, d) float array
    delta : (n, d) float array
        The differential coordinates to keep.
    mask : (n,) bool array, optional

    Returns
    -------
    float
        The absolute RMS residual when ``delta`` is zero.
    """
    R = L @ X - delta
    if mask is not None:
        m = np.asarray(mask, bool)
        R, delta = R[m], delta[m]
    den = float(np.sqrt(np.mean(delta * delta))) if delta.size else 0.0
    num = float(np.sqrt(np.mean(R * R))) if R.size else 0.0
    return num / den if den > 0 else num


def depth_range(z: np.ndarray, mask=None) -> float:
    """Return ``max(z) - min(z)`` over ``mask``.

    Parameters
    ----------
    z : (n,) float array
    mask : (n,) bool array, optional

    Returns
    -------
    float
        0 when no value is selected.
    """
    if mask is not None:
        z = z[np.asarray(mask, bool)]
    return float(z.max() - z.min()) if z.size else 0.0


class PeakMemory:
    """Peak resident memory of this process (MiB), read from the OS.

    ``ru_maxrss`` is a high-water mark over the whole process life; the value
    reported is that mark when :meth:`read` is called.
    """

    @staticmethod
    def read() -> float:
        """Return the process's peak resident memory so far.

        Returns
        -------
        float
            In MiB.
        """
        import resource
        import sys

        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return rss / 1024.0 if sys.platform != "darwin" else rss / 2**20
