"""The depth budget of a relief (DESIGN.md 4.9): a range compression that keeps detail.

:func:`compress_depth` splits the depth into a smooth base and the detail
(:func:`heat_base`: implicit heat smoothing with the cotangent Laplacian,
on a proxy for large meshes, so that the budget needs no factorisation of
the full mesh; or a solver's own split, such as the spectral basis'), and
:func:`fit_base_to_budget` scales the base until the relief fits.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.sparse as sp

__all__ = ["fit_base_to_budget", "heat_base", "compress_depth"]


def fit_base_to_budget(z, base, detail, depth: float | None, *, s_max: float = 1.0,
                       detail_gain: float = 1.0) -> tuple[np.ndarray, float, float]:
    """Scale the smooth base of depths ``z = base + detail`` (all >= 0) to a budget.

    The new depth is ``max(s base + g f detail, s z)`` with ``g`` the detail
    gain (1: the detail keeps its depth) while the base is scaled by ``s``;
    the linear term ``s z`` takes over in hollows, where subtracting the
    detail from a flattened base would push the surface behind the plane.
    ``s`` is ``s_max`` when that meets ``depth`` (or there is no budget), else
    the largest ``s`` in [0, ``s_max``] that does (bisection: the map grows
    with ``s``).  When even ``s = 0`` leaves the detail deeper than the
    budget, the detail is scaled too (``f < 1``).

    Parameters
    ----------
    z, base, detail : float arrays of one shape
        The depths, their smooth base and the detail ``z - base``.
    depth : float or None
        The budget: the largest depth allowed; None for none.
    s_max : float
        The largest base scale.
    detail_gain : float
        ``g``, the gain of the detail layer.

    Returns
    -------
    z_new : array, the shape of ``z``
    s, f : float
    """
    g = float(detail_gain)

    def mapped(s, f=1.0):
        return np.maximum(s * base + (g * f) * detail, s * z)

    s, f = float(s_max), 1.0
    if depth is not None and z.size and float(mapped(s).max()) > depth:
        top0 = float(mapped(0.0).max())
        if top0 > depth:
            s, f = 0.0, depth / top0
        else:
            lo, hi = 0.0, s
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if float(mapped(mid).max()) <= depth:
                    lo = mid
                else:
                    hi = mid
            s = lo
    out = mapped(s, f)
    if depth is not None:
        out = np.minimum(out, depth)
    return out, s, f


# Above this many vertices the base is solved on a proxy (see heat_base).
DIRECT_MAX_N = 300_000


def heat_base(V: np.ndarray, F: np.ndarray, z: np.ndarray, *, detail_scale: float = 0.02,
              couple: np.ndarray | None = None, proxy_vertices: int = 60_000,
              backend: str = "auto") -> tuple[np.ndarray, dict]:
    """Smooth base of a per-vertex field: ``(M + t L) b = M z``, ``t = (detail_scale diag)^2``.

    Cotangent ``L`` and Voronoi mass ``M``.  Up to ``DIRECT_MAX_N`` vertices
    the system is factored directly (a fraction of a second there).  Above,
    it is solved in the span of a proxy's hat functions: ``P`` interpolates
    barycentrically from a vertex-clustered proxy of about ``proxy_vertices``
    vertices (:mod:`spectral_relief.spectral.prolongation`), and ``b = P b_c`` with
    ``(P^T (M + t L) P) b_c = P^T M z`` (Galerkin: the best base in that span
    for the heat energy).  The proxy's edges are about a quarter of the
    smoothing length, so the base it can hold is the one the rule asks for,
    and no factorisation of the full mesh is needed (a slow one on large
    meshes: docs/benchmarks/docstring_timings.md).

    ``couple`` (p, 2) vertex pairs of different parts that overlap in the
    view (:func:`~spectral_relief.relief.constraints.overlap_pairs`) join the
    parts in the smoothing with springs as stiff as a typical mesh edge, so
    that overlapping parts share their base: scaling the base then moves them
    together and the detail, which holds the gap between them, keeps the one
    in front in front.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    z : (n,) float array
        The field to smooth.
    detail_scale : float
        Smoothing length as a share of the bounding-box diagonal.
    couple : (p, 2) int array, optional
        Vertex pairs joined by springs.
    proxy_vertices : int
        Size of the proxy above ``DIRECT_MAX_N`` vertices.
    backend : str
        Sparse factorisation backend.

    Returns
    -------
    base : (n,) float array
    info : dict
        ``method`` and, for the proxy, its size.
    """
    from ..operators.laplacian import laplacian
    from ..operators.solve import factorize

    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    t = (detail_scale * diag) ** 2
    Lc, M = laplacian(V, F, kind="cotan")  # one pass over the faces for both
    n = V.shape[0]
    if couple is not None and len(couple):
        E = np.asarray(couple, dtype=np.int64)
        kappa = float(np.median(np.abs(Lc.data[Lc.data < 0]))) if Lc.nnz else 1.0
        B = sp.csr_matrix((np.tile([1.0, -1.0], E.shape[0]),
                           (np.repeat(np.arange(E.shape[0]), 2), E.reshape(-1))),
                          shape=(E.shape[0], n))
        Lc = Lc + kappa * sp.csr_matrix(B.T @ B)
    A = sp.csr_matrix(M + t * Lc)
    rhs = np.asarray(M.diagonal()) * z
    if n <= DIRECT_MAX_N:
        return factorize(A, backend=backend).solve(rhs), {"method": "direct"}
    from ..spectral.prolongation import build_proxy, prolongation_matrix

    proxy = build_proxy(V, F, target_vertices=proxy_vertices, method="clustering")
    P = prolongation_matrix(V, proxy.vertices, proxy.faces)
    # Proxy vertices that carry (almost) no fine vertex make P rank-deficient:
    # drop them, and shift by a trace-relative epsilon against round-off.
    weight = np.asarray(P.sum(axis=0)).ravel()
    used = np.flatnonzero(weight > 1e-6 * weight.max())
    P = sp.csr_matrix(P[:, used])
    Ac = sp.csr_matrix(P.T @ (A @ P))
    Ac = Ac + (1e-12 * float(Ac.diagonal().mean())) * sp.identity(Ac.shape[0], format="csr")
    bc = factorize(Ac, backend=backend).solve(P.T @ rhs)
    return P @ bc, {"method": "proxy", "proxy_vertices": int(used.size)}


def compress_depth(V: np.ndarray, F: np.ndarray, depth: float | None, *,
                   detail_scale: float = 0.02, detail: float = 1.0, s_max: float = 1.0,
                   split: Callable | None = None, couple: np.ndarray | None = None
                   ) -> tuple[np.ndarray, dict]:
    """Bring the part in front of the plane within ``depth``, keeping its detail.

    The depth ``z`` (clamped at 0) splits into a smooth base ``b``
    (:func:`heat_base`, its parts joined by the ``couple`` pairs, or ``split(z)``
    returning ``(base, detail)``) and the detail ``z - b``. The base is scaled
    (``z' = max(s b + g detail, s z)``, with the largest ``s`` in [0, ``s_max``]
    for which ``max(z') <= depth``, ``g = detail``); the second term is the plain
    linear scaling: it takes over in hollows near the plane, where subtracting the
    detail from a flattened base would push the surface behind the plane and cut
    holes; so every vertex in front of the plane stays in front. When even
    ``s = 0`` leaves the detail deeper than the budget, the detail is scaled too.
    Vertices behind the plane are left as they are (they are clipped). Nothing is
    done when ``depth`` is None (or met), ``s_max`` is 1 and the detail gain is 1.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The relief, the plane at z = 0.
    depth : float or None
        The budget (model units); None for none.
    detail_scale : float
        Smoothing length of the base (:func:`heat_base`), as a share of the diagonal.
    detail : float
        The detail gain ``g``.
    s_max : float
        The largest base scale.
    split : callable, optional
        ``split(z) -> (base, detail)`` instead of :func:`heat_base`.
    couple : (p, 2) int array, optional
        Vertex pairs whose parts share their base.

    Returns
    -------
    V_out : (n, 3) float array
    info : dict
        ``applied``, ``base_scale``, ``detail_scale_factor``, ``detail_gain``.
    """
    z = V[:, 2]
    front = z >= 0
    info: dict = {"applied": False, "base_scale": 1.0, "detail_scale_factor": 1.0,
            "detail_gain": float(detail)}
    zmax = float(z[front].max()) if front.any() else 0.0
    if not front.any() or ((depth is None or zmax <= depth) and s_max == 1.0 and detail == 1.0):
        return V.copy(), info
    zp = np.maximum(z, 0.0)
    if split is not None:
        b, d = split(zp)
    else:
        b, base_info = heat_base(V, F, zp, detail_scale=detail_scale, couple=couple)
        b = np.maximum(b, 0.0)
        d = zp - b
        info["base_solve"] = base_info
    znew, s, f = fit_base_to_budget(zp[front], b[front], d[front], depth, s_max=s_max,
                                    detail_gain=detail)
    out = V.copy()
    out[front, 2] = znew
    info.update(applied=True, base_scale=s, detail_scale_factor=f)
    return out, info
