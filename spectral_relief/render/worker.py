"""The render worker: a subprocess that owns open3d's offscreen renderer.

Started by :class:`spectral_relief.render.FilamentRenderer` as ``python -m
spectral_relief.render.worker WIDTH HEIGHT``. It speaks a tiny protocol on its
stdin/stdout: each message is an 8-byte little-endian length followed by a pickle.
The parent sends ``{"op": "render", ...}`` or ``{"op": "quit"}``; the worker answers
``{"ok": True, "image": array}`` or ``{"ok": False, "error": "..."}``. The first
message it sends is ``{"ready": True}`` (or an error) once the renderer has drawn a
first frame.

Why a separate process: open3d's Filament renderer on Mesa's software Vulkan
(lavapipe) sometimes stalls for many seconds or hangs for good, and it aborts the
whole process on some misuse (Filament panics call ``std::terminate``). The parent
puts a timeout on every answer and restarts the worker.

Geometry is sent as an ``open3d.t.geometry.TriangleMesh`` (tensor mesh): with the
legacy ``open3d.geometry.TriangleMesh``, frames after a geometry change stalled and
then hung for good after a few changes, which the tensor mesh does not do
(measurements: docs/benchmarks/docstring_timings.md). The worker draws unlit:
shading (the lights, the raking light's cast shadows) is computed by the parent per
vertex, by ray casting, and baked into the vertex colours, so colours and shadows
are exact and the same on every machine.
"""

from __future__ import annotations

import os
import pickle
import struct
import sys


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)))
    stream.write(data)
    stream.flush()


def _recv(stream):
    head = stream.read(8)
    if len(head) < 8:
        return None
    (n,) = struct.unpack("<Q", head)
    data = stream.read(n)
    if len(data) < n:
        return None
    return pickle.loads(data)


class _Scene:
    """One OffscreenRenderer of a fixed size, reused for every image."""

    def __init__(self, width: int, height: int):
        import numpy as np
        import open3d as o3d
        import open3d.visualization.rendering as rendering

        self.np, self.o3d, self.rendering = np, o3d, rendering
        self.width, self.height = width, height
        self.r = rendering.OffscreenRenderer(width, height)
        view = self.r.scene.view
        # No tone mapping or FXAA: colours come out exactly as given (an
        # unlit vertex colour of 0.5 is pixel value 128), the background is
        # exactly the requested colour, and renders are deterministic.
        view.set_post_processing(False)
        view.set_shadowing(False)
        view.set_antialiasing(False)
        self.r.scene.set_background([1.0, 1.0, 1.0, 1.0])
        self.mat = rendering.MaterialRecord()
        self.mat.shader = "defaultUnlit"
        self.count = 0
        self.name: str | None = None
        # A first frame of the empty scene: later frames were measured to be
        # much faster once one frame has been drawn.
        self.r.setup_camera(60.0, [0, 0, 0], [0, 0, 3], [0, 1, 0])
        self.r.render_to_image()

    def render(self, msg: dict):
        np, o3d, rendering = self.np, self.o3d, self.rendering
        # A tensor mesh: with the legacy TriangleMesh, the first frames after a
        # geometry change were measured to stall for 1-7 s on lavapipe; with
        # the tensor mesh they do not.
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(msg["V"], dtype=np.float32))
        mesh.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(msg["F"], dtype=np.int32))
        mesh.vertex.colors = o3d.core.Tensor(np.ascontiguousarray(msg["C"], dtype=np.float32))
        if self.name is not None:
            self.r.scene.remove_geometry(self.name)
            self.name = None
        self.count += 1
        name = f"mesh{self.count}"
        self.r.scene.add_geometry(name, mesh, self.mat)
        self.name = name
        bg = list(msg.get("background", (1.0, 1.0, 1.0)))
        self.r.scene.set_background(bg[:3] + [1.0])
        cam = msg["camera"]
        camera = self.r.scene.camera
        camera.look_at(cam["center"], cam["eye"], cam["up"])
        left, right, bottom, top = cam["window"]
        kind = (rendering.Camera.Projection.Ortho if cam["projection"] == "orthographic"
                else rendering.Camera.Projection.Perspective)
        camera.set_projection(kind, left, right, bottom, top, cam["near"], cam["far"])
        img = np.array(self.r.render_to_image(), dtype=np.uint8, copy=True)
        if img.ndim == 3 and img.shape[2] == 4:
            img = img[:, :, :3].copy()
        return img


def main(argv: list[str]) -> int:
    """Run the worker: start the renderer, then answer requests until ``quit``.

    Parameters
    ----------
    argv : list of str
        ``[WIDTH, HEIGHT]``, the image size in pixels.

    Returns
    -------
    int
        The exit code: 0 after ``quit`` or the end of stdin, 1 when the
        renderer could not start (the error is sent to the parent first).
    """
    # The protocol gets a private copy of fd 1; fd 1 itself then points at
    # stderr, so that whatever the native libraries print cannot corrupt it.
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    inp = sys.stdin.buffer
    width, height = int(argv[0]), int(argv[1])
    try:
        scene = _Scene(width, height)
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        _send(out, {"ready": False, "error": f"{type(exc).__name__}: {exc}"})
        return 1
    import open3d

    _send(out, {"ready": True, "open3d": open3d.__version__})
    while True:
        msg = _recv(inp)
        if msg is None or msg.get("op") == "quit":
            return 0
        try:
            if msg.get("op") == "render":
                reply = {"ok": True, "image": scene.render(msg)}
            elif msg.get("op") == "ping":
                reply = {"ok": True}
            else:
                reply = {"ok": False, "error": f"unknown request {msg.get('op')!r}"}
        except Exception as exc:  # noqa: BLE001 - reported to the parent
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        _send(out, reply)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
