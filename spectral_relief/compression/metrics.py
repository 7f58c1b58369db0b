"""Distortion measures for compressed geometry."""

from __future__ import annotations

import numpy as np

__all__ = ["rms_error", "kg_error"]


def _diag(V) -> float:
    V = np.asarray(V, float)
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def rms_error(V, V2) -> float:
    """RMS vertex distance (same vertex order) divided by the bounding-box diagonal of ``V``."""
    V = np.asarray(V, float)
    return float(np.sqrt(np.mean(np.sum((V - np.asarray(V2, float)) ** 2, axis=1))) / _diag(V))


def _geometric_laplacian(V, E) -> np.ndarray:
    import scipy.sparse as sp

    n = V.shape[0]
    w = 1.0 / np.maximum(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1), 1e-300)
    W = sp.coo_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                      shape=(n, n)).tocsr()
    s = np.asarray(W.sum(axis=1)).ravel()
    s[s == 0] = 1.0
    return V - (W @ V) / s[:, None]


def kg_error(V, V2, F) -> float:
    """Karni-Gotsman error ``(|V - V2| + |GL(V) - GL(V2)|) / (2 n)``.

    ``GL`` is the geometric Laplacian with inverse-edge-length weights (each
    mesh with its own lengths); norms are Frobenius norms over all vertices.
    """
    from ..meshops.topology import unique_edges

    V = np.asarray(V, float)
    V2 = np.asarray(V2, float)
    E = unique_edges(F)
    n = V.shape[0]
    return float((np.linalg.norm(V - V2)
                  + np.linalg.norm(_geometric_laplacian(V, E) - _geometric_laplacian(V2, E)))
                 / (2 * n))
