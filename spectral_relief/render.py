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

from __future__ import annotations

import atexit
import math
import os
import pickle
import select
import struct
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ._validate import check_mesh_arrays
from .errors import ParameterError, RenderError

__all__ = ["Camera", "Renderer", "render_mesh", "save_png", "render_sheet", "eigenvector_sheet",
           "fit_camera", "silhouette_mask", "vertex_normals", "vertex_shading", "parse_light",
           "distance_to_mesh", "mean_curvature", "shared_renderer", "DEFAULT_COLOR"]

#: The plain material colour: a light clay, so that shading reads.
DEFAULT_COLOR = (0.86, 0.84, 0.80)

# Named views: direction from the object toward the eye, and the image's up.
_VIEWS = {
    "z": ((0, 0, 1), (0, 1, 0)), "-z": ((0, 0, -1), (0, 1, 0)),
    "x": ((1, 0, 0), (0, 1, 0)), "-x": ((-1, 0, 0), (0, 1, 0)),
    "y": ((0, 1, 0), (0, 0, -1)), "-y": ((0, -1, 0), (0, 0, 1)),
    "iso": ((1, 1, 1), (0, 1, 0)),
    "front": ((0, 0, 1), (0, 1, 0)), "back": ((0, 0, -1), (0, 1, 0)),
    "right": ((1, 0, 0), (0, 1, 0)), "left": ((-1, 0, 0), (0, 1, 0)),
    "top": ((0, 1, 0), (0, 0, -1)), "bottom": ((0, -1, 0), (0, 0, 1)),
}


# --------------------------------------------------------------------------- camera

@dataclass(frozen=True)
class Camera:
    """A pinhole or orthographic camera and its image size.

    ``window = (left, right, bottom, top)`` bounds the image in the camera's
    (right, up) axes: in model units for the orthographic projection, in
    tangent units (at distance 1 from the eye) for the perspective one.
    Pixel ``(i, j)`` (row, column; row 0 at the top) looks through
    ``x = left + (j + 0.5) (right - left) / width``,
    ``y = top - (i + 0.5) (top - bottom) / height``.
    """

    projection: str
    eye: tuple
    center: tuple
    up: tuple
    window: tuple
    near: float
    far: float
    width: int
    height: int

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit (forward, right, up) vectors of the camera."""
        f = np.subtract(self.center, self.eye).astype(np.float64)
        f /= np.linalg.norm(f)
        r = np.cross(f, self.up)
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        return f, r, u

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins and directions of one ray per pixel, each ``(height * width, 3)``."""
        f, r, u = self.axes()
        left, right, bottom, top = self.window
        x = left + (np.arange(self.width) + 0.5) * (right - left) / self.width
        y = top - (np.arange(self.height) + 0.5) * (top - bottom) / self.height
        X, Y = np.meshgrid(x, y)
        X, Y = X.reshape(-1, 1), Y.reshape(-1, 1)
        eye = np.asarray(self.eye, dtype=np.float64)
        if self.projection == "orthographic":
            return eye + X * r + Y * u, np.broadcast_to(f, (X.shape[0], 3)).copy()
        return np.broadcast_to(eye, (X.shape[0], 3)).copy(), f + X * r + Y * u

    def to_worker(self) -> dict:
        left, right, bottom, top = self.window
        scale = 1.0 if self.projection == "orthographic" else self.near
        return {"projection": self.projection, "eye": list(self.eye), "center": list(self.center),
                "up": list(self.up), "near": self.near, "far": self.far,
                "window": [left * scale, right * scale, bottom * scale, top * scale]}


def _parse_view(view, up=None) -> tuple[np.ndarray, np.ndarray]:
    user_up = up
    if isinstance(view, str):
        key = view.strip().lower()
        if key.startswith("+"):
            key = key[1:]
        if key not in _VIEWS:
            raise ParameterError(f"unknown view {view!r}; use one of {sorted(_VIEWS)} or a vector (x, y, z)")
        d, up = _VIEWS[key]
    else:
        try:
            d = np.asarray(view, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ParameterError(f"view must be a name or a vector (x, y, z), got {view!r}") from None
        up = (0, 1, 0)
    d = np.asarray(d, dtype=np.float64)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0:
        raise ParameterError(f"view vector must be finite and non-zero, got {view!r}")
    d = d / n
    if user_up is not None:
        try:
            up = np.asarray(user_up, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ParameterError(f"up must be a vector (x, y, z), got {user_up!r}") from None
        un = np.linalg.norm(up)
        if not np.isfinite(un) or un == 0 or abs(np.dot(d, up / un)) > 0.999:
            raise ParameterError(f"up {user_up!r} must be non-zero and not along the view direction")
        return d, up / un
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(d, up)) > 0.99:  # looking along the up axis: take another one
        up = np.array([0.0, 0.0, -1.0]) if d[1] > 0 else np.array([0.0, 0.0, 1.0])
    return d, up


def fit_camera(V, *, view="z", projection: str = "orthographic", size=(800, 600),
               margin: float = 0.05, fov: float = 30.0, reserve_right: int = 0,
               up=None) -> Camera:
    """The camera that looks at ``V`` from ``view`` and frames it in the image.

    Parameters
    ----------
    V : (n, 3) float array
        Points to frame (a mesh's vertices).
    view : str or (3,) float
        ``"z"`` (eye on +z looking toward -z, the relief frame's viewer), ``"-z"``,
        ``"x"``, ``"-x"``, ``"y"``, ``"-y"``, ``"iso"``, or a vector from the object
        toward the eye.
    projection : {"orthographic", "perspective"}
    size : (width, height) int
    margin : float
        Free border, as a fraction of the object's extent.
    fov : float
        Vertical field of view of the perspective camera, degrees.
    reserve_right : int
        Pixels kept free on the right (for a colour bar).
    up : (3,) float, optional
        The direction that points up in the image (default: +y, or -z/+z when
        looking along y).
    """
    V = np.asarray(V, dtype=np.float64)
    w, h = _size(size)
    if projection not in ("orthographic", "perspective"):
        raise ParameterError(f"projection must be 'orthographic' or 'perspective', got {projection!r}")
    if not 0 <= reserve_right < w - 8:
        raise ParameterError(f"reserve_right={reserve_right} leaves no room in a {w} px wide image")
    d, up = _parse_view(view, up)
    lo, hi = V.min(axis=0), V.max(axis=0)
    c = 0.5 * (lo + hi)
    R = float(np.max(np.linalg.norm(V - c, axis=1)))
    R = R if R > 0 else 1.0
    f = -d
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    aspect = (w - reserve_right) / h  # the region the object must fit in
    P = V - c
    if projection == "orthographic":
        dist = 3.0 * R
        px, py = P @ r, P @ u
        near, far = dist - 1.02 * R, dist + 1.02 * R
    else:
        half = math.radians(fov) / 2.0
        half = min(half, math.atan(math.tan(half) * aspect))
        dist = R / math.sin(half)
        depth = dist + P @ f
        px, py = (P @ r) / depth, (P @ u) / depth
        near, far = max(dist - 1.02 * R, 1e-3 * R), dist + 1.02 * R
    cx, cy = 0.5 * (px.max() + px.min()), 0.5 * (py.max() + py.min())
    s = max(0.5 * (py.max() - py.min()), 0.5 * (px.max() - px.min()) / aspect)
    s = (s if s > 0 else R) * (1.0 + 2.0 * margin)
    left, right = cx - s * aspect, cx + s * aspect
    right += reserve_right * (2.0 * s / h)
    eye = c + d * dist
    return Camera(projection, tuple(eye), tuple(c), tuple(u), (left, right, cy - s, cy + s),
                  float(near), float(far), w, h)


def _size(size) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in size)
    except (TypeError, ValueError):
        raise ParameterError(f"size must be (width, height), got {size!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ParameterError(f"image size must be between 16 and 8192 px per side, got {w}x{h}")
    return w, h


def silhouette_mask(V, F, camera: Camera) -> np.ndarray:
    """Pixels whose ray hits the mesh, ``(height, width)`` bool, ray-cast with open3d."""
    from .raycast import RayCaster

    O, D = camera.rays()
    t, _ = RayCaster(V, F).cast(O, D)
    return np.isfinite(t).reshape(camera.height, camera.width)


# --------------------------------------------------------------------------- shading

def vertex_normals(V, F) -> np.ndarray:
    """Area-weighted unit vertex normals, ``(n, 3)``; isolated vertices get +z."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])  # length = 2 x area
    N = np.zeros_like(V)
    # bincount per coordinate: much faster than np.add.at on large meshes
    idx = F.reshape(-1)
    rep = np.repeat(fn, 3, axis=0)
    for a in range(3):
        N[:, a] = np.bincount(idx, weights=rep[:, a], minlength=V.shape[0])
    n = np.linalg.norm(N, axis=1, keepdims=True)
    bad = n[:, 0] == 0
    N[bad] = (0.0, 0.0, 1.0)
    n[bad] = 1.0
    return N / n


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
    f, r, u = camera.axes()
    el, az = math.radians(elevation), math.radians(azimuth)
    return math.cos(el) * (math.cos(az) * r + math.sin(az) * u) - math.sin(el) * f


def vertex_shading(V, F, camera: Camera, light="raking:25", *, normals=None) -> np.ndarray:
    """Brightness of each vertex under ``light`` seen by ``camera``, ``(n,)`` in [0, 1].

    Normals are turned toward the eye (two-sided lighting, so that meshes with
    inconsistent face orientation still read).  The raking light casts
    shadows: a vertex is dark where a ray toward the light hits the mesh.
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
        from .raycast import RayCaster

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


# --------------------------------------------------------------------------- worker

def _env_float(name: str, default: float) -> float:
    try:
        return float(os.environ.get(name, default))
    except ValueError:
        return default


class Renderer:
    """An offscreen renderer, started once per process and reused for many images.

    Caches a worker subprocess (:mod:`spectral_relief._render_worker`) that has
    imported open3d, created Filament's engine and one ``OffscreenRenderer`` of
    the current image size, and drawn a first frame: that start-up is what
    costs seconds, and is paid once.  A request for another image size, a
    crash, a hang (no answer within ``timeout`` seconds) or ``max_renders``
    images restart the worker; a failed request is retried once on a fresh
    worker before :class:`~spectral_relief.errors.RenderError` is raised.

    Parameters
    ----------
    timeout : float
        Seconds to wait for one image (default ``$SPECTRAL_RELIEF_RENDER_TIMEOUT``
        or 60).
    start_timeout : float
        Seconds to wait for the worker to start (default 120).
    max_renders : int
        Images per worker before it is recycled (bounds native memory growth).

    Examples
    --------
    >>> with Renderer() as r:                                # doctest: +SKIP
    ...     img = r.render_mesh(V, F, light="raking:20")
    """

    def __init__(self, *, timeout: float | None = None, start_timeout: float = 120.0,
                 max_renders: int = 500):
        self.timeout = float(timeout if timeout is not None
                             else _env_float("SPECTRAL_RELIEF_RENDER_TIMEOUT", 60.0))
        self.start_timeout = float(start_timeout)
        self.max_renders = int(max_renders)
        self._proc: subprocess.Popen | None = None
        self._log = None
        self._size: tuple[int, int] | None = None
        self._count = 0
        self._lock = threading.Lock()
        self.stats = {"starts": 0, "renders": 0, "failures": 0}

    # -- process management
    def _start(self, size: tuple[int, int]) -> None:
        self._stop()
        env = dict(os.environ)
        # Headless EGL on Mesa (open3d's CPU-rendering docs); harmless elsewhere.
        env.setdefault("EGL_PLATFORM", "surfaceless")
        pkg_parent = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = pkg_parent + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self._log = tempfile.TemporaryFile()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "spectral_relief._render_worker", str(size[0]), str(size[1])],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, env=env,
                close_fds=True)
        except OSError as exc:
            raise RenderError(f"could not start the render worker: {exc}") from exc
        self.stats["starts"] += 1
        self._size = size
        self._count = 0
        reply = self._read(self.start_timeout, "starting the renderer")
        if not reply.get("ready"):
            self._stop()
            raise RenderError(f"rendering is unavailable: {reply.get('error', 'worker failed')}")

    def _stop(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            try:
                if proc.poll() is None:
                    try:
                        self._write(proc, {"op": "quit"})
                        proc.wait(timeout=2)
                    except (OSError, subprocess.TimeoutExpired, ValueError):
                        pass
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):  # pragma: no cover
                pass
            for s in (proc.stdin, proc.stdout):
                try:
                    s.close()
                except OSError:  # pragma: no cover
                    pass
        if self._log is not None:
            self._log.close()
            self._log = None
        self._size = None

    def close(self) -> None:
        """Stop the worker (a later render starts a new one)."""
        with self._lock:
            self._stop()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self._stop()
        except Exception:  # noqa: BLE001
            pass

    @property
    def pid(self) -> int | None:
        """Process id of the current worker (None when not started)."""
        return self._proc.pid if self._proc is not None and self._proc.poll() is None else None

    @staticmethod
    def _write(proc, obj) -> None:
        data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
        proc.stdin.write(struct.pack("<Q", len(data)) + data)
        proc.stdin.flush()

    def _log_tail(self) -> str:
        if self._log is None:
            return ""
        try:
            self._log.seek(0)
            lines = [ln.strip() for ln in self._log.read().decode("utf-8", "replace").splitlines()
                     if ln.strip()]
        except OSError:  # pragma: no cover
            return ""
        return lines[-1] if lines else ""

    def _read(self, timeout: float, what: str) -> dict:
        import time

        fd = self._proc.stdout.fileno()
        deadline = time.monotonic() + timeout

        def read_exact(n: int) -> bytes:
            buf = bytearray()
            while len(buf) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise RenderError(f"the renderer did not answer within {timeout:g} s ({what})")
                ready, _, _ = select.select([fd], [], [], left)
                if not ready:
                    continue
                chunk = os.read(fd, n - len(buf))
                if not chunk:
                    code = self._proc.wait(timeout=5)
                    tail = self._log_tail()
                    raise RenderError(f"the renderer exited with code {code} while {what}"
                                      + (f": {tail}" if tail else ""))
                buf += chunk
            return bytes(buf)

        (n,) = struct.unpack("<Q", read_exact(8))
        return pickle.loads(read_exact(n))

    def _request(self, size, msg: dict) -> dict:
        if self._proc is None or self._proc.poll() is not None or self._size != size \
                or self._count >= self.max_renders:
            self._start(size)
        self._count += 1
        try:
            self._write(self._proc, msg)
        except (OSError, ValueError) as exc:
            raise RenderError(f"the renderer is gone ({exc})") from exc
        return self._read(self.timeout, "rendering")

    # -- rendering
    def render_colors(self, V, F, colors, camera: Camera, *, background=(1.0, 1.0, 1.0)) -> np.ndarray:
        """Rasterise a mesh with given per-vertex colours (no lighting), ``(h, w, 3)`` uint8."""
        # The worker draws in float32: centre the model on the camera's target
        # first, so precision does not depend on where the model sits.
        c = np.asarray(camera.center, dtype=np.float64)
        camera = replace(camera, eye=tuple(np.asarray(camera.eye) - c), center=(0.0, 0.0, 0.0))
        msg = {"op": "render", "V": np.ascontiguousarray(np.asarray(V, dtype=np.float64) - c),
               "F": np.ascontiguousarray(F, dtype=np.int32),
               "C": np.ascontiguousarray(np.clip(colors, 0.0, 1.0), dtype=np.float64),
               "camera": camera.to_worker(), "background": [float(c) for c in background]}
        size = (camera.width, camera.height)
        with self._lock:
            last = None
            for attempt in range(2):
                try:
                    reply = self._request(size, msg)
                except RenderError as exc:
                    # Crash or hang: a fresh worker gets one more try.
                    self.stats["failures"] += 1
                    last = exc
                    self._stop()
                    continue
                if not reply.get("ok"):
                    raise RenderError(f"rendering failed: {reply.get('error')}")
                self.stats["renders"] += 1
                img = reply["image"]
                if img.shape != (camera.height, camera.width, 3):
                    raise RenderError(f"the renderer returned an image of shape {img.shape}, "
                                      f"expected {(camera.height, camera.width, 3)}")
                return img
            raise RenderError(f"{last} (after a restart of the renderer)")

    def render_mesh(self, V, F, *, view="z", projection: str = "orthographic", size=(800, 600),
                    light="raking:25", color=None, vertex_colors=None, scalars=None,
                    cmap: str = "viridis", colorbar: bool = False, background=(1.0, 1.0, 1.0),
                    vmin: float | None = None, vmax: float | None = None,
                    colorbar_label: str | None = None, camera: Camera | None = None,
                    up=None) -> np.ndarray:
        """Render a mesh to an ``(h, w, 3)`` uint8 image; see :func:`render_mesh`."""
        from .colormap import apply_cmap, colorbar_panel, scalar_range

        V, F = check_mesh_arrays(V, F)
        if F.shape[0] == 0:
            raise ParameterError("cannot render a mesh without faces")
        w, h = _size(size)
        n = V.shape[0]
        given = sum(x is not None for x in (color, vertex_colors, scalars))
        if given > 1:
            raise ParameterError("give at most one of color, vertex_colors and scalars")
        lo = hi = None
        if scalars is not None:
            s = np.asarray(scalars, dtype=np.float64).reshape(-1)
            if s.shape[0] != n:
                raise ParameterError(f"scalars has {s.shape[0]} values but the mesh has {n} vertices")
            lo, hi = scalar_range(s)
            lo = lo if vmin is None else float(vmin)
            hi = hi if vmax is None else float(vmax)
            base = apply_cmap(s, cmap=cmap, vmin=lo, vmax=hi)
        elif vertex_colors is not None:
            base = np.asarray(vertex_colors, dtype=np.float64)
            if base.shape != (n, 3):
                raise ParameterError(f"vertex_colors must have shape ({n}, 3), got {base.shape}")
            if base.size and np.nanmax(base) > 1.0:  # 0-255 colours
                base = base / 255.0
        else:
            rgb = np.asarray(DEFAULT_COLOR if color is None else color, dtype=np.float64).reshape(-1)
            if rgb.shape != (3,):
                raise ParameterError(f"color must be (r, g, b), got {color!r}")
            if rgb.max() > 1.0:
                rgb = rgb / 255.0
            base = np.broadcast_to(rgb, (n, 3))
        bar_w = 0
        if colorbar and scalars is not None:
            bar_w = max(60, min(120, w // 7))
        if camera is None:
            camera = fit_camera(V, view=view, projection=projection, size=(w, h), reserve_right=bar_w,
                                up=up)
        shade = vertex_shading(V, F, camera, light)
        colors = np.clip(base * shade[:, None], 0.0, 1.0)
        img = self.render_colors(V, F, colors, camera, background=background)
        if bar_w:
            img = img.copy()
            img[:, w - bar_w:] = colorbar_panel(h, vmin=lo, vmax=hi, cmap=cmap, width=bar_w,
                                                background=background, label=colorbar_label)
        return img


_shared: Renderer | None = None
_shared_lock = threading.Lock()


def shared_renderer() -> Renderer:
    """The process-wide :class:`Renderer` that :func:`render_mesh` uses."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = Renderer()
            atexit.register(_shared.close)
        return _shared


def render_mesh(V, F, *, view="z", projection: str = "orthographic", size=(800, 600),
                light="raking:25", color=None, vertex_colors=None, scalars=None,
                cmap: str = "viridis", colorbar: bool = False, background=(1.0, 1.0, 1.0),
                renderer: Renderer | None = None, **kwargs) -> np.ndarray:
    """Render a mesh offscreen to an image.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    view : str or (3,) float
        Named axis (``"z"``: eye on +z looking toward -z; ``"-z"``, ``"x"``, ``"-x"``,
        ``"y"``, ``"-y"``, ``"iso"``) or a vector from the object toward the eye.
        The camera frames the mesh's extent.
    projection : {"orthographic", "perspective"}
    size : (width, height) int
    light : str
        ``"raking[:ELEVATION[:AZIMUTH]]"`` (grazing light with cast shadows),
        ``"studio"``, ``"headlight"`` or ``"flat"``; see :func:`parse_light`.
    color : (3,) float, optional
        Plain material colour (default a light clay).
    vertex_colors : (n, 3) float array, optional
        A colour per vertex, in [0, 1] (or 0-255).
    scalars : (n,) float array, optional
        A value per vertex, coloured through ``cmap`` (``vmin``/``vmax`` keywords
        fix the range).
    cmap : str
        ``"viridis"``, ``"coolwarm"`` or ``"gray"``.
    colorbar : bool
        Draw a colour bar with the range on the right (with ``scalars``).
    background : (3,) float
    renderer : Renderer, optional
        Default: the process-wide shared one.
    **kwargs
        ``up`` (image up vector), ``vmin``/``vmax`` (scalar range),
        ``colorbar_label``, ``camera`` (a :class:`Camera` to use as is).

    Returns
    -------
    (h, w, 3) uint8 array

    Raises
    ------
    RenderError
        When rendering is unavailable (no Vulkan/EGL driver) or the renderer failed.
    ParameterError
        For bad options.
    """
    r = renderer if renderer is not None else shared_renderer()
    return r.render_mesh(V, F, view=view, projection=projection, size=size, light=light,
                         color=color, vertex_colors=vertex_colors, scalars=scalars, cmap=cmap,
                         colorbar=colorbar, background=background, **kwargs)


# --------------------------------------------------------------------------- images

def save_png(image, path) -> Path:
    """Write an ``(h, w, 3)`` or ``(h, w)`` uint8 image to a PNG file, atomically."""
    from PIL import Image

    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise ParameterError(f"image must be uint8, got {arr.dtype}")
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise ParameterError(f"image must have shape (h, w), (h, w, 3) or (h, w, 4), got {arr.shape}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            Image.fromarray(np.ascontiguousarray(arr)).save(fh, format="PNG")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def render_sheet(images, labels=None, *, columns: int | None = None, pad: int = 8,
                 background=(1.0, 1.0, 1.0), title: str | None = None,
                 font_size: int | None = None) -> np.ndarray:
    """Lay out images in a grid, each with a label underneath, as one image.

    Parameters
    ----------
    images : sequence of (h, w, 3) uint8 arrays
        Cells are as large as the largest image; smaller ones are centred.
    labels : sequence of str, optional
    columns : int, optional
        Default: all in one row up to 4, else ``ceil(sqrt(count))``.
    pad : int
        Pixels between cells and around the sheet.
    title : str, optional
        A line of text above the grid.

    Returns
    -------
    (H, W, 3) uint8 array
    """
    from PIL import Image, ImageDraw

    from .colormap import _font

    imgs = [np.asarray(im) for im in images]
    if not imgs:
        raise ParameterError("render_sheet needs at least one image")
    for im in imgs:
        if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3:
            raise ParameterError(f"sheet images must be (h, w, 3) uint8, got {im.shape} {im.dtype}")
    if labels is not None and len(labels) != len(imgs):
        raise ParameterError(f"{len(labels)} labels for {len(imgs)} images")
    n = len(imgs)
    cols = int(columns) if columns else (n if n <= 4 else math.ceil(math.sqrt(n)))
    if cols < 1:
        raise ParameterError(f"columns must be >= 1, got {columns}")
    rows = math.ceil(n / cols)
    ch = max(im.shape[0] for im in imgs)
    cw = max(im.shape[1] for im in imgs)
    fs = int(font_size or max(12, min(28, ch // 16)))
    font = _font(fs)
    lab_h = fs + 8 if labels is not None else 0
    title_h = fs + 14 if title else 0
    W = cols * cw + (cols + 1) * pad
    H = title_h + rows * (ch + lab_h) + (rows + 1) * pad
    bg = tuple(int(round(255 * c)) for c in background)
    sheet = Image.new("RGB", (W, H), bg)
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((pad, pad), title, fill=(20, 20, 20), font=font)
    for k, im in enumerate(imgs):
        rr, cc = divmod(k, cols)
        x0 = pad + cc * (cw + pad)
        y0 = title_h + pad + rr * (ch + lab_h + pad)
        sheet.paste(Image.fromarray(im), (x0 + (cw - im.shape[1]) // 2, y0 + (ch - im.shape[0]) // 2))
        if labels is not None:
            text = str(labels[k])
            tw = draw.textlength(text, font=font)
            draw.text((x0 + (cw - tw) / 2, y0 + ch + 3), text, fill=(20, 20, 20), font=font)
    return np.asarray(sheet, dtype=np.uint8).copy()


def eigenvector_sheet(V, F, eigenvectors, indices, *, eigenvalues=None, view="z",
                      projection: str = "orthographic", size=(320, 320), cmap: str = "coolwarm",
                      light="headlight", columns: int | None = None, title: str | None = None,
                      up=None, renderer: Renderer | None = None) -> np.ndarray:
    """Several eigenvectors side by side, each labelled with its index (seed Figure 6).

    Each panel colours the mesh by one eigenvector with a range symmetric
    about 0 (blue negative, red positive, so nodal lines read as the neutral
    colour), lit by ``light``.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    eigenvectors : (n, k) float array
    indices : sequence of int
        Columns of ``eigenvectors`` to show.
    eigenvalues : (k,) float array, optional
        Shown in the labels when given.
    size : (width, height) int
        Size of one panel.

    Returns
    -------
    (H, W, 3) uint8 array
    """
    from .colormap import scalar_range

    V, F = check_mesh_arrays(V, F)
    Phi = np.asarray(eigenvectors, dtype=np.float64)
    if Phi.ndim != 2 or Phi.shape[0] != V.shape[0]:
        raise ParameterError(f"eigenvectors must have shape ({V.shape[0]}, k), got {Phi.shape}")
    idx = [int(i) for i in indices]
    if not idx:
        raise ParameterError("indices is empty")
    bad = [i for i in idx if not 0 <= i < Phi.shape[1]]
    if bad:
        raise ParameterError(f"eigenvector indices {bad} out of range 0..{Phi.shape[1] - 1}")
    r = renderer if renderer is not None else shared_renderer()
    camera = fit_camera(V, view=view, projection=projection, size=size, up=up)
    panels, labels = [], []
    for i in idx:
        lo, hi = scalar_range(Phi[:, i], symmetric=True)
        panels.append(r.render_mesh(V, F, scalars=Phi[:, i], cmap=cmap, vmin=lo, vmax=hi,
                                    light=light, camera=camera, size=size))
        lab = f"k = {i}"
        if eigenvalues is not None:
            # spelt out: Pillow's default font has no Greek glyphs
            lab += f"   lambda = {float(np.asarray(eigenvalues)[i]):.4g}"
        labels.append(lab)
    return render_sheet(panels, labels, columns=columns, title=title)


def mean_curvature(V, F) -> np.ndarray:
    """Signed mean curvature per vertex, ``(n,)``, from the cotangent Laplacian.

    ``H = (M^-1 L V) . n / 2`` (L positive semi-definite, n the outward vertex
    normal), so a sphere of radius r has ``H = 1/r``; used to colour a mesh by
    curvature.  Boundary vertices carry the boundary's geodesic curvature term
    and read high.
    """
    from .laplacian import cotangent_laplacian, mass_matrix

    V, F = check_mesh_arrays(V, F)
    L = cotangent_laplacian(V, F)
    m = np.asarray(mass_matrix(V, F).diagonal()).reshape(-1)
    Hn = (L @ V) / np.maximum(m, 1e-300)[:, None]
    return 0.5 * np.einsum("ij,ij->i", Hn, vertex_normals(V, F))


def distance_to_mesh(V, V_ref, F_ref) -> np.ndarray:
    """Distance from each point of ``V`` to the surface ``(V_ref, F_ref)``, ``(n,)``.

    Used to colour a mesh by its error against a reference.
    """
    V = np.asarray(V, dtype=np.float64)
    Vr, Fr = check_mesh_arrays(V_ref, F_ref)
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover
        from .errors import DependencyError

        raise DependencyError("distance_to_mesh needs open3d") from exc
    c = 0.5 * (Vr.min(axis=0) + Vr.max(axis=0))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(Vr - c, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(Fr, dtype=np.uint32)))
    d = scene.compute_distance(o3d.core.Tensor(np.ascontiguousarray(V - c, dtype=np.float32)))
    return d.numpy().astype(np.float64)
