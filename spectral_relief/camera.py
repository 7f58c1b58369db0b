"""Named views and the meaning of a view vector, for every command.

A view (a name or a vector ``x,y,z``) names the side the viewer stands on:
the vector points from the object toward the eye.  ``front`` (``z``) puts the
eye on +z looking along -z, the relief frame's convention.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ParameterError

__all__ = ["VIEWS", "eye_direction", "view_basis"]

#: Named views: direction from the object toward the eye.
VIEWS = {
    "front": (0.0, 0.0, 1.0), "z": (0.0, 0.0, 1.0),
    "back": (0.0, 0.0, -1.0), "-z": (0.0, 0.0, -1.0),
    "right": (1.0, 0.0, 0.0), "x": (1.0, 0.0, 0.0),
    "left": (-1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
    "top": (0.0, 1.0, 0.0), "y": (0.0, 1.0, 0.0),
    "bottom": (0.0, -1.0, 0.0), "-y": (0.0, -1.0, 0.0),
    "iso": (1.0, 1.0, 1.0),
}


def eye_direction(view) -> np.ndarray:
    """Unit vector from the object toward the eye, from a view name or a 3-vector."""
    if isinstance(view, str):
        key = view.strip().lower()
        if key in VIEWS:
            d = np.array(VIEWS[key], dtype=np.float64)
        else:
            try:
                d = np.array([float(s) for s in key.split(",")], dtype=np.float64)
            except ValueError:
                d = np.zeros(0)
            if d.shape != (3,):
                raise ParameterError(f"view {view!r}: give one of {sorted(VIEWS)} or a vector "
                                     "'x,y,z' pointing from the object toward the eye")
    else:
        d = np.asarray(view, dtype=np.float64).reshape(-1)
        if d.shape != (3,):
            raise ParameterError(f"view must be a 3-vector, got shape {d.shape}")
    n = float(np.linalg.norm(d))
    if not math.isfinite(n) or n == 0:
        raise ParameterError(f"view {view!r} must be finite and non-zero")
    return d / n


def view_basis(view, up=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit ``(forward, right, up)`` of a view; ``right x up = -forward``."""
    forward = -eye_direction(view)
    if up is None:
        up = np.array([0.0, 1.0, 0.0])
        if abs(forward @ up) > 0.99:
            up = np.array([0.0, 0.0, -1.0]) if forward[1] < 0 else np.array([0.0, 0.0, 1.0])
    up = np.asarray(up, dtype=np.float64).reshape(3)
    u = up - (up @ forward) * forward
    nu = np.linalg.norm(u)
    if not nu > 1e-9:
        raise ParameterError("the up vector must not be parallel to the view direction")
    u /= nu
    return forward, np.cross(forward, u), u
