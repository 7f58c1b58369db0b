"""One-point forced perspective (DESIGN.md section 4.2).

Each vertex moves along the line toward the vanishing point ``a`` by an
amount that grows with its distance from the view plane ``z = u_z``::

    vp_x = v_x - (v_x - a_x) (v_z - u_z) / (a_z - u_z)      (same for y)
    vp_z = v_z

Vertices on the view plane do not move; a vertex at depth ``a_z`` lands on
``a``.  With ``a`` behind the relief plane, far parts of the scene shrink
toward ``a`` as on a stage set, which strengthens the sense of depth once the
depth itself is compressed.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..mesh import as_vertices

__all__ = ["forced_perspective", "vanishing_point_for_strength"]


def _point(p, name: str) -> np.ndarray:
    arr = np.asarray(p, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be three finite numbers, got {p!r}")
    return arr


def forced_perspective(V, *, viewpoint, vanishing=None) -> np.ndarray:
    """Deform vertices toward a vanishing point (one-point forced perspective).

    Parameters
    ----------
    V : (n, 3) float array
        Vertices in the relief frame (relief plane ``z = 0``, viewer on +z).
    viewpoint : (3,) float array
        The viewer ``u``; only ``u_z`` (the view plane) enters the formula.
    vanishing : (3,) float array or None
        The vanishing point ``a``; ``None`` (at infinity) leaves ``V`` unchanged.

    Returns
    -------
    (n, 3) float64 array
        A new array; ``V`` is not modified.

    Raises
    ------
    ParameterError
        When ``a_z == u_z`` (the vanishing point on the view plane: the
        formula divides by zero) or the points are not finite.

    Examples
    --------
    >>> import numpy as np
    >>> forced_perspective([[2.0, 0, 0]], viewpoint=[0, 0, 10], vanishing=[0, 0, -10])
    array([[1., 0., 0.]])
    """
    V = as_vertices(V, name="forced_perspective")
    u = _point(viewpoint, "viewpoint")
    if vanishing is None:
        return V.copy()
    a = _point(vanishing, "vanishing point")
    denom = a[2] - u[2]
    if denom == 0.0:
        raise ParameterError(
            f"the vanishing point's depth ({a[2]:g}) equals the viewpoint's ({u[2]:g}): "
            "put the vanishing point behind the relief plane (a_z < 0)")
    t = (V[:, 2] - u[2]) / denom  # seed eq.: fraction of the way toward a
    out = V.copy()
    out[:, :2] -= (V[:, :2] - a[:2]) * t[:, None]
    return out


def vanishing_point_for_strength(center_xy, viewpoint_z: float, strength: float) -> np.ndarray:
    """Place the vanishing point on the view axis for a given strength.

    Points on the relief plane move ``strength`` of the way toward it.

    At ``z = 0`` the formula gives ``t = u_z / (u_z - a_z)``; solving for
    ``a_z`` gives ``a_z = u_z (1 - 1 / strength)``.

    Parameters
    ----------
    center_xy : (2,) float array
        x and y of the vanishing point (the scene's centre).
    viewpoint_z : float
        ``u_z > 0``.
    strength : float
        In (0, 1): 0.2 shrinks the scene at the relief plane by 20 % toward
        the centre, and proportionally less closer to the viewer.

    Returns
    -------
    (3,) float array
        The vanishing point ``(cx, cy, a_z)``, behind the plane (``a_z < 0``).

    Raises
    ------
    ParameterError
        When ``strength`` is outside (0, 1) or ``viewpoint_z <= 0``.
    """
    if not 0.0 < strength < 1.0:
        raise ParameterError(f"perspective strength must be in (0, 1), got {strength}")
    if viewpoint_z <= 0:
        raise ParameterError("the viewpoint must be in front of the relief plane (u_z > 0)")
    cx, cy = np.asarray(center_xy, dtype=np.float64).reshape(2)
    return np.array([cx, cy, viewpoint_z * (1.0 - 1.0 / strength)])
