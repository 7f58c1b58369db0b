"""Depth images of a mesh seen from a view, by ray casting (DESIGN.md section 6).

:func:`depth_map` gives a planar depth image, orthographic or perspective,
with its background mask and the :class:`~spectral_relief.geometry.camera.Camera`
that maps pixels to rays.  Views and cameras come from
:mod:`spectral_relief.geometry.camera`; the rays are cast by
:class:`~spectral_relief.geometry.raycast.RayCaster`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import MeshError, ParameterError
from ..mesh import check_mesh_arrays
from .camera import Camera, eye_direction, view_basis
from .raycast import RayCaster

__all__ = ["Camera", "DepthMap", "depth_map", "view_direction"]


def view_direction(view) -> np.ndarray:
    """Return the unit direction the camera looks along (from the eye toward the object).

    Kept for the relief and bas-relief callers; it is ``-camera.eye_direction(view)``:
    a view (a name such as ``"front"``, a string ``"x,y,z"`` or a 3-vector)
    names the side the viewer stands on, so a vector points from the object
    toward the eye (see :mod:`spectral_relief.geometry.camera`).

    Parameters
    ----------
    view : str or (3,) float
        A view, as for :func:`~spectral_relief.geometry.camera.eye_direction`.

    Returns
    -------
    (3,) float64 array
        Unit vector from the eye toward the object.

    Raises
    ------
    ParameterError
        For an unknown name, a malformed vector, or a zero or non-finite one.

    Examples
    --------
    >>> view_direction("front").tolist(), view_direction("0,0,2").tolist()
    ([-0.0, -0.0, -1.0], [-0.0, -0.0, -1.0])
    """
    return -eye_direction(view)


@dataclass(frozen=True)
class DepthMap:
    """A depth image of a mesh.

    Attributes
    ----------
    depth : (H, W) float64 array
        Planar distance from the camera plane to the first surface hit, in
        mesh units; ``inf`` on background pixels.
    mask : (H, W) bool array
        True where a ray hit the mesh.
    triangle_ids : (H, W) int64 array
        Triangle hit per pixel, -1 on background.
    pixel_size : float
        World size of one pixel (see :class:`Camera`).
    camera : Camera
    """

    depth: np.ndarray
    mask: np.ndarray
    triangle_ids: np.ndarray
    pixel_size: float
    camera: Camera

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(h, w)``."""
        return tuple(self.depth.shape)

    def height(self) -> np.ndarray:
        """Height toward the viewer, ``max(depth) - depth`` on the mask, 0 elsewhere.

        Returns
        -------
        (H, W) float64 array
            A new array; all zeros when no pixel hit the mesh.
        """
        h = np.zeros(self.depth.shape)
        if self.mask.any():
            d = self.depth[self.mask]
            h[self.mask] = d.max() - d
        return h


def depth_map(
    V,
    F,
    *,
    view="front",
    up=None,
    resolution: int = 512,
    projection: str = "orthographic",
    fov: float = 30.0,
    margin: float = 0.02,
) -> DepthMap:
    """Depth image of the mesh ``(V, F)`` seen along ``view``, by ray casting.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    view : str or (3,) float array
        The side the viewer stands on (see
        :func:`spectral_relief.geometry.camera.eye_direction`:
        a vector points from the object toward the eye); default ``"front"``:
        eye on +z, looking along -z.
    up : (3,) float array, optional
        World direction that appears upward in the image; default +y (or -z /
        +z when looking along y).
    resolution : int
        Pixels on the long side of the image (>= 8); the short side follows
        the mesh's projected aspect ratio.
    projection : {"orthographic", "perspective"}
    fov : float
        Perspective only: full angle in degrees (0 < fov < 170) under which
        the eye sees the mesh's bounding sphere; it sets the eye's distance.
        The image is then fitted to the projected mesh.
    margin : float
        Empty border on each side, as a fraction of the long side (0 <= margin
        < 0.25), so that the background surrounds the object.

    Returns
    -------
    DepthMap

    Raises
    ------
    ParameterError
        For a resolution outside [8, 16384], a margin outside [0, 0.25), an
        unknown projection, a perspective fov outside (0, 170), or an invalid
        view or up.
    MeshError
        For invalid arrays, no triangle, or a mesh that is a point or
        projects to one.
    RenderError
        When open3d fails.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    >>> dm = depth_map(V, [[0, 1, 2], [0, 2, 3]], resolution=16)
    >>> dm.depth.shape, bool(dm.mask.any())
    ((16, 16), True)
    """
    V, F = check_mesh_arrays(V, F)
    if F.shape[0] == 0:
        raise MeshError("a depth map needs a mesh with at least one triangle")
    resolution = int(resolution)
    if resolution < 8 or resolution > 16384:
        raise ParameterError(f"resolution must be in [8, 16384], got {resolution}")
    if not 0.0 <= margin < 0.25:
        raise ParameterError(f"margin must be in [0, 0.25), got {margin}")
    if projection not in ("orthographic", "perspective"):
        raise ParameterError(
            f"projection must be 'orthographic' or 'perspective', got {projection!r}")
    forward, right, upv = view_basis(view, up)
    Vu = V[np.unique(F)]
    center = 0.5 * (Vu.min(axis=0) + Vu.max(axis=0))
    radius = float(np.max(np.linalg.norm(Vu - center, axis=1)))
    if not radius > 0:
        raise MeshError("the mesh is a single point; it has no depth map")
    usable = resolution * (1.0 - 2.0 * margin)

    if projection == "orthographic":
        # Camera plane just in front of the bounding sphere.
        origin = center - 1.05 * radius * forward
        P = Vu - origin
        x, y = P @ right, P @ upv
        fov_used = None
    else:
        if not 0.0 < fov < 170.0:
            raise ParameterError(f"fov must be in (0, 170) degrees, got {fov}")
        dist = radius / math.sin(math.radians(fov) / 2.0)
        origin = center - dist * forward
        P = Vu - origin
        z = P @ forward
        x, y = (P @ right) / z, (P @ upv) / z
        fov_used = float(fov)
    x0, x1, y0, y1 = x.min(), x.max(), y.min(), y.max()
    extent = max(x1 - x0, y1 - y0)
    if not extent > 0:
        raise MeshError("the mesh projects to a point along this view")
    step = extent / max(usable - 1.0, 1.0)
    pad = 2.0 * margin * resolution
    W = int(min(resolution, math.ceil((x1 - x0) / step + 1.0 + pad)))
    H = int(min(resolution, math.ceil((y1 - y0) / step + 1.0 + pad)))
    offset = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
    if projection == "orthographic":
        pixel_size = step
    else:
        pixel_size = step * float((center - origin) @ forward)
    cam = Camera(projection=projection, origin=origin, forward=forward, right=right, up=upv,
                 step=float(step), offset=offset, shape=(H, W), pixel_size=float(pixel_size),
                 fov=fov_used)
    O, D = cam.rays()
    t, ids = RayCaster(V, F).cast(O, D)
    depth = t.reshape(H, W)
    ids = ids.reshape(H, W)
    return DepthMap(depth=depth, mask=ids >= 0, triangle_ids=ids,
                    pixel_size=float(pixel_size), camera=cam)
