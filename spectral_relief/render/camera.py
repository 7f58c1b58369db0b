"""Cameras: named views, fitting to a mesh, the pixel rays shared with ray casting."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Camera", "fit_camera", "silhouette_mask"]

# Named views: direction from the object toward the eye, and the image's up.
_VIEWS = {
    "z": ((0, 0, 1), (0, 1, 0)), "-z": ((0, 0, -1), (0, 1, 0)),
    "x": ((1, 0, 0), (0, 1, 0)), "-x": ((-1, 0, 0), (0, 1, 0)),
    "y": ((0, 1, 0), (0, 0, -1)), "-y": ((0, -1, 0), (0, 0, 1)),
    "iso": ((1, 1, 1), (0, 1, 0)),
    "front": ((0, 0, 1), (0, 1, 0)), "back": ((0, 0, -1), (0, 1, 0)),
    "right": ((1, 0, 0), (0, 1, 0)), "left": ((-1, 0, 0), (0, 1, 0)),
    "top": ((0, 1, 0), (0, 0, -1)), "bottom": ((0, -1, 0), (0, 0, 1)),
}



# --------------------------------------------------------------------------- camera

@dataclass(frozen=True)
class Camera:
    """A pinhole or orthographic camera and its image size.

    ``window = (left, right, bottom, top)`` bounds the image in the camera's
    (right, up) axes: in model units for the orthographic projection, in
    tangent units (at distance 1 from the eye) for the perspective one.
    Pixel ``(i, j)`` (row, column; row 0 at the top) looks through
    ``x = left + (j + 0.5) (right - left) / width``,
    ``y = top - (i + 0.5) (top - bottom) / height``.
    """

    projection: str
    eye: tuple
    center: tuple
    up: tuple
    window: tuple
    near: float
    far: float
    width: int
    height: int

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit (forward, right, up) vectors of the camera."""
        f = np.subtract(self.center, self.eye).astype(np.float64)
        f /= np.linalg.norm(f)
        r = np.cross(f, self.up)
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        return f, r, u

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins and directions of one ray per pixel, each ``(height * width, 3)``."""
        f, r, u = self.axes()
        left, right, bottom, top = self.window
        x = left + (np.arange(self.width) + 0.5) * (right - left) / self.width
        y = top - (np.arange(self.height) + 0.5) * (top - bottom) / self.height
        X, Y = np.meshgrid(x, y)
        X, Y = X.reshape(-1, 1), Y.reshape(-1, 1)
        eye = np.asarray(self.eye, dtype=np.float64)
        if self.projection == "orthographic":
            return eye + X * r + Y * u, np.broadcast_to(f, (X.shape[0], 3)).copy()
        return np.broadcast_to(eye, (X.shape[0], 3)).copy(), f + X * r + Y * u

    def to_worker(self) -> dict:
        left, right, bottom, top = self.window
        scale = 1.0 if self.projection == "orthographic" else self.near
        return {"projection": self.projection, "eye": list(self.eye), "center": list(self.center),
                "up": list(self.up), "near": self.near, "far": self.far,
                "window": [left * scale, right * scale, bottom * scale, top * scale]}


def _parse_view(view, up=None) -> tuple[np.ndarray, np.ndarray]:
    user_up = up
    if isinstance(view, str):
        key = view.strip().lower()
        if key.startswith("+"):
            key = key[1:]
        if key not in _VIEWS:
            raise ParameterError(f"unknown view {view!r}; use one of {sorted(_VIEWS)} or a vector (x, y, z)")
        d, up = _VIEWS[key]
    else:
        try:
            d = np.asarray(view, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ParameterError(f"view must be a name or a vector (x, y, z), got {view!r}") from None
        up = (0, 1, 0)
    d = np.asarray(d, dtype=np.float64)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0:
        raise ParameterError(f"view vector must be finite and non-zero, got {view!r}")
    d = d / n
    if user_up is not None:
        try:
            up = np.asarray(user_up, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ParameterError(f"up must be a vector (x, y, z), got {user_up!r}") from None
        un = np.linalg.norm(up)
        if not np.isfinite(un) or un == 0 or abs(np.dot(d, up / un)) > 0.999:
            raise ParameterError(f"up {user_up!r} must be non-zero and not along the view direction")
        return d, up / un
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(d, up)) > 0.99:  # looking along the up axis: take another one
        up = np.array([0.0, 0.0, -1.0]) if d[1] > 0 else np.array([0.0, 0.0, 1.0])
    return d, up


def fit_camera(V, *, view="z", projection: str = "orthographic", size=(800, 600),
               margin: float = 0.05, fov: float = 30.0, reserve_right: int = 0,
               up=None) -> Camera:
    """The camera that looks at ``V`` from ``view`` and frames it in the image.

    Parameters
    ----------
    V : (n, 3) float array
        Points to frame (a mesh's vertices).
    view : str or (3,) float
        ``"z"`` (eye on +z looking toward -z, the relief frame's viewer), ``"-z"``,
        ``"x"``, ``"-x"``, ``"y"``, ``"-y"``, ``"iso"``, or a vector from the object
        toward the eye.
    projection : {"orthographic", "perspective"}
    size : (width, height) int
    margin : float
        Free border, as a fraction of the object's extent.
    fov : float
        Vertical field of view of the perspective camera, degrees.
    reserve_right : int
        Pixels kept free on the right (for a colour bar).
    up : (3,) float, optional
        The direction that points up in the image (default: +y, or -z/+z when
        looking along y).
    """
    V = np.asarray(V, dtype=np.float64)
    w, h = _size(size)
    if projection not in ("orthographic", "perspective"):
        raise ParameterError(f"projection must be 'orthographic' or 'perspective', got {projection!r}")
    if not 0 <= reserve_right < w - 8:
        raise ParameterError(f"reserve_right={reserve_right} leaves no room in a {w} px wide image")
    d, up = _parse_view(view, up)
    lo, hi = V.min(axis=0), V.max(axis=0)
    c = 0.5 * (lo + hi)
    R = float(np.max(np.linalg.norm(V - c, axis=1)))
    R = R if R > 0 else 1.0
    f = -d
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    aspect = (w - reserve_right) / h  # the region the object must fit in
    P = V - c
    if projection == "orthographic":
        dist = 3.0 * R
        px, py = P @ r, P @ u
        near, far = dist - 1.02 * R, dist + 1.02 * R
    else:
        half = math.radians(fov) / 2.0
        half = min(half, math.atan(math.tan(half) * aspect))
        dist = R / math.sin(half)
        depth = dist + P @ f
        px, py = (P @ r) / depth, (P @ u) / depth
        near, far = max(dist - 1.02 * R, 1e-3 * R), dist + 1.02 * R
    cx, cy = 0.5 * (px.max() + px.min()), 0.5 * (py.max() + py.min())
    s = max(0.5 * (py.max() - py.min()), 0.5 * (px.max() - px.min()) / aspect)
    s = (s if s > 0 else R) * (1.0 + 2.0 * margin)
    left, right = cx - s * aspect, cx + s * aspect
    right += reserve_right * (2.0 * s / h)
    eye = c + d * dist
    return Camera(projection, tuple(eye), tuple(c), tuple(u), (left, right, cy - s, cy + s),
                  float(near), float(far), w, h)


def _size(size) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in size)
    except (TypeError, ValueError):
        raise ParameterError(f"size must be (width, height), got {size!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ParameterError(f"image size must be between 16 and 8192 px per side, got {w}x{h}")
    return w, h


def silhouette_mask(V, F, camera: Camera) -> np.ndarray:
    """Pixels whose ray hits the mesh, ``(height, width)`` bool, ray-cast with open3d."""
    from ..raycast import RayCaster

    O, D = camera.rays()
    t, _ = RayCaster(V, F).cast(O, D)
    return np.isfinite(t).reshape(camera.height, camera.width)
