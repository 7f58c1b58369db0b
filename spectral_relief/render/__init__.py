"""Offscreen rendering of meshes to images: lights, colour maps, sheets.

Images are ray cast on the CPU through open3d's ``RaycastingScene`` (Embree),
with per-pixel normals, shadow rays, optional ambient occlusion and
anti-aliasing by supersampling edge pixels (:mod:`.raytrace`): no GPU stack,
no display, the same pixels on every run.  Cameras and the named views come
from :mod:`spectral_relief.geometry.camera`.  open3d's Filament rasteriser survives as
:class:`FilamentRenderer` (:mod:`.filament`) for comparison; the interactive
``view`` command uses open3d's own window.

Public API: :func:`render_mesh`, :class:`Renderer`, :func:`save_png`,
:func:`render_sheet`, :func:`eigenvector_sheet`, :func:`fit_camera`,
:func:`silhouette_mask`, :func:`distance_to_mesh`.
"""

from ..geometry.camera import Camera, fit_camera
from .filament import FilamentRenderer
from .images import eigenvector_sheet, render_sheet, save_png
from .prepared import DEFAULT_COLOR
from .raytrace import Renderer, render_mesh, shared_renderer
from .sampling import silhouette_mask
from .shading import (  # noqa: F401
    _Light,
    distance_to_mesh,
    mean_curvature,
    parse_light,
    vertex_normals,
    vertex_shading,
)

__all__ = ["Camera", "Renderer", "FilamentRenderer", "render_mesh", "save_png", "render_sheet",
           "eigenvector_sheet", "fit_camera", "silhouette_mask", "vertex_normals",
           "vertex_shading", "parse_light", "distance_to_mesh", "mean_curvature",
           "shared_renderer", "DEFAULT_COLOR"]
