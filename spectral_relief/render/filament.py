"""The :class:`Renderer` (a restartable worker process around open3d's offscreen
renderer) and :func:`render_mesh`."""

from __future__ import annotations

import atexit
import os
import pickle
import select
import struct
import subprocess
import sys
import tempfile
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._validate import check_mesh_arrays
from ..errors import ParameterError, RenderError
from .camera import Camera, _size, fit_camera
from .shading import vertex_shading

__all__ = ["Renderer", "render_mesh", "shared_renderer", "DEFAULT_COLOR"]

#: The plain material colour: a light clay, so that shading reads.
DEFAULT_COLOR = (0.86, 0.84, 0.80)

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
        pkg_parent = str(Path(__file__).resolve().parents[2])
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
        from ..colormap import apply_cmap, colorbar_panel, scalar_range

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
