"""The ray-cast renderer: per-pixel shading, shadow rays, ambient occlusion, on the CPU.

Each image is cast through open3d's ``RaycastingScene`` (Embree) via
:class:`spectral_relief.geometry.raycast.RayCaster`: one primary ray per pixel
centre (only where the mesh's bounding box projects; the rest is background; in
tiles of :data:`~.sampling.TILE` x :data:`~.sampling.TILE` pixels:
:mod:`.sampling`), then, for the pixels on an edge (silhouette, shadow border, a
jump in colour that a smooth gradient does not explain), a regular grid of
``supersample x supersample`` rays whose mean is the pixel. Each batch of rays is
shaded by :func:`.hits.shade`: the normal interpolated from the vertex normals with
the hit's barycentric coordinates (or the face normal), lit by the preset's lights
(Lambert, a small Blinn-Phong highlight), with a shadow ray per light from the hits
that face it and, optionally, a fixed pattern of ambient-occlusion rays from every
hit, with Embree's cheaper occlusion test. All rays of a kind go to Embree in one
batch (AO: batches of at most 4M rays); everything else is vectorised float32 numpy,
so an image is the same on every run and in every process.
"""

from __future__ import annotations

import threading
from typing import cast

import numpy as np

from ..errors import ParameterError
from ..geometry.camera import Camera, image_size
from ..mesh import check_mesh_arrays
from .hits import shade
from .lighting import light_rig
from .prepared import Material, PreparedMesh, material, mesh_key, prepare_mesh, validated_dtypes
from .sampling import TILE, edge_pixels, footprint, put_planar, tile_order

__all__ = ["Renderer", "render_mesh", "shared_renderer"]



class Renderer:
    """Ray-cast renderer of meshes to images; keeps the last mesh's scene for the next image.

    Caches, for the most recent mesh (recognised by content), open3d's
    Embree scene, the face and vertex normals and the cameras fitted to it:
    a sheet of views or eigenvectors of one mesh builds them once.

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
        self._scene: PreparedMesh | None = None
        self._lock = threading.Lock()
        self.stats = {"renders": 0, "scenes": 0}

    def close(self) -> None:
        """Drop the cached scene."""
        self._scene = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def scene(self, V, F) -> PreparedMesh:
        """Return the cached scene of ``(V, F)``, built when the mesh differs from the last one.

        Arrays already in the validated dtypes are recognised by their key before
        any validation: the cached scene holds the validated copy of equal content,
        so a warm render of a large mesh does not check it again.

        Parameters
        ----------
        V : (n, 3) float array
        F : (m, 3) int array

        Returns
        -------
        PreparedMesh

        Raises
        ------
        MeshError
            Invalid mesh arrays.
        ParameterError
            A mesh without faces.
        RenderError
            When open3d cannot build the ray-casting scene.
        """
        sc = self._scene
        if sc is not None and validated_dtypes(V, F) and sc.key == mesh_key(V, F):
            return sc
        V, F = check_mesh_arrays(V, F)
        if F.shape[0] == 0:
            raise ParameterError("cannot render a mesh without faces")
        key = mesh_key(V, F)
        if sc is None or sc.key != key:
            self._scene = prepare_mesh(V, F, key)
            self.stats["scenes"] += 1
        return cast(PreparedMesh, self._scene)

    # ------------------------------------------------------------------ images
    def render_image(self, V, F, camera: Camera, *, light="raking:25", material: Material,
                     background=(1.0, 1.0, 1.0), normals: str | None = None,
                     ao_samples: int | None = None, supersample: int | None = None) -> np.ndarray:
        """Render ``(V, F)`` through ``camera`` to an image.

        Primary rays are cast only through the pixels that the mesh's bounding box
        covers (the others are background), in tiles of
        :data:`~.sampling.TILE` x :data:`~.sampling.TILE` pixels: neighbouring
        rays meet the same part of Embree's tree, which keeps its nodes in cache
        (AO rays follow the same order).

        Parameters
        ----------
        V : (n, 3) float array
        F : (m, 3) int array
        camera : Camera
            Used as it is (its size is the image's).
        light : str, default "raking:25"
            A preset of :func:`~spectral_relief.render.parse_light`.
        material : Material
            The colours, from :func:`~spectral_relief.render.prepared.material`
            for this mesh's vertex count.
        background : (3,) floats in [0, 1], default white
        normals : {"smooth", "face"}, optional
            Default: the renderer's.
        ao_samples : int, optional
            Ambient-occlusion rays per pixel, 0-256; default: the renderer's.
        supersample : int, optional
            Edge pixels get ``supersample**2`` rays, 1-8; default: the renderer's.

        Returns
        -------
        (h, w, 3) uint8 array

        Raises
        ------
        ParameterError
            A mesh without faces, invalid arrays or an option out of range.
        RenderError
            When open3d's ray casting fails.
        """
        return self._render(self.scene(V, F), camera, light=light, material=material,
                            background=background, normals=normals, ao_samples=ao_samples,
                            supersample=supersample)

    def _render(self, sc: PreparedMesh, camera: Camera, *, light, material: Material, background,
                normals, ao_samples, supersample) -> np.ndarray:
        normals = self.normals if normals is None else _check_normals(normals)
        ao = (self.ao_samples if ao_samples is None
              else _check_int(ao_samples, "ao_samples", 0, 256))
        ss = (self.supersample if supersample is None
              else _check_int(supersample, "supersample", 1, 8))
        bg = np.asarray(background, dtype=np.float32).reshape(3)
        rig = light_rig(light, camera)
        H, W = camera.shape
        r0, r1, c0, c1 = footprint(camera, sc.lo, sc.hi)
        order = tile_order(r1 - r0, c1 - c0, TILE)
        pix = np.add.outer(np.arange(r0 * W, r1 * W, W), np.arange(c0, c1)).reshape(-1)
        pix = np.take(pix, order)
        rays = np.take(camera.ray_block(np.arange(r0, r1), np.arange(c0, c1),
                                        shift=sc.caster.center), order, axis=0)
        h, colours, shadow_h, signal_h = shade(sc, camera, rays, rig, material, normals,
                                                     ao, pix)
        del rays
        ph = pix[h]
        rgb = np.empty((3, H * W), dtype=np.float32)  # planar, as shade returns colours
        rgb[:] = bg[:, None]
        put_planar(rgb, ph, colours)
        if ss > 1:
            hit = np.zeros(H * W, dtype=bool)
            hit[ph] = True
            shadow = np.zeros(H * W, dtype=bool)
            shadow[ph] = shadow_h
            signal = np.zeros(H * W, dtype=np.float32)
            signal[ph] = signal_h
            # only the footprint can have edges; one more pixel around it keeps the
            # second differences at its border what they are in the whole image
            win = np.s_[max(r0 - 1, 0):min(r1 + 1, H), max(c0 - 1, 0):min(c1 + 1, W)]
            edge = np.zeros((H, W), dtype=bool)
            edge[win] = edge_pixels(signal.reshape(H, W)[win], hit.reshape(H, W)[win],
                               shadow.reshape(H, W)[win])
            e = np.flatnonzero(edge)
            if e.size:
                put_planar(rgb, e, self._supersample(sc, camera, e, np.take(rgb, e, axis=1),
                                                      rig, material, normals, ao, ss, bg))
        self.stats["renders"] += 1
        rgb *= 255.0
        rgb += 0.5
        np.clip(rgb, 0.0, 255.0, out=rgb)
        img = np.empty((H * W, 3), dtype=np.uint8)
        for c in range(3):  # channel by channel: numpy's transposing copy is 4x slower
            img[:, c] = rgb[c]
        return img.reshape(H, W, 3)

    def _supersample(self, sc: PreparedMesh, camera: Camera, e: np.ndarray, centre: np.ndarray, rig,
                     material: Material, normals: str, ao: int, ss: int,
                     bg: np.ndarray) -> np.ndarray:
        """Average the colours of ``ss x ss`` rays in each pixel ``e`` (flat indices).

        Planar ``(3, e)``.  Without AO, an odd grid's centre ray is the pixel's own
        primary ray: its colour ``centre`` (planar ``(3, e)``) is reused rather than
        cast again.
        """
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        oy, ox = (a.reshape(-1) for a in np.meshgrid(offs, offs, indexing="ij"))
        n = ss * ss
        keep = np.arange(n)
        if not ao and ss % 2:
            keep = keep[keep != n // 2]
        er, ec = np.divmod(e, camera.width)
        sr = (er[:, None] + oy[None, keep]).reshape(-1)
        scol = (ec[:, None] + ox[None, keep]).reshape(-1)
        O, D = camera.rays_at(sr, scol, shift=sc.caster.center, dtype=np.float32)
        rays = np.empty((O.shape[0], 6), dtype=np.float32)
        rays[:, :3] = O
        rays[:, 3:] = D
        sub_ao = -(-ao // n) if ao else 0  # the pixel's AO rays, shared out
        # each sub-sample turns the AO pattern its own way (index within the pixel)
        turn = (e[:, None] * n + keep[None, :]).reshape(-1)
        h, colours, _, _ = shade(sc, camera, rays, rig, material, normals, sub_ao, turn)
        cast = np.empty((3, rays.shape[0]), dtype=np.float32)
        cast[:] = bg[:, None]
        put_planar(cast, h, colours)
        total = cast.reshape(3, e.size, keep.size).sum(axis=2)
        if keep.size < n:
            total += centre
        total *= np.float32(1.0 / n)
        return total

    def render_mesh(self, V, F, *, view="z", projection: str = "orthographic", size=(800, 600),
                    light="raking:25", color=None, vertex_colors=None, scalars=None,
                    cmap: str = "viridis", colorbar: bool = False, background=(1.0, 1.0, 1.0),
                    vmin: float | None = None, vmax: float | None = None,
                    colorbar_label: str | None = None, camera: Camera | None = None,
                    up=None, normals: str | None = None, ao_samples: int | None = None,
                    supersample: int | None = None) -> np.ndarray:
        """Render a mesh to an image; the options as for :func:`render_mesh`.

        Parameters
        ----------
        V, F, view, projection, size, light, color, vertex_colors, scalars, cmap, colorbar
            As for :func:`render_mesh`.
        background, vmin, vmax, colorbar_label, camera, up, normals, ao_samples, supersample
            As for :func:`render_mesh`'s keywords; None for ``normals``,
            ``ao_samples`` or ``supersample``: the renderer's setting.

        Returns
        -------
        (h, w, 3) uint8 array

        Raises
        ------
        ParameterError
            For bad options.
        MeshError
            Invalid mesh arrays.
        RenderError
            When open3d's ray casting fails.
        """
        from .colormap import colorbar_panel

        w, h = image_size(size)
        with self._lock:
            sc = self.scene(V, F)
            mat = material(sc.V.shape[0], color=color, vertex_colors=vertex_colors,
                           scalars=scalars, cmap=cmap, vmin=vmin, vmax=vmax)
            bar_w = max(60, min(120, w // 7)) if colorbar and scalars is not None else 0
            if camera is None:
                camera = sc.fit_camera(view=view, projection=projection, size=(w, h),
                                       reserve_right=bar_w, up=up)
            img = self._render(sc, camera, light=light, material=mat, background=background,
                               normals=normals, ao_samples=ao_samples, supersample=supersample)
        lo, hi = mat.vmin, mat.vmax
        if bar_w:
            img[:, w - bar_w:] = colorbar_panel(h, vmin=lo, vmax=hi, cmap=cmap, width=bar_w,
                                                background=background, label=colorbar_label)
        return img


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
    """Return the process-wide :class:`Renderer` that :func:`render_mesh` uses.

    Built on the first call, with the default settings; thread-safe.

    Returns
    -------
    Renderer
    """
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
        The side the eye is on (see :func:`spectral_relief.geometry.camera.eye_direction`):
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
        ``camera`` (a :class:`~spectral_relief.geometry.camera.Camera` to use as is),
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
