"""Light presets, vertex normals and per-vertex fields for colouring.

The Filament path's per-vertex lighting lives here too, beside the fields
used as colours (mean curvature, distance to a reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..geometry.camera import Camera
from ..mesh import check_mesh_arrays
from ..meshops.normals import vertex_normals as _kernel_vertex_normals

__all__ = ["vertex_normals", "parse_light", "vertex_shading", "mean_curvature", "distance_to_mesh"]

# --------------------------------------------------------------------------- shading

def vertex_normals(V, F) -> np.ndarray:
    """Compute area-weighted unit vertex normals for shading.

    The kernel's normals (:func:`spectral_relief.meshops.normals.vertex_normals`),
    with +z where a vertex has no normal, so that every shaded point has a
    unit normal.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (n, 3) float64 array
    """
    return _kernel_vertex_normals(V, F, fallback=(0.0, 0.0, 1.0))


@dataclass(frozen=True)
class _Light:
    kind: str
    elevation: float = 25.0
    azimuth: float = 135.0


def parse_light(light) -> _Light:
    """Parse a lighting preset.

    ``"raking[:ELEVATION[:AZIMUTH]]"``: one grazing light ``ELEVATION`` degrees
    above the image plane (default 25), coming from ``AZIMUTH`` degrees
    counter-clockwise from the image's right (default 135: the upper left),
    with cast shadows; this is how reliefs are read.  ``"studio"``: key, fill
    and headlight, no shadows.  ``"headlight"``: a light at the eye.
    ``"flat"`` (or ``"none"``): no shading, colours as given.

    Parameters
    ----------
    light : str or _Light
        A preset as above (case and surrounding space do not matter); a
        parsed light is returned as it is.

    Returns
    -------
    _Light
        ``kind``, and for ``"raking"`` its ``elevation`` and ``azimuth`` in
        degrees.

    Raises
    ------
    ParameterError
        An unknown preset, angles on a preset that takes none, angles that
        are not numbers, more than two, or an elevation outside (0, 90).
    """
    if isinstance(light, _Light):
        return light
    text = str(light).strip().lower()
    parts = text.split(":")
    kind = parts[0]
    if kind == "none":
        kind = "flat"
    if kind not in ("raking", "studio", "headlight", "flat"):
        raise ParameterError(f"unknown light {light!r}; use raking[:ANGLE[:AZIMUTH]], studio, "
                             "headlight or flat")
    if kind != "raking":
        if len(parts) > 1:
            raise ParameterError(f"light {kind!r} takes no angle (got {light!r})")
        return _Light(kind)
    try:
        vals = [float(p) for p in parts[1:]]
    except ValueError:
        raise ParameterError(f"raking light angles must be numbers, got {light!r}") from None
    if len(vals) > 2:
        raise ParameterError(f"use raking:ELEVATION[:AZIMUTH], got {light!r}")
    el = vals[0] if vals else 25.0
    az = vals[1] if len(vals) > 1 else 135.0
    if not 0.0 < el < 90.0:
        raise ParameterError(f"raking light elevation must be between 0 and 90 degrees, got {el}")
    return _Light("raking", el, az)


def _light_dir(camera: Camera, elevation: float, azimuth: float) -> np.ndarray:
    """Point toward a light ``elevation`` degrees above the image plane (a unit vector).

    The light comes from ``azimuth`` degrees counter-clockwise from the
    image's right.
    """
    f, r, u = camera.axes()
    el, az = math.radians(elevation), math.radians(azimuth)
    return math.cos(el) * (math.cos(az) * r + math.sin(az) * u) - math.sin(el) * f


def vertex_shading(V, F, camera: Camera, light="raking:25", *, normals=None) -> np.ndarray:
    """Compute the brightness of each vertex under ``light`` seen by ``camera``.

    The Filament path's lighting (baked into vertex colours, so shadow edges
    follow the mesh resolution); the default renderer shades per pixel
    (:mod:`spectral_relief.render.raytrace`).

    Normals are turned toward the eye (two-sided lighting, so that meshes with
    inconsistent face orientation still read).  The raking light casts
    shadows: a vertex is dark where a ray toward the light hits the mesh.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    camera : Camera
        The viewer (its axes place the lights, its eye the headlight).
    light : str or _Light, default "raking:25"
        A preset of :func:`parse_light`.
    normals : (n, 3) float array, optional
        Unit vertex normals; default :func:`vertex_normals`.

    Returns
    -------
    (n,) float64 array in [0, 1]
        All ones for ``"flat"``.

    Raises
    ------
    ParameterError
        An invalid ``light``.
    RenderError
        When the shadow rays cannot be cast (open3d).
    """
    spec = parse_light(light)
    V = np.asarray(V, dtype=np.float64)
    if spec.kind == "flat":
        return np.ones(V.shape[0])
    N = vertex_normals(V, F) if normals is None else np.asarray(normals, dtype=np.float64)
    f, r, u = camera.axes()
    if camera.projection == "orthographic":
        to_eye = np.broadcast_to(-f, V.shape)
    else:
        to_eye = np.asarray(camera.eye) - V
        to_eye = to_eye / np.maximum(np.linalg.norm(to_eye, axis=1, keepdims=True), 1e-300)
    facing = np.einsum("ij,ij->i", N, to_eye)
    N = np.where(facing[:, None] < 0, -N, N)
    head = np.clip(np.abs(facing), 0.0, 1.0)
    if spec.kind == "headlight":
        return 0.25 + 0.75 * head
    if spec.kind == "studio":
        key = np.clip(N @ _light_dir(camera, 45.0, 135.0), 0.0, 1.0)
        fill = np.clip(N @ _light_dir(camera, 15.0, 330.0), 0.0, 1.0)
        return np.clip(0.15 + 0.15 * head + 0.55 * key + 0.2 * fill, 0.0, 1.0)
    L = _light_dir(camera, spec.elevation, spec.azimuth)
    lam = np.clip(N @ L, 0.0, 1.0)
    lit = lam > 0
    if lit.any() and np.asarray(F).shape[0]:
        from ..geometry.raycast import RayCaster

        diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) or 1.0
        eps = 1e-4 * diag
        O = V[lit] + eps * (N[lit] + L)
        t, _ = RayCaster(V, F).cast(O, L)
        shadow = np.zeros(V.shape[0], dtype=bool)
        shadow[np.flatnonzero(lit)] = np.isfinite(t)
        lam = np.where(shadow, 0.0, lam)
    # A surface facing the viewer gets 0.8 of the key light whatever the
    # elevation; slopes toward the light brighten, slopes away darken.
    gain = 0.8 / max(math.sin(math.radians(spec.elevation)), 0.15)
    return np.clip(0.12 + 0.13 * head + 0.75 * np.clip(gain * lam, 0.0, 1.0), 0.0, 1.0)


def mean_curvature(V, F) -> np.ndarray:
    """Compute the signed mean curvature per vertex from the cotangent Laplacian.

    ``H = (M^-1 L V) . n / 2`` (L positive semi-definite, n the outward vertex
    normal), so a sphere of radius r has ``H = 1/r``; used to colour a mesh by
    curvature.  Boundary vertices carry the boundary's geodesic curvature term
    and read high.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (n,) float64 array
        In inverse model units.

    Raises
    ------
    MeshError
        Invalid mesh arrays.
    """
    from ..operators.laplacian import cotangent_laplacian, mass_matrix

    V, F = check_mesh_arrays(V, F)
    L = cotangent_laplacian(V, F)
    m = np.asarray(mass_matrix(V, F).diagonal()).reshape(-1)
    Hn = (L @ V) / np.maximum(m, 1e-300)[:, None]
    return 0.5 * np.einsum("ij,ij->i", Hn, vertex_normals(V, F))


def distance_to_mesh(V, V_ref, F_ref) -> np.ndarray:
    """Compute the distance from each point of ``V`` to the surface ``(V_ref, F_ref)``.

    Used to colour a mesh by its error against a reference.

    Parameters
    ----------
    V : (n, 3) float array
        The points (e.g. the vertices of a processed mesh).
    V_ref : (p, 3) float array
        Vertices of the reference surface.
    F_ref : (q, 3) int array
        Its triangles.

    Returns
    -------
    (n,) float array
        Unsigned distances, in model units.

    Raises
    ------
    MeshError
        Invalid reference arrays.
    RenderError
        When open3d cannot build the ray-casting scene.
    """
    from ..geometry.raycast import RayCaster

    V = np.asarray(V, dtype=np.float64)
    return RayCaster(*check_mesh_arrays(V_ref, F_ref)).distance(V)
