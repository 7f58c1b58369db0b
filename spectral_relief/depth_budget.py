"""The depth budget of a relief (DESIGN.md 4.9): a range compression that keeps detail.

:func:`compress_depth` splits the depth into a smooth base (implicit heat
smoothing with the cotangent Laplacian) and the detail, and
:func:`fit_base_to_budget` scales the base until the relief fits; the full and
the reduced solvers share that rule.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["fit_base_to_budget", "compress_depth"]


def fit_base_to_budget(z, base, detail, depth: float | None, *, s_max: float = 1.0
                       ) -> tuple[np.ndarray, float, float]:
    """Scale the smooth base of depths ``z = base + detail`` (all >= 0) to a budget.

    The new depth is ``max(s base + f detail, s z)``: the detail keeps its
    depth (``f = 1``) while the base is scaled by ``s``; the linear term
    ``s z`` takes over in hollows, where subtracting the full detail from a
    flattened base would push the surface behind the plane.  ``s`` is
    ``s_max`` when that meets ``depth`` (or there is no budget), else the
    largest ``s`` in [0, ``s_max``] that does (bisection: the map grows with
    ``s``).  When even ``s = 0`` leaves the detail deeper than the budget, the
    detail is scaled too (``f < 1``).

    Returns
    -------
    z_new : array, the shape of ``z``
    s, f : float
    """
    def mapped(s, f=1.0):
        return np.maximum(s * base + f * detail, s * z)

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


def compress_depth(V: np.ndarray, F: np.ndarray, depth: float, *, detail_scale: float = 0.02,
                   backend: str = "auto") -> tuple[np.ndarray, dict]:
    """Bring the part in front of the plane within ``depth``, keeping its detail.

    The depth ``z`` (clamped at 0) splits into a smooth base ``b`` (implicit
    heat smoothing, ``(M + t L) b = M z`` with the cotangent Laplacian and
    ``t = (detail_scale * diagonal)^2``) and the detail ``z - b``.  Only the
    base is scaled: ``z' = max(s b + detail, s z)``, with the largest ``s`` in
    [0, 1] for which ``max(z') <= depth``; the detail keeps its depth.  The
    second term is the plain linear scaling: it takes over in hollows near
    the plane, where subtracting the full detail from a flattened base would
    push the surface behind the plane and cut holes into it; so every vertex
    in front of the plane stays in front.  When even ``s = 0`` leaves the
    detail deeper than the budget, the detail is scaled too.  Vertices behind
    the plane are left as they are (they are clipped).

    Returns
    -------
    V_out : (n, 3) float array
    info : dict
        ``applied``, ``base_scale``, ``detail_scale_factor``.
    """
    from .laplacian import cotangent_laplacian, mass_matrix
    from .solve import factorize

    z = V[:, 2]
    front = z >= 0
    zmax = float(z[front].max()) if front.any() else 0.0
    if zmax <= depth:
        return V.copy(), {"applied": False, "base_scale": 1.0, "detail_scale_factor": 1.0}
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    t = (detail_scale * diag) ** 2
    L = cotangent_laplacian(V, F)
    M = mass_matrix(V, F, kind="voronoi")
    zp = np.maximum(z, 0.0)
    b = factorize(sp.csr_matrix(M + t * L), backend=backend).solve(M @ zp)
    b = np.maximum(b, 0.0)
    d = zp - b
    fm = front

    znew, s, detail_factor = fit_base_to_budget(zp[fm], b[fm], d[fm], depth)
    out = V.copy()
    out[fm, 2] = znew
    return out, {"applied": True, "base_scale": s, "detail_scale_factor": detail_factor}
