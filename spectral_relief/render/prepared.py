"""What the ray-cast renderer keeps of a mesh between images, and its materials.

A :class:`PreparedMesh` is built once per mesh (its ray caster, face table
and bounds) and reused while the same arrays are rendered again; a
:class:`Material` says how the surface is coloured.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np

from ..errors import ParameterError
from ..geometry.camera import Camera, fit_camera
from ..meshops.normals import face_normals
from .shading import vertex_normals

if TYPE_CHECKING:
    from typing_extensions import Buffer

    from ..geometry.raycast import RayCaster

__all__ = ["PreparedMesh", "Material", "material", "mesh_key", "validated_dtypes",
           "prepare_mesh", "DEFAULT_COLOR"]


#: The plain material colour: a light clay, so that shading reads.
DEFAULT_COLOR = (0.86, 0.84, 0.80)



@dataclass(frozen=True)
class PreparedMesh:
    """A mesh ready for rendering: its ray caster and normals.

    Built by :func:`prepare_mesh` and cached by a
    :class:`~spectral_relief.render.Renderer` while the same mesh is rendered
    again; it also caches the cameras fitted to it (at most 16).

    Attributes
    ----------
    key : tuple
        :func:`mesh_key` of ``(V, F)``.
    V : (n, 3) float64 array
    F : (m, 3) int64 array
    caster : RayCaster
        The :class:`~spectral_relief.geometry.raycast.RayCaster` of the mesh.
    faces : (m, 12) float32 array
        Per face: its unit normal, then the corner normals ``n0``,
        ``n1 - n0``, ``n2 - n0`` (the interpolated normal at barycentric
        ``(u, v)`` is ``n0 + u (n1 - n0) + v (n2 - n0)``).
    radius : float
        Largest distance of a vertex from the bounding box's centre (1 for a
        single point).
    lo, hi : (3,) float64 arrays
        Corners of the bounding box.
    cameras : dict
        Fitted cameras by their keyword arguments (:meth:`fit_camera`).
    """

    key: tuple
    V: np.ndarray
    F: np.ndarray
    caster: RayCaster
    faces: np.ndarray  # (m, 12) float32: face normal, n0, n1 - n0, n2 - n0 (one row a face)
    radius: float
    lo: np.ndarray  # bounding box
    hi: np.ndarray
    cameras: dict = field(default_factory=dict, compare=False)  # fitted, by their arguments

    def fit_camera(self, **kw) -> Camera:
        """Fit a camera to the mesh, kept for the next image with the same keywords.

        Framing a 2M-vertex mesh costs a pass over its vertices, so the
        result is cached in :attr:`cameras` (cleared when it holds 16).

        Parameters
        ----------
        **kw
            Keywords of :func:`~spectral_relief.geometry.camera.fit_camera`.

        Returns
        -------
        Camera
        """
        key = repr(sorted((k, np.asarray(v).tolist() if isinstance(v, (list, tuple, np.ndarray))
                           else v) for k, v in kw.items()))
        cam = self.cameras.get(key)
        if cam is None:
            if len(self.cameras) >= 16:
                self.cameras.clear()
            cam = self.cameras[key] = fit_camera(self.V, **kw)
        return cam



@dataclass(frozen=True)
class Material:
    """How a rendered surface is coloured; built by :func:`material`.

    Attributes
    ----------
    colors : (n, 3) or (3,) float array in [0, 1], optional
        Colour per vertex, or one plain colour.
    scalars : (n,) float array, optional
        Value per vertex, coloured through ``cmap``.
    cmap : str, default "viridis"
        Colour map of ``scalars`` (:data:`~spectral_relief.render.colormap.CMAPS`).
    vmin, vmax : float, default 0.0 and 1.0
        The range of ``scalars`` mapped onto the ends of the map.
    """

    colors: np.ndarray | None = None      # (n, 3) per vertex, or (3,) plain
    scalars: np.ndarray | None = None     # (n,) per vertex, through cmap
    cmap: str = "viridis"
    vmin: float = 0.0
    vmax: float = 1.0



def mesh_key(V: np.ndarray, F: np.ndarray) -> tuple:
    """Compute a key of the mesh's content, to tell whether a cached mesh is the same.

    Parameters
    ----------
    V : (n, 3) array
    F : (m, 3) array

    Returns
    -------
    tuple
        The two shapes and CRC-32 checksums of all of ``V`` and of every
        61st index of ``F``.
    """
    # Content, not identity: a caller may rebuild equal arrays.  F is sampled
    # (every 61st index): faces rarely change without the vertices changing.
    v = np.ascontiguousarray(V)
    f = np.ascontiguousarray(F.reshape(-1)[::61])
    # numpy's stubs do not declare the buffer protocol of ndarray (a Buffer at run time).
    return (V.shape, F.shape, zlib.crc32(memoryview(cast("Buffer", v)).cast("B")),
            zlib.crc32(memoryview(cast("Buffer", f)).cast("B")))



def validated_dtypes(V, F) -> bool:
    """Tell whether ``V`` and ``F`` already have the dtypes and layout that validation returns.

    Parameters
    ----------
    V, F : object
        Anything; only numpy arrays can pass.

    Returns
    -------
    bool
        True for a C-contiguous 2-D float64 ``V`` and int64 ``F``.
    """
    return (isinstance(V, np.ndarray) and isinstance(F, np.ndarray) and V.dtype == np.float64
            and F.dtype == np.int64 and V.ndim == 2 and F.ndim == 2
            and V.flags.c_contiguous and F.flags.c_contiguous)



def prepare_mesh(V: np.ndarray, F: np.ndarray, key: tuple) -> PreparedMesh:
    """Build the ray caster, face table and bounds of a validated mesh.

    Parameters
    ----------
    V : (n, 3) float64 array
        Validated vertices (:func:`~spectral_relief.mesh.check_mesh_arrays`).
    F : (m, 3) int64 array
        Validated faces.
    key : tuple
        Its :func:`mesh_key`, stored in the result.

    Returns
    -------
    PreparedMesh

    Raises
    ------
    RenderError
        When open3d cannot build the ray-casting scene.
    """
    from ..geometry.raycast import RayCaster

    fn = face_normals(V, F, fallback=(0.0, 0.0, 1.0))
    c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    radius = float(np.max(np.linalg.norm(V - c, axis=1))) or 1.0
    faces = np.empty((F.shape[0], 12), dtype=np.float32)
    faces[:, :3] = fn
    corners = vertex_normals(V, F).astype(np.float32)[F]
    # the normal at barycentric (u, v) is n0 + u (n1 - n0) + v (n2 - n0)
    faces[:, 3:6] = corners[:, 0]
    faces[:, 6:9] = corners[:, 1] - corners[:, 0]
    faces[:, 9:12] = corners[:, 2] - corners[:, 0]
    return PreparedMesh(key, V, F, RayCaster(V, F), faces, radius, V.min(axis=0), V.max(axis=0))



def material(n: int, *, color=None, vertex_colors=None, scalars=None, cmap: str = "viridis",
             vmin: float | None = None, vmax: float | None = None) -> Material:
    """Validate the colour options of :func:`render_mesh` for a mesh of ``n`` vertices.

    Parameters
    ----------
    n : int
        Number of vertices.
    color : (3,) floats, optional
        One plain colour, in [0, 1] or 0-255; default :data:`DEFAULT_COLOR`.
    vertex_colors : (n, 3) float array, optional
        Colour per vertex, in [0, 1] or 0-255 (when any value exceeds 1).
    scalars : (n,) float array, optional
        Value per vertex, coloured through ``cmap``.
    cmap : str, default "viridis"
        Colour map of ``scalars``.
    vmin, vmax : float, optional
        The range of ``scalars`` mapped onto the map (default: their range,
        :func:`~spectral_relief.render.colormap.scalar_range`).

    Returns
    -------
    Material
        Its ``vmin``/``vmax`` are the colour map's range (for ``scalars``);
        a plain colour is ``colors`` of shape (3,); colours are clipped to
        [0, 1].

    Raises
    ------
    ParameterError
        More than one of ``color``, ``vertex_colors`` and ``scalars``, a
        wrong shape or an unknown colour map.
    """
    from .colormap import _lut, scalar_range

    if sum(x is not None for x in (color, vertex_colors, scalars)) > 1:
        raise ParameterError("give at most one of color, vertex_colors and scalars")
    if scalars is not None:
        s = np.asarray(scalars, dtype=np.float64).reshape(-1)
        if s.shape[0] != n:
            raise ParameterError(f"scalars has {s.shape[0]} values but the mesh has {n} vertices")
        lo, hi = scalar_range(s)
        _lut(cmap)  # an unknown map fails before any ray is cast
        return Material(scalars=s, cmap=cmap, vmin=lo if vmin is None else float(vmin),
                         vmax=hi if vmax is None else float(vmax))
    if vertex_colors is not None:
        base = np.asarray(vertex_colors, dtype=np.float64)
        if base.shape != (n, 3):
            raise ParameterError(f"vertex_colors must have shape ({n}, 3), got {base.shape}")
        if base.size and np.nanmax(base) > 1.0:  # 0-255 colours
            base = base / 255.0
        return Material(colors=np.clip(base, 0.0, 1.0))
    rgb = np.asarray(DEFAULT_COLOR if color is None else color, dtype=np.float64).reshape(-1)
    if rgb.shape != (3,):
        raise ParameterError(f"color must be (r, g, b), got {color!r}")
    return Material(colors=np.clip(rgb / 255.0 if rgb.max() > 1.0 else rgb, 0.0, 1.0))
