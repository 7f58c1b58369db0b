"""The Filament path: :class:`FilamentRenderer`, with lighting baked per vertex.

The renderer is a restartable worker process around open3d's offscreen
rasteriser.

No longer the default (see :mod:`spectral_relief.render.raytrace`): kept so
that ``tools/bench render`` can compare the two, and for machines where a
rasteriser is wanted.  It needs Mesa's Vulkan driver (``libvulkan1``,
``mesa-vulkan-drivers``) and EGL, which ``tools/setup`` no longer installs.
"""

from __future__ import annotations

import os
import pickle
import select
import struct
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import IO, cast

import numpy as np

from ..errors import ParameterError, RenderError
from ..geometry.camera import Camera, fit_camera
from ..geometry.camera import image_size as _size
from ..mesh import check_mesh_arrays
from .prepared import material
from .shading import vertex_shading

__all__ = ["FilamentRenderer", "worker_camera"]


def worker_camera(camera: Camera) -> dict:
    """Describe the camera as the render worker's dict.

    Parameters
    ----------
    camera : Camera

    Returns
    -------
    dict
        ``projection``, ``eye``, ``center`` (halfway between the near and far
        planes along the view), ``up`` (lists of 3 floats), ``near``, ``far``
        (1e-3 and 1e3 when the camera has none) and ``window`` (left, right,
        bottom, top at the near plane for a perspective camera).
    """
    left, right, bottom, top = camera.window
    near = camera.near if camera.near is not None else 1e-3
    far = camera.far if camera.far is not None else 1e3
    scale = 1.0 if camera.projection == "orthographic" else near
    center = camera.eye + camera.forward * 0.5 * (near + far)
    return {"projection": camera.projection, "eye": camera.eye.tolist(), "center": center.tolist(),
            "up": np.asarray(camera.up, dtype=np.float64).tolist(), "near": near, "far": far,
            "window": [left * scale, right * scale, bottom * scale, top * scale]}

# --------------------------------------------------------------------------- worker

def _env_float(name: str, default: float) -> float:
    try:
        return float(os.environ.get(name, default))
    except ValueError:
        return default


class FilamentRenderer:
    """An offscreen renderer, started once per process and reused for many images.

    Caches a worker subprocess (:mod:`spectral_relief.render.worker`) that has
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
    >>> with FilamentRenderer() as r:                                # doctest: +SKIP
    ...     img = r.render_mesh(V, F, light="raking:20")
    """

    def __init__(self, *, timeout: float | None = None, start_timeout: float = 120.0,
                 max_renders: int = 500):
        self.timeout = float(timeout if timeout is not None
                             else _env_float("SPECTRAL_RELIEF_RENDER_TIMEOUT", 60.0))
        self.start_timeout = float(start_timeout)
        self.max_renders = int(max_renders)
        self._proc: subprocess.Popen | None = None
        self._log: IO[bytes] | None = None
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
        env["PYTHONPATH"] = pkg_parent + (os.pathsep + env["PYTHONPATH"]
                                          if env.get("PYTHONPATH") else "")
        self._log = tempfile.TemporaryFile()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "spectral_relief.render.worker", str(size[0]), str(size[1])],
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
                    cast(IO[bytes], s).close()  # both are pipes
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

    def __enter__(self) -> "FilamentRenderer":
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

        # called by _start and _request once the worker has been started with pipes
        fd = cast(IO[bytes], cast(subprocess.Popen, self._proc).stdout).fileno()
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
                    code = cast(subprocess.Popen, self._proc).wait(timeout=5)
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
    def render_colors(self, V, F, colors, camera: Camera, *,
                      background=(1.0, 1.0, 1.0)) -> np.ndarray:
        """Rasterise a mesh with given per-vertex colours (no lighting).

        Parameters
        ----------
        V : (n, 3) float array
        F : (m, 3) int array
        colors : (n, 3) float array
            Colour per vertex, clipped to [0, 1].
        camera : Camera
            Its size is the image's (a new size restarts the worker).
        background : (3,) floats in [0, 1], default white

        Returns
        -------
        (h, w, 3) uint8 array

        Raises
        ------
        RenderError
            When the worker fails twice (a crash, a hang or an error), once
            on a fresh worker, or returns an image of the wrong shape.
        """
        # The worker draws in float32: centre the model on the camera's target
        # first, so precision does not depend on where the model sits.
        wc = worker_camera(camera)
        c = np.asarray(wc["center"], dtype=np.float64)
        wc["eye"] = (np.asarray(wc["eye"]) - c).tolist()
        wc["center"] = [0.0, 0.0, 0.0]
        msg = {"op": "render", "V": np.ascontiguousarray(np.asarray(V, dtype=np.float64) - c),
               "F": np.ascontiguousarray(F, dtype=np.int32),
               "C": np.ascontiguousarray(np.clip(colors, 0.0, 1.0), dtype=np.float64),
               "camera": wc, "background": [float(c) for c in background]}
        size = (camera.width, camera.height)
        with self._lock:
            last = None
            for _attempt in range(2):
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
        """Render a mesh to an image with per-vertex lighting.

        Parameters
        ----------
        V : (n, 3) float array
        F : (m, 3) int array
        view, projection, size, light, color, vertex_colors, scalars, cmap
            As in :func:`~spectral_relief.render.render_mesh`; the light is
            computed per vertex (:func:`~spectral_relief.render.vertex_shading`),
            so shadow edges follow the mesh's resolution.
        colorbar, background, vmin, vmax, colorbar_label, camera, up
            As in :func:`~spectral_relief.render.render_mesh`.

        Returns
        -------
        (h, w, 3) uint8 array

        Raises
        ------
        MeshError
            Invalid mesh arrays.
        ParameterError
            A mesh without faces or a bad option.
        RenderError
            When the worker fails (:meth:`render_colors`).
        """
        from .colormap import apply_cmap, colorbar_panel

        V, F = check_mesh_arrays(V, F)
        if F.shape[0] == 0:
            raise ParameterError("cannot render a mesh without faces")
        w, h = _size(size)
        n = V.shape[0]
        mat = material(n, color=color, vertex_colors=vertex_colors, scalars=scalars, cmap=cmap,
                       vmin=vmin, vmax=vmax)
        lo, hi = mat.vmin, mat.vmax
        if mat.scalars is not None:
            base = apply_cmap(mat.scalars, cmap=cmap, vmin=lo, vmax=hi)
        else:
            base = np.broadcast_to(cast(np.ndarray, mat.colors), (n, 3))  # set without scalars
        bar_w = 0
        if colorbar and scalars is not None:
            bar_w = max(60, min(120, w // 7))
        if camera is None:
            camera = fit_camera(V, view=view, projection=projection, size=(w, h),
                                reserve_right=bar_w, up=up)
        shade = vertex_shading(V, F, camera, light)
        colors = np.clip(base * shade[:, None], 0.0, 1.0)
        img = self.render_colors(V, F, colors, camera, background=background)
        if bar_w:
            img = img.copy()
            img[:, w - bar_w:] = colorbar_panel(h, vmin=lo, vmax=hi, cmap=cmap, width=bar_w,
                                                background=background, label=colorbar_label)
        return img

