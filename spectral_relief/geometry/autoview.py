"""The view ``auto`` stands for, chosen from the mesh (both reliefs use it)."""

from __future__ import annotations

import numpy as np

from ..operators.laplacian import mass_matrix
from .raycast import RayCaster

__all__ = ["auto_view"]


def auto_view(V: np.ndarray, F: np.ndarray, *, samples: int = 20000, seed: int = 0
              ) -> tuple[str, dict]:
    """Choose the view ``auto`` stands for.

    The bounding-box axis of least extent, facing the side that shows more
    surface.

    Of the two sides of that axis, the one whose visible vertices (sampled,
    ray cast from far away on that side) carry more area wins; a tie keeps
    the + side.

    Parameters
    ----------
    V : (n, 3) float64 array
    F : (m, 3) int64 array
        Triangle mesh, already validated; at least one triangle.
    samples : int
        At most this many referenced vertices are ray cast per side (a seeded
        random sample when there are more).
    seed : int
        Seed of that sample.

    Returns
    -------
    view : str
        A named view (``front``, ``back``, ``right``, ...).
    info : dict
        ``extent`` (the bounding box's 3 extents), ``axis`` (``"x"``, ``"y"``
        or ``"z"``) and ``visible_area`` (the sampled visible vertex area of
        each of the two named sides).

    Raises
    ------
    RenderError
        When open3d fails.
    """
    used = np.zeros(V.shape[0], bool)
    used[F.reshape(-1)] = True
    lo, hi = V[used].min(0), V[used].max(0)
    ext = hi - lo
    axis = int(np.argmin(ext))
    names = (("right", "left"), ("top", "bottom"), ("front", "back"))[axis]
    area = np.asarray(mass_matrix(V, F, kind="barycentric").diagonal())
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(used)
    if idx.size > samples:
        idx = np.sort(rng.choice(idx, samples, replace=False))
    caster = RayCaster(V, F)
    diag = float(np.linalg.norm(ext))
    centre = 0.5 * (lo + hi)
    shown = []
    for sign in (1.0, -1.0):
        eye = np.zeros(3)
        eye[axis] = sign
        u = centre + eye * (0.5 * ext[axis] + 50.0 * diag)
        D = V[idx] - u
        t, _ = caster.cast(np.broadcast_to(u, D.shape), D)
        dist = np.linalg.norm(D, axis=1)
        vis = t >= 1.0 - 1e-4 * diag / np.maximum(dist, 1e-300)
        shown.append(float(area[idx][vis].sum()))
    pick = 0 if shown[0] >= shown[1] * (1 - 1e-9) else 1
    return names[pick], {"extent": ext.tolist(), "axis": "xyz"[axis],
                         "visible_area": {names[0]: shown[0], names[1]: shown[1]}}
