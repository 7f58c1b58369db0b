"""Offscreen rendering of meshes to images: views, lights, colour maps, sheets.

open3d's Filament renderer rasterises, headless, on Mesa's software Vulkan
driver.  It runs in a worker subprocess (:mod:`spectral_relief._render_worker`)
that is started once and reused, so that a crash or a hang of the native
renderer costs a restart, never the caller; every answer has a timeout.

Lighting is computed here, per vertex, and baked into the vertex colours that
the worker draws unlit: a raking light with cast shadows (ray-cast through
:class:`spectral_relief.raycast.RayCaster`), a studio set-up, a headlight, or
none.  Why baked rather than Filament's lights: the raking light's cast
shadows are exact (a ray per vertex toward the light), colours come out as
given (an unlit colour 0.5 is pixel 128), and the result does not depend on
Filament's shadow-map settings.  See the worker's docstring for what was
measured about Filament on Mesa's lavapipe.

The camera model is shared with :func:`silhouette_mask`, which ray-casts the
same pixels, so tests can check that the object is where the camera puts it.

Public API: :func:`render_mesh`, :class:`Renderer`, :func:`save_png`,
:func:`render_sheet`, :func:`eigenvector_sheet`, :func:`fit_camera`,
:func:`silhouette_mask`, :func:`distance_to_mesh`.
"""

from .camera import _VIEWS, Camera, _parse_view, _size, fit_camera, silhouette_mask  # noqa: F401
from .images import eigenvector_sheet, render_sheet, save_png
from .renderer import DEFAULT_COLOR, Renderer, render_mesh, shared_renderer
from .shading import (_Light, distance_to_mesh, mean_curvature, parse_light,  # noqa: F401
                      vertex_normals, vertex_shading)

__all__ = ["Camera", "Renderer", "render_mesh", "save_png", "render_sheet", "eigenvector_sheet",
           "fit_camera", "silhouette_mask", "vertex_normals", "vertex_shading", "parse_light",
           "distance_to_mesh", "mean_curvature", "shared_renderer", "DEFAULT_COLOR"]
