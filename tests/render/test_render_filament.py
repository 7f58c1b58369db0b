"""The Filament path (open3d's rasteriser in a worker process, lighting baked per
vertex): kept for comparison in tools/bench render.  Skips where Mesa's
Vulkan driver is absent (tools/setup no longer installs it)."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from conftest import grid, icosphere
from spectral_relief import render as R
from spectral_relief.errors import RenderError

SIZE = (160, 120)


def foreground(img, background=(255, 255, 255)):
    return (img != np.asarray(background, dtype=np.uint8)).any(axis=2)


@pytest.fixture(scope="module")
def renderer():
    r = R.FilamentRenderer(timeout=60)
    try:
        r.render_colors(*icosphere(0), np.ones((12, 3)), R.fit_camera(icosphere(0)[0], size=SIZE))
    except RenderError as exc:  # pragma: no cover - a machine without the drivers
        pytest.skip(f"Filament unavailable here: {exc}")
    yield r
    r.close()


def test_filament_matches_the_ray_cast_silhouette(renderer):
    V, F = icosphere(2)
    img = renderer.render_mesh(V, F, view="iso", size=SIZE, light="studio")
    mask = R.silhouette_mask(V, F, R.fit_camera(V, view="iso", size=SIZE))
    assert (foreground(img) & mask).sum() / max((foreground(img) | mask).sum(), 1) >= 0.97


def test_shadow_is_cast_by_an_occluder():
    # a tall block on a plane, light from +x at 20 degrees: plane vertices on -x
    # side of the block are in its shadow, the others are lit
    Vp, Fp = grid(21, 21, size=2.0)
    Vp[:, :2] -= 1.0
    Vb, Fb = icosphere(2, radius=0.3)
    Vb[:, 2] = Vb[:, 2] * 2 + 0.6
    V = np.vstack([Vp, Vb])
    F = np.vstack([Fp, Fb + len(Vp)])
    cam = R.fit_camera(V, view="z", size=SIZE)
    s = R.vertex_shading(V, F, cam, "raking:20:0")  # azimuth 0: from image right (+x)
    on_plane = np.arange(len(Vp))
    behind = on_plane[(Vp[:, 0] < -0.5) & (Vp[:, 0] > -0.9) & (np.abs(Vp[:, 1]) < 0.1)]
    front = on_plane[(Vp[:, 0] > 0.5) & (np.abs(Vp[:, 1]) < 0.1)]
    assert behind.size and front.size
    assert s[behind].max() < s[front].min()


# ------------------------------------------------------------------ worker robustness

def test_worker_crash_is_recovered(renderer):
    V, F = icosphere(2)
    a = renderer.render_mesh(V, F, size=SIZE)
    pid = renderer.pid
    assert pid is not None and pid != os.getpid()
    os.kill(pid, signal.SIGKILL)
    b = renderer.render_mesh(V, F, size=SIZE)  # restarted transparently
    assert renderer.pid != pid
    assert np.array_equal(a, b)


def test_hung_worker_times_out_and_restarts():
    V, F = icosphere(1)
    with R.FilamentRenderer(timeout=3) as r:
        r.render_mesh(V, F, size=(64, 48))
        pid = r.pid
        os.kill(pid, signal.SIGSTOP)  # a hang: the worker never answers
        try:
            img = r.render_mesh(V, F, size=(64, 48))
        finally:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        assert r.pid != pid and r.stats["failures"] == 1
        assert foreground(img).any()


def test_unavailable_renderer_raises_one_line_error(monkeypatch):
    # no Vulkan driver: open3d's Filament aborts the worker at start
    monkeypatch.setenv("VK_ICD_FILENAMES", "/nonexistent/icd.json")
    with R.FilamentRenderer(timeout=20, start_timeout=60) as r:
        with pytest.raises(RenderError) as info:
            r.render_mesh(*icosphere(0), size=(32, 32))
    assert "\n" not in str(info.value).strip()


def test_size_change_restarts_worker(renderer):
    V, F = icosphere(1)
    starts = renderer.stats["starts"]
    img = renderer.render_mesh(V, F, size=(100, 80))
    assert img.shape == (80, 100, 3)
    renderer.render_mesh(V, F, size=SIZE)
    assert renderer.stats["starts"] == starts + 2
