"""Ray casting against a triangle mesh: the project's one open3d adapter for it.

:class:`RayCaster` keeps open3d's ``RaycastingScene`` for one mesh and answers
every query the package makes of it: first hits of many rays in one batch
(``(t_hit, triangle_ids)`` with ``inf`` / ``-1`` for misses: per-vertex
visibility, DESIGN.md section 4.3, depth maps and the renderer), all hits,
occlusion tests, closest points and distances.  :func:`cast_rays` is one
batch against a mesh.  Depth images are in :mod:`spectral_relief.geometry.depthmap`.

open3d is imported lazily, inside the functions, so importing this module is
cheap; its failures are re-raised as :class:`~spectral_relief.errors.RenderError`.
open3d works in float32: the mesh and the ray origins are shifted to the
mesh's bounding-box centre before the conversion, so precision does not depend
on where the model sits in space.
"""

from __future__ import annotations

import numpy as np

from ..errors import DependencyError, MeshError, ParameterError, RenderError
from ..mesh import check_mesh_arrays

__all__ = ["RayCaster", "cast_rays", "open3d_module"]


def open3d_module():
    """Return open3d, imported on first use.

    Returns
    -------
    module
        The ``open3d`` module.

    Raises
    ------
    DependencyError
        When open3d is not installed.
    """
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - open3d is a dependency
        raise DependencyError(
            "ray casting needs open3d (pip install open3d-cpu, or open3d)") from exc
    return o3d


def _native(what: str, call, *args, **kwargs):
    """Run an open3d call; its failures become RenderError naming ``what``."""
    try:
        return call(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
        raise RenderError(f"open3d {what}: {exc}") from exc


class RayCaster:
    """A mesh's ray-casting acceleration structure, built once, queried many times.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        Triangle mesh; at least one triangle.

    Raises
    ------
    MeshError
        For invalid arrays, no triangle, or 2**32 - 1 vertices or more.
    RenderError
        When open3d cannot build the scene.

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
        o3d = open3d_module()
        lo, hi = V.min(axis=0), V.max(axis=0)
        self._center = 0.5 * (lo + hi)
        self.n_faces = int(F.shape[0])

        def build():
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(V - self._center, dtype=np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(F, dtype=np.uint32)))
            return scene

        self._scene = _native("could not build the ray-casting scene", build)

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
        o3d = open3d_module()
        ans = _native(f"ray casting failed on {r} rays", self._scene.cast_rays,
                      o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(np.float64)
        ids = ans["primitive_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t) | (ids >= self.n_faces) | (ids < 0)
        t[miss] = np.inf
        ids[miss] = -1
        return t, ids

    def _ray_block(self, origins, directions) -> np.ndarray:
        """Check :meth:`cast`'s arguments into an ``(r, 6)`` float32 block.

        Origins relative to :attr:`center` (ParameterError as documented there).
        """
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

        Parameters
        ----------
        rays : (r, 6) float32 array
            Per ray, origin (relative to :attr:`center`) then direction.

        Returns
        -------
        t_hit : (r,) float32 array
            ``inf`` where the ray misses.
        triangle_ids : (r,) int64 array
            ``-1`` where the ray misses.
        uv : (r, 2) float32 array
            The hit is ``(1 - u - v) V[f0] + u V[f1] + v V[f2]`` of its triangle ``f``.

        Raises
        ------
        RenderError
            When open3d fails.
        """
        o3d = open3d_module()
        ans = _native(f"ray casting failed on {len(rays)} rays", self._scene.cast_rays,
                      o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)))
        t = ans["t_hit"].numpy()
        ids = ans["primitive_ids"].numpy().astype(np.int64)
        uv = ans["primitive_uvs"].numpy()
        miss = ~np.isfinite(t) | (ids >= self.n_faces) | (ids < 0)
        t[miss] = np.inf
        ids[miss] = -1
        return t, ids, uv

    def crossed_faces(self, origins, directions, *, tmax: float = np.inf) -> np.ndarray:
        """Find every triangle that some ray crosses before ``tmax``.

        ``tmax`` is in units of each direction's length; the result holds sorted
        unique indices into ``F``.  ``origins`` and ``directions`` as in
        :meth:`cast` (a (3,) row broadcasts; the same checks); one batch through
        Embree's all-hits query (``list_intersections``).

        Parameters
        ----------
        origins, directions : (r, 3) float arrays
            As for :meth:`cast`.
        tmax : float
            Hits at or beyond this ray parameter are ignored.

        Returns
        -------
        (k,) int64 array
            Sorted unique face indices.

        Raises
        ------
        ParameterError
            As :meth:`cast`.
        RenderError
            When open3d fails.
        """
        rays = self._ray_block(origins, directions)
        r = rays.shape[0]
        if r == 0:
            return np.zeros(0, np.int64)
        o3d = open3d_module()
        ans = _native(f"all-hits query failed on {r} rays", self._scene.list_intersections,
                      o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        ids = ans["primitive_ids"].numpy().astype(np.int64)
        ok = (t < tmax) & (ids < self.n_faces)
        return np.unique(ids[ok])

    def occluded_block(self, rays: np.ndarray, *, tfar: float = np.inf) -> np.ndarray:
        """Test whether each ray of a trusted float32 ``(r, 6)`` block hits the mesh.

        One batch; shadow and ambient-occlusion rays use it.

        Parameters
        ----------
        rays : (r, 6) float32 array
            As for :meth:`cast_block`.
        tfar : float
            Only hits before this ray parameter (units of each direction's
            length) count.

        Returns
        -------
        (r,) bool array
            True where the ray hits the mesh before ``tfar``.

        Raises
        ------
        RenderError
            When open3d fails.
        """
        o3d = open3d_module()
        hit = _native(f"occlusion test failed on {len(rays)} rays",
                      self._scene.test_occlusions,
                      o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)), tfar=float(tfar))
        return hit.numpy().astype(bool)

    def _points(self, points) -> np.ndarray:
        Q = np.asarray(points, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != 3:
            raise ParameterError(f"points must have shape (r, 3), got {Q.shape}")
        return np.ascontiguousarray(Q - self._center, dtype=np.float32)

    def closest_points(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Find the closest point of the mesh to each query point, all in one batch.

        Parameters
        ----------
        points : (r, 3) float array

        Returns
        -------
        triangle_ids : (r,) int64 array
            Index into ``F`` of the triangle that holds the closest point.
        closest : (r, 3) float64 array
            The closest points (open3d computes them in float32, to about 1e-7
            of the mesh size).

        Raises
        ------
        ParameterError
            When ``points`` is not ``(r, 3)``.
        RenderError
            When open3d fails.
        """
        o3d = open3d_module()
        ans = _native("closest-point query failed", self._scene.compute_closest_points,
                      o3d.core.Tensor(self._points(points)))
        tri = ans["primitive_ids"].numpy().astype(np.int64)
        return tri, ans["points"].numpy().astype(np.float64) + self._center

    def distance(self, points) -> np.ndarray:
        """Unsigned distance from each query point to the mesh.

        Parameters
        ----------
        points : (r, 3) float array

        Returns
        -------
        (r,) float64 array
            Distances, computed in float32 by open3d.

        Raises
        ------
        ParameterError
            When ``points`` is not ``(r, 3)``.
        RenderError
            When open3d fails.
        """
        o3d = open3d_module()
        d = _native("distance query failed", self._scene.compute_distance,
                    o3d.core.Tensor(self._points(points)))
        return d.numpy().astype(np.float64)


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

    Raises
    ------
    MeshError
        As :class:`RayCaster`.
    ParameterError
        As :meth:`RayCaster.cast`.
    RenderError
        When open3d fails.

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
