"""Ray casting against a triangle mesh: the project's one open3d adapter for it.

Two entry points:

- :func:`cast_rays` (and the reusable :class:`RayCaster`): first hit of many
  rays in one batch, as ``(t_hit, triangle_ids)`` with ``inf`` / ``-1`` for
  misses.  This is what per-vertex visibility (DESIGN.md section 4.3) and the
  depth map use.
- :func:`depth_map`: a depth image of a mesh seen from a view direction,
  orthographic or perspective, with its background mask and the
  :class:`~spectral_relief.camera.Camera` that maps pixels to rays (DESIGN.md
  section 6).  Views and cameras come from :mod:`spectral_relief.camera`.

open3d is imported lazily, inside the functions, so importing this module is
cheap; its failures are re-raised as :class:`~spectral_relief.errors.RenderError`.
open3d works in float32: the mesh and the ray origins are shifted to the
mesh's bounding-box centre before the conversion, so precision does not depend
on where the model sits in space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import check_mesh_arrays
from .camera import Camera, basis_from_forward, eye_direction, view_basis
from .errors import DependencyError, MeshError, ParameterError, RenderError

__all__ = ["RayCaster", "cast_rays", "Camera", "DepthMap", "depth_map", "view_direction"]

def _open3d():
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - open3d is a dependency
        raise DependencyError(
            "ray casting needs open3d (pip install open3d-cpu, or open3d)") from exc
    return o3d


class RayCaster:
    """A mesh's ray-casting acceleration structure, built once, queried many times.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        Triangle mesh; at least one triangle.

    Notes
    -----
    Caches open3d's ``RaycastingScene`` (an Embree BVH) for the mesh, in
    float32 coordinates relative to the bounding-box centre.  Building it costs
    about as much as casting a few hundred thousand rays, so reuse one caster
    for repeated queries on the same mesh.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> rc = RayCaster(V, [[0, 1, 2]])
    >>> t, tri = rc.cast([[0.2, 0.2, 1.0]], [[0, 0, -1.0]])
    >>> round(float(t[0]), 5), int(tri[0])
    (1.0, 0)
    """

    def __init__(self, V, F):
        V, F = check_mesh_arrays(V, F)
        if F.shape[0] == 0:
            raise MeshError("ray casting needs a mesh with at least one triangle")
        if F.max() >= 2**32 - 1:
            raise MeshError("ray casting supports at most 2**32 - 2 vertices")
        o3d = _open3d()
        lo, hi = V.min(axis=0), V.max(axis=0)
        self._center = 0.5 * (lo + hi)
        self.n_faces = int(F.shape[0])
        try:
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(V - self._center, dtype=np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(F, dtype=np.uint32)),
            )
        except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
            raise RenderError(f"open3d could not build the ray-casting scene: {exc}") from exc
        self._scene = scene

    def cast(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """First hit of each ray, all rays in one batch.

        Parameters
        ----------
        origins : (r, 3) float array
        directions : (r, 3) float array
            Need not be unit vectors: ``t_hit`` is measured in units of each
            direction's length (the hit point is ``origin + t_hit * direction``).
            A (3,) origin or direction is broadcast to all rays.

        Returns
        -------
        t_hit : (r,) float64 array
            Ray parameter of the first hit, ``inf`` where the ray misses.
        triangle_ids : (r,) int64 array
            Index into ``F`` of the triangle hit, ``-1`` where the ray misses.

        Raises
        ------
        ParameterError
            When the arrays have the wrong shape, are not finite, or a
            direction is zero.
        RenderError
            When open3d fails.
        """
        rays = self._ray_block(origins, directions)
        r = rays.shape[0]
        if r == 0:
            return np.zeros(0), np.zeros(0, np.int64)
        o3d = _open3d()
        try:
            ans = self._scene.cast_rays(o3d.core.Tensor(rays))
            t = ans["t_hit"].numpy().astype(np.float64)
            ids = ans["primitive_ids"].numpy().astype(np.int64)
        except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
            raise RenderError(f"open3d ray casting failed on {r} rays: {exc}") from exc
        miss = ~np.isfinite(t) | (ids >= self.n_faces) | (ids < 0)
        t[miss] = np.inf
        ids[miss] = -1
        return t, ids

    def _ray_block(self, origins, directions) -> np.ndarray:
        """The checked ``(r, 6)`` float32 block of :meth:`cast`'s arguments, origins
        relative to :attr:`center` (ParameterError as documented there)."""
        O = np.asarray(origins, dtype=np.float64)
        D = np.asarray(directions, dtype=np.float64)
        if O.ndim == 1:
            O = O.reshape(1, 3) if O.shape == (3,) else O
        if D.ndim == 1:
            D = D.reshape(1, 3) if D.shape == (3,) else D
        if O.ndim != 2 or O.shape[1] != 3 or D.ndim != 2 or D.shape[1] != 3:
            raise ParameterError(
                f"origins and directions must have shape (r, 3), got {O.shape} and {D.shape}")
        r = max(O.shape[0], D.shape[0])
        if O.shape[0] not in (1, r) or D.shape[0] not in (1, r):
            raise ParameterError(
                f"origins ({O.shape[0]}) and directions ({D.shape[0]}) must have the same "
                "number of rows (or one row, broadcast)")
        if not (np.isfinite(O).all() and np.isfinite(D).all()):
            raise ParameterError("ray origins and directions must be finite")
        if r == 0:
            return np.zeros((0, 6), np.float32)
        if np.any(np.einsum("ij,ij->i", D, D) == 0):
            raise ParameterError("ray directions must be non-zero vectors")
        rays = np.empty((r, 6), dtype=np.float32)
        rays[:, :3] = O - self._center
        rays[:, 3:] = D
        return rays

    @property
    def center(self) -> np.ndarray:
        """The shift applied to coordinates before the float32 conversion, ``(3,)``."""
        return self._center.copy()

    def cast_block(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hit of each ray with its barycentric coordinates, all rays in one batch.

        For renderers: ``rays`` is a trusted float32 ``(r, 6)`` block (origin
        relative to :attr:`center`, then direction), not validated as in :meth:`cast`.

        Returns
        -------
        t_hit : (r,) float32 array
            ``inf`` where the ray misses.
        triangle_ids : (r,) int64 array
            ``-1`` where the ray misses.
        uv : (r, 2) float32 array
            The hit is ``(1 - u - v) V[f0] + u V[f1] + v V[f2]`` of its triangle ``f``.
        """
        o3d = _open3d()
        try:
            ans = self._scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)))
            t = ans["t_hit"].numpy()
            ids = ans["primitive_ids"].numpy().astype(np.int64)
            uv = ans["primitive_uvs"].numpy()
        except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
            raise RenderError(f"open3d ray casting failed on {len(rays)} rays: {exc}") from exc
        miss = ~np.isfinite(t) | (ids >= self.n_faces) | (ids < 0)
        t[miss] = np.inf
        ids[miss] = -1
        return t, ids, uv

    def crossed_faces(self, origins, directions, *, tmax: float = np.inf) -> np.ndarray:
        """Every triangle that some ray crosses before ``tmax`` (in units of its
        direction's length), as sorted unique indices into ``F``.

        ``origins`` and ``directions`` as in :meth:`cast` (a (3,) row broadcasts;
        the same checks); one batch through Embree's all-hits query
        (``list_intersections``).
        """
        rays = self._ray_block(origins, directions)
        r = rays.shape[0]
        if r == 0:
            return np.zeros(0, np.int64)
        o3d = _open3d()
        try:
            ans = self._scene.list_intersections(o3d.core.Tensor(rays))
            t = ans["t_hit"].numpy()
            ids = ans["primitive_ids"].numpy().astype(np.int64)
        except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
            raise RenderError(f"open3d all-hits query failed on {r} rays: {exc}") from exc
        ok = (t < tmax) & (ids < self.n_faces)
        return np.unique(ids[ok])

    def occluded_block(self, rays: np.ndarray, *, tfar: float = np.inf) -> np.ndarray:
        """Whether each ray of a trusted float32 ``(r, 6)`` block (see :meth:`cast_block`)
        hits the mesh before ``tfar`` (in units of its direction's length), ``(r,)`` bool.

        One batch; shadow and ambient-occlusion rays use it.
        """
        o3d = _open3d()
        try:
            hit = self._scene.test_occlusions(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)),
                                              tfar=float(tfar))
            return hit.numpy().astype(bool)
        except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
            raise RenderError(f"open3d occlusion test failed on {len(rays)} rays: {exc}") from exc


def cast_rays(V, F, origins, directions) -> tuple[np.ndarray, np.ndarray]:
    """First hit of each ray with the mesh ``(V, F)``, all rays in one batch.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    origins : (r, 3) float array
    directions : (r, 3) float array
        Not necessarily unit: ``t_hit`` is in units of each direction's length.

    Returns
    -------
    t_hit : (r,) float64 array
        ``inf`` for rays that miss.
    triangle_ids : (r,) int64 array
        ``-1`` for rays that miss.

    Notes
    -----
    Builds a :class:`RayCaster` and casts once; keep a ``RayCaster`` to cast
    several batches against the same mesh.  Hits are computed in float32
    (open3d), about 1e-7 of the mesh size.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> t, tri = cast_rays(V, [[0, 1, 2]], [[0.2, 0.2, 2], [5, 5, 2]], [[0, 0, -1]] * 2)
    >>> np.round(t, 5).tolist(), tri.tolist()
    ([2.0, inf], [0, -1])
    """
    return RayCaster(V, F).cast(origins, directions)


# ---------------------------------------------------------------------------
# Camera and depth map
# ---------------------------------------------------------------------------

def view_direction(view) -> np.ndarray:
    """The unit direction the camera looks along (from the eye toward the object).

    Kept for the relief and bas-relief callers; it is ``-camera.eye_direction(view)``:
    a view (a name such as ``"front"``, a string ``"x,y,z"`` or a 3-vector)
    names the side the viewer stands on, so a vector points from the object
    toward the eye (see :mod:`spectral_relief.camera`).

    Examples
    --------
    >>> view_direction("front").tolist(), view_direction("0,0,2").tolist()
    ([-0.0, -0.0, -1.0], [-0.0, -0.0, -1.0])
    """
    return -eye_direction(view)


def _frame(forward: np.ndarray, up) -> tuple[np.ndarray, np.ndarray]:
    """Right and up unit vectors completing ``forward`` (kept for the relief code;
    see :func:`spectral_relief.camera.basis_from_forward`)."""
    _, right, u = basis_from_forward(forward, up)
    return right, u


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
        return tuple(self.depth.shape)  # type: ignore[return-value]

    def height(self) -> np.ndarray:
        """Height toward the viewer, ``max(depth) - depth`` on the mask, 0 elsewhere."""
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
        The side the viewer stands on (see :func:`spectral_relief.camera.eye_direction`:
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
    ParameterError, MeshError, RenderError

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
