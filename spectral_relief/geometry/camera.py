"""Cameras: the one meaning of a pixel's ray, and the camera that frames a mesh.

:class:`Camera` maps pixels to rays (orthographic or pinhole) and points to
pixels; :func:`fit_camera` builds the camera that frames a mesh from a view.
Views come from :mod:`spectral_relief.geometry.views` (**a view vector points
from the object toward the eye**); this module re-exports its names, so
every command (render, relief, bas relief, depth maps) can read views and
cameras from here.

Numpy only (no open3d): the ray-casting and rendering adapters build on it.

Public API: :data:`NAMED_VIEWS`, :func:`eye_direction`, :func:`view_basis`,
:func:`basis_from_forward`, :class:`Camera`, :func:`fit_camera`, :func:`image_size`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .views import NAMED_VIEWS, basis_from_forward, eye_direction, view_basis

__all__ = ["NAMED_VIEWS", "eye_direction", "view_basis", "basis_from_forward", "Camera",
           "fit_camera", "image_size"]


# --------------------------------------------------------------------------- camera

@dataclass(frozen=True)
class Camera:
    """A camera that maps pixels to rays (orthographic or pinhole).

    Pixel ``(i, j)`` (row ``i`` from the top, column ``j`` from the left) has
    its centre at image-plane coordinates
    ``x = offset[0] + (j - (W - 1) / 2) * step`` along ``right`` and
    ``y = offset[1] - (i - (H - 1) / 2) * step`` along ``up``.

    - ``orthographic``: ``step`` is in world units; the ray starts at
      ``origin + x right + y up`` and goes along ``forward``.
    - ``perspective``: ``step`` is in tangent units; the ray starts at the eye
      ``origin`` and goes along ``forward + x right + y up``.

    In both cases the ray parameter of a hit is its *planar* depth: distance
    along ``forward`` from the camera plane (through ``origin``).

    Attributes
    ----------
    projection : {"orthographic", "perspective"}
    origin, forward, right, up : (3,) float arrays
    step : float
    offset : (2,) float array
    shape : (H, W)
    pixel_size : float
        World size of one pixel: ``step`` (orthographic), or ``step`` times the
        distance from the eye to the scene's centre (perspective).
    fov : float or None
        Perspective only: full angle in degrees.
    near, far : float or None
        Depth range of the scene along ``forward`` (for rasterisers).
    """

    projection: str
    origin: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    step: float
    offset: np.ndarray
    shape: tuple[int, int]
    pixel_size: float
    fov: float | None = None
    near: float | None = None
    far: float | None = None

    @property
    def width(self) -> int:
        """Image width, pixels."""
        return int(self.shape[1])

    @property
    def height(self) -> int:
        """Image height, pixels."""
        return int(self.shape[0])

    @property
    def eye(self) -> np.ndarray:
        """Camera position ``(3,)`` float64 (the origin of perspective rays)."""
        return np.asarray(self.origin, dtype=np.float64)

    @property
    def window(self) -> tuple[float, float, float, float]:
        """``(left, right, bottom, top)`` of the image in the (right, up) plane coordinates."""
        H, W = self.shape
        ox, oy = float(self.offset[0]), float(self.offset[1])
        return (ox - W * self.step / 2, ox + W * self.step / 2, oy - H * self.step / 2,
                oy + H * self.step / 2)

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the unit ``(forward, right, up)`` vectors.

        Returns
        -------
        forward, right, up : (3,) float arrays
            The camera's stored vectors (not copies).
        """
        return self.forward, self.right, self.up

    def rays_at(self, rows, cols, *, shift=None, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
        """Origins and directions of rays through continuous pixel coordinates.

        ``rows == i, cols == j`` is the centre of pixel ``(i, j)``; fractional
        values sample inside a pixel (supersampling).  Each output is ``(p, 3)``
        (a broadcast view where all rays share it).  ``shift`` is subtracted
        from the origins (a ray caster's centre) before the conversion to
        ``dtype``, so float32 rays keep their precision.

        Parameters
        ----------
        rows, cols : (p,) float arrays
            Continuous pixel coordinates (flattened; same length).
        shift : (3,) float array, optional
            Subtracted from the origins before the conversion to ``dtype``.
        dtype : numpy dtype
            dtype of the returned arrays (default float64).

        Returns
        -------
        origins, directions : (p, 3) arrays of ``dtype``
            Directions are not normalised (perspective: ``forward + x right + y up``);
            the shared one of the two is a read-only broadcast view.
        """
        H, W = self.shape
        cf = np.asarray(cols, dtype=np.float64).reshape(-1)
        rf = np.asarray(rows, dtype=np.float64).reshape(-1)
        x = self.offset[0] + (cf - (W - 1) / 2.0) * self.step
        y = self.offset[1] - (rf - (H - 1) / 2.0) * self.step
        x, y = x.astype(dtype)[:, None], y.astype(dtype)[:, None]
        o = np.asarray(self.origin, dtype=np.float64) - (
            0.0 if shift is None else np.asarray(shift))
        o, f = o.astype(dtype), np.asarray(self.forward, dtype=dtype)
        r, u = np.asarray(self.right, dtype=dtype), np.asarray(self.up, dtype=dtype)
        if self.projection == "orthographic":
            return o + x * r + y * u, np.broadcast_to(f, (x.shape[0], 3))
        return np.broadcast_to(o, (x.shape[0], 3)), f + x * r + y * u

    def ray_block(self, rows, cols, *, shift=None) -> np.ndarray:
        """Return float32 rays (origin, then direction) through a block of pixel centres.

        Row-major, ``(len(rows) * len(cols), 6)``: the same values as
        :meth:`rays_at` with ``dtype=np.float32`` on that grid, without its
        per-ray temporaries.

        Parameters
        ----------
        rows, cols : (r,) and (c,) int arrays
            The block's pixel rows and columns.
        shift : (3,) float array, optional
            Subtracted from the origins before the float32 conversion.

        Returns
        -------
        (r * c, 6) float32 array
            Per ray, the origin's three components then the direction's.
        """
        H, W = self.shape
        cf = np.asarray(cols, dtype=np.float64).reshape(-1)
        rf = np.asarray(rows, dtype=np.float64).reshape(-1)
        x = self.offset[0] + (cf - (W - 1) / 2.0) * self.step
        y = self.offset[1] - (rf - (H - 1) / 2.0) * self.step
        x, y = x.astype(np.float32)[:, None], y.astype(np.float32)[:, None]
        o = np.asarray(self.origin, dtype=np.float64) - (
            0.0 if shift is None else np.asarray(shift))
        o, f = o.astype(np.float32), np.asarray(self.forward, dtype=np.float32)
        r, u = np.asarray(self.right, dtype=np.float32), np.asarray(self.up, dtype=np.float32)
        out = np.empty((y.shape[0], x.shape[0], 6), dtype=np.float32)
        ortho = self.projection == "orthographic"
        base, fixed = (o, f) if ortho else (f, o)
        first = 0 if ortho else 3
        # (o + x r) + y u, as rays_at adds them, one component at a time: a (rows, cols)
        # pass per component (numpy's loops over (.., 3) rows are several times slower)
        for k in range(3):
            np.add(base[k] + x[:, 0] * r[k], (y[:, 0] * u[k])[:, None], out=out[..., first + k])
            out[..., 3 - first + k] = fixed[k]
        return out.reshape(-1, 6)

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins and directions of one ray per pixel centre, row-major.

        Returns
        -------
        origins, directions : (H * W, 3) float64 arrays
            As :meth:`rays_at` at every pixel centre.
        """
        H, W = self.shape
        rows, cols = np.divmod(np.arange(H * W), W)
        return self.rays_at(rows, cols)

    def project(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous pixel coordinates and planar depth of 3D points.

        Parameters
        ----------
        points : (p, 3) float array
            World points (anything that reshapes to ``(-1, 3)``).

        Returns
        -------
        rows, cols : (p,) float arrays
            Pixel-centre coordinates (``rows == i`` at the centre of row i).
        depth : (p,) float array
            Distance along ``forward`` from the camera plane.
        """
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.origin
        depth = P @ self.forward
        x, y = P @ self.right, P @ self.up
        if self.projection == "perspective":
            with np.errstate(divide="ignore", invalid="ignore"):
                x, y = x / depth, y / depth
        H, W = self.shape
        cols = (x - self.offset[0]) / self.step + (W - 1) / 2.0
        rows = -(y - self.offset[1]) / self.step + (H - 1) / 2.0
        return rows, cols, depth


def image_size(size) -> tuple[int, int]:
    """Validate ``(width, height)`` in pixels (16-8192 per side).

    Parameters
    ----------
    size : (width, height)
        Two values convertible to int.

    Returns
    -------
    width, height : int

    Raises
    ------
    ParameterError
        When ``size`` is not two integers or a side is outside 16-8192.
    """
    try:
        w, h = (int(x) for x in size)
    except (TypeError, ValueError):
        raise ParameterError(f"size must be (width, height), got {size!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ParameterError(f"image size must be between 16 and 8192 px per side, got {w}x{h}")
    return w, h


def fit_camera(V, *, view="z", projection: str = "orthographic", size=(800, 600),
               margin: float = 0.05, fov: float = 30.0, reserve_right: int = 0,
               up=None) -> Camera:
    """Build the camera that looks at ``V`` from ``view`` and frames it in the image.

    Parameters
    ----------
    V : (n, 3) float array
        Points to frame (a mesh's vertices).
    view : str or (3,) float
        A view (see :func:`eye_direction`): the side the eye is on.
    projection : {"orthographic", "perspective"}
    size : (width, height) int
    margin : float
        Free border, as a fraction of the object's extent.
    fov : float
        Vertical field of view of the perspective camera, degrees.
    reserve_right : int
        Pixels kept free on the right (for a colour bar).
    up : (3,) float, optional
        The direction that points up in the image (see :func:`view_basis`).

    Returns
    -------
    Camera

    Raises
    ------
    ParameterError
        For an invalid size, projection, view or up, or a negative
        ``reserve_right`` or one that leaves fewer than 9 pixels.

    Examples
    --------
    >>> cam = fit_camera([[0, 0, 0], [1, 1, 0]], size=(40, 30))
    >>> cam.shape, (cam.forward + 0.0).tolist()
    ((30, 40), [0.0, 0.0, -1.0])
    """
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    w, h = image_size(size)
    if projection not in ("orthographic", "perspective"):
        raise ParameterError(
            f"projection must be 'orthographic' or 'perspective', got {projection!r}")
    if not 0 <= reserve_right < w - 8:
        raise ParameterError(f"reserve_right={reserve_right} leaves no room in a {w} px wide image")
    f, r, u = view_basis(view, up)
    lo, hi = V.min(axis=0), V.max(axis=0)
    c = 0.5 * (lo + hi)
    R = float(np.max(np.linalg.norm(V - c, axis=1)))
    R = R if R > 0 else 1.0
    aspect = (w - reserve_right) / h  # the region the object must fit in
    P = V - c
    if projection == "orthographic":
        dist = 3.0 * R
        px, py = P @ r, P @ u
        near, far = dist - 1.02 * R, dist + 1.02 * R
        fov_used = None
    else:
        half = math.radians(fov) / 2.0
        half = min(half, math.atan(math.tan(half) * aspect))
        dist = R / math.sin(half)
        depth = dist + P @ f
        px, py = (P @ r) / depth, (P @ u) / depth
        near, far = max(dist - 1.02 * R, 1e-3 * R), dist + 1.02 * R
        fov_used = float(fov)
    cx, cy = 0.5 * (px.max() + px.min()), 0.5 * (py.max() + py.min())
    s = max(0.5 * (py.max() - py.min()), 0.5 * (px.max() - px.min()) / aspect)
    s = (s if s > 0 else R) * (1.0 + 2.0 * margin)
    step = 2.0 * s / h
    # the object's region is centred on (cx, cy); the reserved strip extends it to the right
    offset = np.array([cx + reserve_right * step / 2.0, cy])
    eye = c - f * dist
    pixel_size = step if projection == "orthographic" else step * dist
    return Camera(projection, eye, f, r, u, float(step), offset, (h, w), float(pixel_size),
                  fov_used, float(near), float(far))
