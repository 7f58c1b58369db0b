"""The ray-cast renderer: per-pixel shading, shadow rays, ambient occlusion, on the CPU.

Each image is cast through open3d's ``RaycastingScene`` (Embree) via
:class:`spectral_relief.raycast.RayCaster`: one primary ray per pixel centre,
then, for the pixels on an edge (silhouette, shadow border, any jump in
colour), a regular grid of ``supersample x supersample`` rays whose mean is
the pixel.  At each hit the normal is interpolated from the vertex normals
with the hit's barycentric coordinates (or the face normal), lit by the
preset's lights (Lambert, a small Blinn-Phong highlight), with a shadow ray
per light and, optionally, a fixed pattern of ambient-occlusion rays.  All
rays of a kind go to Embree in one batch (AO: one batch per pattern
direction); everything else is vectorised numpy, so an image is the same on
every run and in every process.
"""

from __future__ import annotations

import threading
import zlib
from dataclasses import dataclass

import numpy as np

from .._validate import check_mesh_arrays
from ..camera import Camera, fit_camera, image_size
from ..errors import ParameterError
from .lighting import ao_directions, light_rig, modulate, onb, pixel_rotation
from .lighting import SPEC_EXPONENT, SPEC_WEIGHT
from .shading import vertex_normals

__all__ = ["Renderer", "render_mesh", "shared_renderer", "silhouette_mask", "material",
           "DEFAULT_COLOR"]

#: The plain material colour: a light clay, so that shading reads.
DEFAULT_COLOR = (0.86, 0.84, 0.80)
#: A pixel is re-sampled when a neighbour's colour differs by more than this (0-1 units).
EDGE_CONTRAST = 0.04


@dataclass(frozen=True)
class _Scene:
    """A mesh ready for rendering: its ray caster and normals."""

    key: tuple
    V: np.ndarray
    F: np.ndarray
    caster: object
    face_normals: np.ndarray
    vertex_normals: np.ndarray
    radius: float


@dataclass(frozen=True)
class _Material:
    colors: np.ndarray | None = None      # (n, 3) per vertex, or (3,) plain
    scalars: np.ndarray | None = None     # (n,) per vertex, through cmap
    cmap: str = "viridis"
    vmin: float = 0.0
    vmax: float = 1.0


def _mesh_key(V: np.ndarray, F: np.ndarray) -> tuple:
    # Content, not identity: a caller may rebuild equal arrays.  F is sampled
    # (every 61st index): faces rarely change without the vertices changing.
    v = np.ascontiguousarray(V)
    f = np.ascontiguousarray(F.reshape(-1)[::61])
    return (V.shape, F.shape, zlib.crc32(memoryview(v).cast("B")),
            zlib.crc32(memoryview(f).cast("B")))


def _build_scene(V: np.ndarray, F: np.ndarray, key: tuple) -> _Scene:
    from ..raycast import RayCaster

    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    ln = np.linalg.norm(fn, axis=1, keepdims=True)
    fn = np.where(ln > 0, fn / np.where(ln > 0, ln, 1.0), (0.0, 0.0, 1.0))
    c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    radius = float(np.max(np.linalg.norm(V - c, axis=1))) or 1.0
    return _Scene(key, V, F, RayCaster(V, F), fn.astype(np.float32),
                  vertex_normals(V, F).astype(np.float32), radius)


class Renderer:
    """Ray-cast renderer of meshes to images; keeps the last mesh's scene for the next image.

    Caches, for the most recent mesh (recognised by content), open3d's
    Embree scene, the face and vertex normals: a sheet of views or
    eigenvectors of one mesh builds them once.

    Parameters
    ----------
    supersample : int
        Edge pixels are re-sampled with ``supersample**2`` rays (1: no anti-aliasing).
    ao_samples : int
        Default ambient-occlusion rays per pixel (0: off).
    normals : {"smooth", "face"}
        Default normals: interpolated vertex normals, or flat faces.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> Renderer().render_mesh(V, [[0, 1, 2]], size=(32, 24)).shape
    (24, 32, 3)
    """

    def __init__(self, *, supersample: int = 3, ao_samples: int = 0, normals: str = "smooth"):
        self.supersample = _check_int(supersample, "supersample", 1, 8)
        self.ao_samples = _check_int(ao_samples, "ao_samples", 0, 256)
        self.normals = _check_normals(normals)
        self._scene: _Scene | None = None
        self._lock = threading.Lock()
        self.stats = {"renders": 0, "scenes": 0}

    def close(self) -> None:
        """Drop the cached scene."""
        self._scene = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def scene(self, V, F) -> _Scene:
        """The cached scene of ``(V, F)`` (built when the mesh differs from the last one)."""
        key = _mesh_key(V, F)
        if self._scene is None or self._scene.key != key:
            self._scene = _build_scene(V, F, key)
            self.stats["scenes"] += 1
        return self._scene

    # ------------------------------------------------------------------ shading
    def _shade(self, sc: _Scene, camera: Camera, rows, cols, rig, mat: _Material, normals: str,
               ao: int, background: np.ndarray, pixel: np.ndarray):
        """Colours ``(p, 3)`` float32, coverage, first-light shadow flags and an edge signal
        (the colour's channel sum lit without AO, so AO's grain does not mark edges) of
        rays through pixel coordinates.  Works in float32, relative to the caster's centre."""
        O, D = camera.rays_at(rows, cols, shift=sc.caster.center, dtype=np.float32)
        rays = np.empty((O.shape[0], 6), dtype=np.float32)
        rays[:, :3] = O
        rays[:, 3:] = D
        t, ids, uv = sc.caster.cast_block(rays)
        hit = ids >= 0
        out = np.empty((len(t), 3), dtype=np.float32)
        out[:] = background
        shadow = np.zeros(len(t), dtype=bool)
        signal = np.zeros(len(t), dtype=np.float32)
        h = np.flatnonzero(hit)
        if h.size == 0:
            return out, hit, shadow, signal
        fid = ids[h]
        u, v = uv[h, 0], uv[h, 1]
        w = np.stack([1.0 - u - v, u, v], axis=1)
        tri = sc.F[fid]
        Dh = rays[h, 3:]
        if camera.projection == "orthographic":
            to_eye = np.broadcast_to(-Dh[0] / np.linalg.norm(Dh[0]), Dh.shape)
        else:
            to_eye = Dh * (-1.0 / np.sqrt(_dot(Dh, Dh)))[:, None]
        Ng = sc.face_normals[fid]
        flip = _dot(Ng, to_eye) < 0  # two-sided: turn faces toward the eye
        Ng[flip] *= -1.0
        if normals == "face":
            N = Ng
        else:
            N = np.einsum("ij,ijk->ik", w, sc.vertex_normals[tri])
            N[flip] *= -1.0
            N *= (1.0 / np.maximum(np.sqrt(_dot(N, N)), 1e-12))[:, None]
        base = self._base(sc, mat, tri, w)
        if rig.flat:
            out[h] = base
            signal[h] = base.sum(axis=1)
            return out, hit, shadow, signal
        P = rays[h, :3] + t[h, None] * Dh
        P += np.float32(2e-5 * sc.radius) * Ng  # shadow and AO rays start just off the surface
        head = np.clip(_dot(N, to_eye), 0.0, 1.0)
        direct = float(rig.head) * head
        spec = SPEC_WEIGHT * head ** SPEC_EXPONENT if len(rig.weights) == 0 else None
        for k, L in enumerate(rig.directions.astype(np.float32)):
            lam = N @ L
            lit = (lam > 0) & (Ng @ L > -0.2)
            if rig.shadows[k]:
                idx = np.flatnonzero(lit)
                srays = np.empty((idx.size, 6), dtype=np.float32)
                srays[:, :3] = P[idx]
                srays[:, 3:] = L
                lit[idx[sc.caster.occluded_block(srays)]] = False
                if k == 0:
                    shadow[h] = ~lit
            contrib = float(rig.weights[k]) * np.minimum(float(rig.gains[k]) * np.maximum(lam, 0.0), 1.0)
            direct = direct + np.where(lit, contrib, 0.0)
            if k == 0:
                hv = L + to_eye
                hv *= (1.0 / np.maximum(np.sqrt(_dot(hv, hv)), 1e-12))[:, None]
                spec = np.where(lit, SPEC_WEIGHT * np.maximum(_dot(N, hv), 0.0) ** SPEC_EXPONENT, 0.0)
        occl = self._ambient_occlusion(sc, P, Ng, pixel[h], camera.width, ao) if ao else 1.0
        intensity = float(rig.ambient) * occl + direct * (0.75 + 0.25 * occl)
        out[h] = modulate(base, intensity, spec, colormap=mat.scalars is not None)
        signal[h] = base.sum(axis=1) * np.minimum(float(rig.ambient) + direct, 1.0) + 3.0 * spec
        return out, hit, shadow, signal

    @staticmethod
    def _base(sc: _Scene, mat: _Material, tri: np.ndarray, w: np.ndarray) -> np.ndarray:
        from ..colormap import apply_cmap

        if mat.scalars is not None:
            s = np.einsum("ij,ij->i", w, mat.scalars[tri])
            return apply_cmap(s, cmap=mat.cmap, vmin=mat.vmin, vmax=mat.vmax)
        if mat.colors.ndim == 1:
            return np.broadcast_to(mat.colors, (len(tri), 3))
        return np.einsum("ij,ijk->ik", w, mat.colors[tri])

    @staticmethod
    def _ambient_occlusion(sc: _Scene, P, Ng, pixel, width: int, count: int) -> np.ndarray:
        """Share of a fixed cosine-weighted pattern of rays (length 0.2 x the mesh's
        radius) that escape; the pattern turns by a fixed angle per pixel.  One
        batch of rays per pattern direction, so the buffers stay small."""
        t1, t2 = onb(Ng)
        a = pixel_rotation(pixel, width)
        ca, sa = np.cos(a).astype(np.float32)[:, None], np.sin(a).astype(np.float32)[:, None]
        T1, T2 = ca * t1 + sa * t2, ca * t2 - sa * t1  # the tangent frame turned per pixel
        free = np.zeros(len(P), dtype=np.float32)
        rays = np.empty((len(P), 6), dtype=np.float32)
        rays[:, :3] = P
        D, tmp = rays[:, 3:], np.empty_like(T1)
        for x, y, z in ao_directions(count).astype(np.float32):
            np.multiply(T1, x, out=D)
            D += np.multiply(T2, y, out=tmp)
            D += np.multiply(Ng, z, out=tmp)
            free += ~sc.caster.occluded_block(rays, tfar=0.2 * sc.radius)
        return free / count

    # ------------------------------------------------------------------ images
    def render_image(self, V, F, camera: Camera, *, light="raking:25", material: _Material,
                     background=(1.0, 1.0, 1.0), normals: str | None = None,
                     ao_samples: int | None = None, supersample: int | None = None) -> np.ndarray:
        """Render ``(V, F)`` through ``camera`` to an ``(h, w, 3)`` uint8 image."""
        normals = self.normals if normals is None else _check_normals(normals)
        ao = self.ao_samples if ao_samples is None else _check_int(ao_samples, "ao_samples", 0, 256)
        ss = self.supersample if supersample is None else _check_int(supersample, "supersample", 1, 8)
        bg = np.asarray(background, dtype=np.float64).reshape(3)
        rig = light_rig(light, camera)
        sc = self.scene(V, F)
        H, W = camera.shape
        pix = np.arange(H * W)
        rows, cols = np.divmod(pix, W)
        rgb, hit, shadow, signal = self._shade(sc, camera, rows, cols, rig, material, normals, ao,
                                               bg, pix)
        if ss > 1:
            edge = _edges(signal.reshape(H, W), hit.reshape(H, W), shadow.reshape(H, W)).reshape(-1)
            e = np.flatnonzero(edge)
            if e.size:
                offs = (np.arange(ss) + 0.5) / ss - 0.5
                oy, ox = (a.reshape(-1) for a in np.meshgrid(offs, offs, indexing="ij"))
                er, ec = rows[e], cols[e]
                sr = (er[:, None] + oy[None, :]).reshape(-1)
                scol = (ec[:, None] + ox[None, :]).reshape(-1)
                sub_ao = -(-ao // (ss * ss)) if ao else 0  # the pixel's AO rays, shared out
                # each sub-sample turns the AO pattern its own way (index within the pixel)
                turn = np.repeat(e, ss * ss) * (ss * ss) + np.tile(np.arange(ss * ss), e.size)
                sub = self._shade(sc, camera, sr, scol, rig, material, normals, sub_ao, bg, turn)[0]
                rgb[e] = sub.reshape(e.size, ss * ss, 3).mean(axis=1)
        self.stats["renders"] += 1
        return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8).reshape(H, W, 3)

    def render_mesh(self, V, F, *, view="z", projection: str = "orthographic", size=(800, 600),
                    light="raking:25", color=None, vertex_colors=None, scalars=None,
                    cmap: str = "viridis", colorbar: bool = False, background=(1.0, 1.0, 1.0),
                    vmin: float | None = None, vmax: float | None = None,
                    colorbar_label: str | None = None, camera: Camera | None = None,
                    up=None, normals: str | None = None, ao_samples: int | None = None,
                    supersample: int | None = None) -> np.ndarray:
        """Render a mesh to an ``(h, w, 3)`` uint8 image; see :func:`render_mesh`."""
        from ..colormap import colorbar_panel

        V, F = check_mesh_arrays(V, F)
        if F.shape[0] == 0:
            raise ParameterError("cannot render a mesh without faces")
        w, h = image_size(size)
        mat = material(V.shape[0], color=color, vertex_colors=vertex_colors, scalars=scalars,
                       cmap=cmap, vmin=vmin, vmax=vmax)
        lo, hi = mat.vmin, mat.vmax
        bar_w = max(60, min(120, w // 7)) if colorbar and scalars is not None else 0
        if camera is None:
            camera = fit_camera(V, view=view, projection=projection, size=(w, h),
                                reserve_right=bar_w, up=up)
        with self._lock:
            img = self.render_image(V, F, camera, light=light, material=mat, background=background,
                                    normals=normals, ao_samples=ao_samples, supersample=supersample)
        if bar_w:
            img[:, w - bar_w:] = colorbar_panel(h, vmin=lo, vmax=hi, cmap=cmap, width=bar_w,
                                                background=background, label=colorbar_label)
        return img


def material(n: int, *, color=None, vertex_colors=None, scalars=None, cmap: str = "viridis",
             vmin: float | None = None, vmax: float | None = None) -> _Material:
    """Validate the colour options of :func:`render_mesh` for a mesh of ``n`` vertices.

    Returns a material whose ``vmin``/``vmax`` are the colour map's range
    (for ``scalars``); a plain colour is ``colors`` of shape (3,).
    """
    from ..colormap import _lut, scalar_range

    if sum(x is not None for x in (color, vertex_colors, scalars)) > 1:
        raise ParameterError("give at most one of color, vertex_colors and scalars")
    if scalars is not None:
        s = np.asarray(scalars, dtype=np.float64).reshape(-1)
        if s.shape[0] != n:
            raise ParameterError(f"scalars has {s.shape[0]} values but the mesh has {n} vertices")
        lo, hi = scalar_range(s)
        _lut(cmap)  # an unknown map fails before any ray is cast
        return _Material(scalars=s, cmap=cmap, vmin=lo if vmin is None else float(vmin),
                         vmax=hi if vmax is None else float(vmax))
    if vertex_colors is not None:
        base = np.asarray(vertex_colors, dtype=np.float64)
        if base.shape != (n, 3):
            raise ParameterError(f"vertex_colors must have shape ({n}, 3), got {base.shape}")
        if base.size and np.nanmax(base) > 1.0:  # 0-255 colours
            base = base / 255.0
        return _Material(colors=np.clip(base, 0.0, 1.0))
    rgb = np.asarray(DEFAULT_COLOR if color is None else color, dtype=np.float64).reshape(-1)
    if rgb.shape != (3,):
        raise ParameterError(f"color must be (r, g, b), got {color!r}")
    return _Material(colors=np.clip(rgb / 255.0 if rgb.max() > 1.0 else rgb, 0.0, 1.0))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _edges(signal: np.ndarray, hit: np.ndarray, shadow: np.ndarray) -> np.ndarray:
    """Pixels that differ from a 4-neighbour in coverage, shadow or ``signal`` (a colour's
    channel sum, by more than :data:`EDGE_CONTRAST`), ``(H, W)`` bool."""
    edge = np.zeros(hit.shape, dtype=bool)
    key = hit.view(np.uint8) + 2 * shadow.view(np.uint8)
    dy, dx = key[1:] != key[:-1], key[:, 1:] != key[:, :-1]
    g = signal
    dy |= np.abs(g[1:] - g[:-1]) > EDGE_CONTRAST
    dx |= np.abs(g[:, 1:] - g[:, :-1]) > EDGE_CONTRAST
    edge[1:] |= dy
    edge[:-1] |= dy
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    return edge


def _check_int(value, name: str, lo: int, hi: int) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an integer, got {value!r}") from None
    if not lo <= v <= hi or v != value:
        raise ParameterError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return v


def _check_normals(normals: str) -> str:
    if normals not in ("smooth", "face"):
        raise ParameterError(f"normals must be 'smooth' or 'face', got {normals!r}")
    return normals


_shared: Renderer | None = None
_shared_lock = threading.Lock()


def shared_renderer() -> Renderer:
    """The process-wide :class:`Renderer` that :func:`render_mesh` uses."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = Renderer()
        return _shared


def render_mesh(V, F, *, view="z", projection: str = "orthographic", size=(800, 600),
                light="raking:25", color=None, vertex_colors=None, scalars=None,
                cmap: str = "viridis", colorbar: bool = False, background=(1.0, 1.0, 1.0),
                renderer: Renderer | None = None, **kwargs) -> np.ndarray:
    """Render a mesh offscreen to an image, by ray casting on the CPU (no GPU, no display).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    view : str or (3,) float
        The side the eye is on (see :func:`spectral_relief.camera.eye_direction`):
        ``"z"``/``"front"`` (eye on +z looking toward -z), ``"-z"``, ``"x"``,
        ``"-x"``, ``"y"``, ``"-y"``, ``"iso"``, or a vector from the object
        toward the eye.  The camera frames the mesh's extent.
    projection : {"orthographic", "perspective"}
    size : (width, height) int
    light : str
        ``"raking[:ELEVATION[:AZIMUTH]]"`` (grazing light), ``"studio"``,
        ``"headlight"`` or ``"flat"``; see :func:`parse_light`.  Raking and
        studio lights cast shadows (shadow rays).
    color : (3,) float, optional
        Plain material colour (default a light clay).
    vertex_colors : (n, 3) float array, optional
        A colour per vertex, in [0, 1] (or 0-255), interpolated across faces.
    scalars : (n,) float array, optional
        A value per vertex, interpolated and coloured through ``cmap``
        (``vmin``/``vmax`` keywords fix the range); light changes the
        colour's value within limits, never its hue.
    cmap : str
        ``"viridis"``, ``"coolwarm"`` or ``"gray"``.
    colorbar : bool
        Draw a colour bar with the range on the right (with ``scalars``).
    background : (3,) float
    renderer : Renderer, optional
        Default: the process-wide shared one.
    **kwargs
        ``up`` (image up vector), ``vmin``/``vmax``, ``colorbar_label``,
        ``camera`` (a :class:`~spectral_relief.camera.Camera` to use as is),
        ``normals`` (``"smooth"`` or ``"face"``), ``ao_samples`` (ambient
        occlusion rays per pixel, default 0), ``supersample`` (edge pixels
        get ``supersample**2`` rays, default 3).

    Returns
    -------
    (h, w, 3) uint8 array

    Raises
    ------
    ParameterError
        For bad options.
    RenderError
        When open3d's ray casting fails.
    """
    r = renderer if renderer is not None else shared_renderer()
    return r.render_mesh(V, F, view=view, projection=projection, size=size, light=light,
                         color=color, vertex_colors=vertex_colors, scalars=scalars, cmap=cmap,
                         colorbar=colorbar, background=background, **kwargs)


def silhouette_mask(V, F, camera: Camera) -> np.ndarray:
    """Pixels whose centre ray hits the mesh, ``(height, width)`` bool, ray-cast with open3d."""
    from ..raycast import RayCaster

    O, D = camera.rays()
    t, _ = RayCaster(V, F).cast(O, D)
    return np.isfinite(t).reshape(camera.height, camera.width)
