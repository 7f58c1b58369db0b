"""Views: the one table of named views and the one meaning of a view vector.

**A view names the side the viewer stands on: a view vector points from the
object toward the eye.**  ``"front"`` (or ``"z"``) puts the eye on +z looking
along -z, the relief frame's convention (DESIGN.md section 2).  Every command
(render, relief, bas relief, depth maps) reads views through this module,
directly or through :mod:`spectral_relief.geometry.camera`, which re-exports
its names.

Numpy only.  Public API: :data:`NAMED_VIEWS`, :func:`eye_direction`,
:func:`view_basis`, :func:`basis_from_forward`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

__all__ = ["NAMED_VIEWS", "eye_direction", "view_basis", "basis_from_forward"]

#: Named views: (direction from the object toward the eye, the image's default up).
#: Top and bottom views take -z / +z as up so that +x stays on the image's right.
NAMED_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ((0, 0, 1), (0, 1, 0)), "z": ((0, 0, 1), (0, 1, 0)),
    "back": ((0, 0, -1), (0, 1, 0)), "-z": ((0, 0, -1), (0, 1, 0)),
    "right": ((1, 0, 0), (0, 1, 0)), "x": ((1, 0, 0), (0, 1, 0)),
    "left": ((-1, 0, 0), (0, 1, 0)), "-x": ((-1, 0, 0), (0, 1, 0)),
    "top": ((0, 1, 0), (0, 0, -1)), "y": ((0, 1, 0), (0, 0, -1)),
    "bottom": ((0, -1, 0), (0, 0, 1)), "-y": ((0, -1, 0), (0, 0, 1)),
    "iso": ((1, 1, 1), (0, 1, 0)),
}


def _unit(v, what: str, given) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n == 0:
        raise ParameterError(f"{what} must be finite and non-zero, got {given!r}")
    return v / n


def _lookup(view) -> tuple[np.ndarray, np.ndarray | None]:
    """Return (unit eye direction, default up or None) of a name, ``"x,y,z"`` or vector."""
    if isinstance(view, str):
        key = view.strip().lower()
        key = key[1:] if key.startswith("+") else key
        if key in NAMED_VIEWS:
            named, up = NAMED_VIEWS[key]
            return _unit(named, "view", view), np.asarray(up, dtype=np.float64)
        try:
            d = np.array([float(s) for s in key.split(",")], dtype=np.float64)
        except ValueError:
            d = np.zeros(0)
        if d.shape != (3,):
            raise ParameterError(f"unknown view {view!r}; use one of {sorted(NAMED_VIEWS)} "
                                 "or a vector 'x,y,z' from the object toward the eye")
    else:
        try:
            d = np.asarray(view, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ParameterError(
                f"view must be a name or a vector (x, y, z), got {view!r}") from None
    return _unit(d, "view vector", view), None


def eye_direction(view) -> np.ndarray:
    """Return the unit vector from the object toward the eye for a view.

    Parameters
    ----------
    view : str or (3,) float
        A name of :data:`NAMED_VIEWS` (``"front"``/``"z"``: eye on +z), a string
        ``"x,y,z"`` or a 3-vector, pointing from the object toward the eye.

    Returns
    -------
    (3,) float64 array

    Raises
    ------
    ParameterError
        For an unknown name, a malformed vector, or a zero or non-finite one.

    Examples
    --------
    >>> eye_direction("front").tolist(), eye_direction("0,0,-2").tolist()
    ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0])
    """
    return _lookup(view)[0]


def basis_from_forward(forward, up=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complete a viewing direction to a right-handed ``(forward, right, up)`` frame.

    ``right = forward x up`` and ``right x up = -forward``.  Without ``up``: +y,
    or, looking along y, -z (looking down) / +z (looking up), so images are
    not mirrored.  A given ``up`` is made orthogonal to ``forward``.

    Parameters
    ----------
    forward : (3,) float
        Viewing direction (from the eye into the scene); normalised here.
    up : (3,) float, optional
        Direction shown upward in the image.

    Returns
    -------
    forward, right, up : (3,) float64 arrays
        Unit vectors.

    Raises
    ------
    ParameterError
        When ``up`` is zero or (nearly) parallel to ``forward``.
    """
    f = _unit(forward, "view direction", forward)
    if up is None:
        u = np.array([0.0, 1.0, 0.0])
        if abs(f @ u) > 0.99:
            u = np.array([0.0, 0.0, -1.0]) if f[1] < 0 else np.array([0.0, 0.0, 1.0])
    else:
        try:
            u = np.asarray(up, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ParameterError(f"up must be a vector (x, y, z), got {up!r}") from None
        u = _unit(u, "up", up)
        if abs(f @ u) > 0.999:
            raise ParameterError(f"up {tuple(np.round(u, 3))} must not be along the view direction")
    u = u - (u @ f) * f
    u /= np.linalg.norm(u)
    r = np.cross(f, u)
    return f, r / np.linalg.norm(r), u


def view_basis(view, up=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the unit ``(forward, right, up)`` of a view; ``forward = -eye_direction(view)``.

    Parameters
    ----------
    view : str or (3,) float
        See :func:`eye_direction`.
    up : (3,) float, optional
        Direction shown upward in the image; default the named view's (y for
        side views, -z for top, +z for bottom), else as :func:`basis_from_forward`.

    Returns
    -------
    forward, right, up : (3,) float64 arrays
        Unit vectors of a right-handed frame.

    Raises
    ------
    ParameterError
        For an invalid view, or an ``up`` that is zero or along the view direction.

    Examples
    --------
    >>> # looking down: +x to the image's right, -z up in the image
    >>> [(a + 0.0).round(3).tolist() for a in view_basis("top")]
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
    """
    d, default_up = _lookup(view)
    return basis_from_forward(-d, default_up if up is None else up)
