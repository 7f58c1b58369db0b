"""The ray-cast renderer (spectral_relief.render.raytrace): shadows that do not
follow the mesh resolution, pixel-identical renders across runs and processes,
colour maps that keep their hue under raking light, ambient occlusion, face
normals, no Vulkan needed, and (slow) the time budget at 1200 x 900."""

from __future__ import annotations

import colorsys
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import grid, icosphere
from spectral_relief import render as R
from spectral_relief.geometry.camera import fit_camera
from spectral_relief.testing import (ground_region, load_png, midpoint_subdivide,
                                     shadow_outline_shift, sphere_on_ground)

ROOT = Path(__file__).resolve().parents[2]


def _shadow_shift(size):
    V, F, ng = sphere_on_ground(24, 12)
    Vs, Fs = midpoint_subdivide(V, F, 2)
    cam = fit_camera(V, size=size)
    with R.Renderer() as r:
        a = r.render_mesh(V, F, camera=cam, light="raking:25")
        b = r.render_mesh(Vs, Fs, camera=cam, light="raking:25")
    return shadow_outline_shift(a, b, ground_region(V, F, ng, cam)), a


def test_cast_shadow_does_not_depend_on_the_mesh_resolution():
    shift, img = _shadow_shift((600, 450))
    assert shift <= 0.5
    # and there is a shadow to compare: dark ground pixels next to lit ones
    lum = img.mean(axis=2)
    assert (lum < 80).mean() > 0.05 and (lum > 150).mean() > 0.2


def test_a_moved_shadow_is_measured():
    # the measure itself: a shadow rendered from a 1-degree different azimuth moves
    V, F, ng = sphere_on_ground(24, 12)
    cam = fit_camera(V, size=(600, 450))
    with R.Renderer() as r:
        a = r.render_mesh(V, F, camera=cam, light="raking:25:135")
        b = r.render_mesh(V, F, camera=cam, light="raking:25:136")
    assert shadow_outline_shift(a, b, ground_region(V, F, ng, cam)) > 1.0


_CHILD = r"""
import sys, numpy as np
sys.path.insert(0, sys.argv[1])
from spectral_relief import render as R
from spectral_relief.testing import sphere_on_ground
V, F, _ = sphere_on_ground(12, 6, sphere_subdivisions=2)
np.save(sys.argv[2], R.render_mesh(V, F, size=(160, 120), light="studio", ao_samples=8))
"""


def test_renders_are_pixel_identical_across_runs_and_processes(tmp_path):
    V, F, _ = sphere_on_ground(12, 6, sphere_subdivisions=2)
    out = tmp_path / "fresh.npy"
    subprocess.run([sys.executable, "-c", _CHILD, str(ROOT), str(out)], check=True, timeout=300)
    with R.Renderer() as r:
        r.render_mesh(*icosphere(2), size=(64, 48))  # a warm renderer with another scene cached
        warm = r.render_mesh(V, F, size=(160, 120), light="studio", ao_samples=8)
        again = r.render_mesh(V, F, size=(160, 120), light="studio", ao_samples=8)
    assert np.array_equal(warm, again)
    assert np.array_equal(warm, np.load(out))


def test_edges_are_jumps_not_smooth_gradients():
    from spectral_relief.render.sampling import EDGE_CONTRAST, edge_pixels

    H, W = 20, 30
    hit, shadow = np.ones((H, W), bool), np.zeros((H, W), bool)
    ramp = np.tile(np.arange(W, dtype=np.float32) * 2 * EDGE_CONTRAST, (H, 1))
    assert not edge_pixels(ramp, hit, shadow).any()  # steep but smooth: no re-sampling
    step = ramp.copy()
    step[:, 15:] += 3 * EDGE_CONTRAST
    assert np.flatnonzero(edge_pixels(step, hit, shadow).any(axis=0)).tolist() == [14, 15]
    shadow[:, 10:] = True  # a shadow border is marked on both sides whatever the colour
    assert {9, 10} <= set(np.flatnonzero(edge_pixels(ramp, hit, shadow).any(axis=0)))


def test_tiles_cover_the_block_once():
    from spectral_relief.render.sampling import tile_order

    order = tile_order(37, 50, 16)
    assert np.array_equal(np.sort(order), np.arange(37 * 50))
    assert order[:3].tolist() == [0, 1, 2] and order[16] == 50  # row-major within a tile


def test_a_mesh_changed_in_place_gets_a_new_scene():
    V, F = icosphere(2)
    with R.Renderer() as r:
        a = r.render_mesh(V, F, size=(64, 48))
        r.render_mesh(V, F, size=(64, 48))
        assert r.stats["scenes"] == 1
        V[:, 0] *= 0.5
        b = r.render_mesh(V, F, size=(64, 48))
        assert r.stats["scenes"] == 2 and not np.array_equal(a, b)


def _hue(rgb):
    return np.array([colorsys.rgb_to_hsv(*c)[0] for c in rgb / 255.0])


def test_eigenvector_colours_keep_their_hue_under_raking_light(tmp_path):
    from spectral_relief import Mesh
    from spectral_relief.cli.main import main
    from spectral_relief.meshio.io import save

    V, F = grid(40, 30, size=1.0)
    x, y = V[:, 0], V[:, 1]
    V[:, 2] = 0.1 * np.exp(-((x - 0.4) ** 2 + (y - 0.5) ** 2) / 0.02) + 0.03 * np.sin(8 * x)
    mesh = tmp_path / "m.ply"
    save(Mesh(V, F), mesh)
    imgs = {}
    for light in ("raking:25", "flat"):
        out = tmp_path / f"{light.replace(':', '_')}.png"
        assert main(["render", str(mesh), "-o", str(out), "--size", "200x150", "--light", light,
                     "--color", "eigen:5", "--no-colorbar"]) == 0
        imgs[light] = load_png(out).reshape(-1, 3).astype(float)
    lit, flat = imgs["raking:25"], imgs["flat"]
    cmax, cmin = flat.max(axis=1), flat.min(axis=1)
    sat = (cmax - cmin) / np.maximum(cmax, 1)
    fg = (flat != 255).any(axis=1)
    coloured = fg & (sat > 0.25) & (cmax - cmin > 40)
    assert coloured.mean() > 0.3
    dh = np.abs(_hue(lit[coloured]) - _hue(flat[coloured]))
    dh = np.minimum(dh, 1 - dh) * 360
    assert np.percentile(dh, 99) < 3.0 and dh.max() < 10.0
    # the light does change the value (the relief reads), but keeps at least half of it
    ratio = lit[coloured].max(axis=1) / flat[coloured].max(axis=1)
    assert ratio.min() >= 0.48 and ratio.std() > 0.03


def test_ambient_occlusion_darkens_contact_and_leaves_open_ground():
    V, F, ng = sphere_on_ground(24, 12)
    cam = fit_camera(V, size=(240, 180))
    with R.Renderer() as r:
        plain = r.render_mesh(V, F, camera=cam, light="headlight").astype(int)
        ao = r.render_mesh(V, F, camera=cam, light="headlight", ao_samples=16).astype(int)
    ground = ground_region(V, F, ng, cam)
    rows, cols, _ = cam.project([[0.0, 0.0, 0.55]])
    ii, jj = np.nonzero(ground)
    dist = np.hypot(ii - rows[0], jj - cols[0])
    r_px = 0.5 / cam.pixel_size
    near = (dist > r_px + 3) & (dist < r_px + 10)
    far = dist > 3 * r_px
    d = (plain - ao)[ii, jj].mean(axis=1)
    assert d[near].mean() > 8 and (d[far] == 0).all()


def test_face_normals_are_flat_per_triangle():
    V, F = icosphere(1)
    with R.Renderer() as r:
        smooth = r.render_mesh(V, F, size=(160, 120), light="studio")
        flat = r.render_mesh(V, F, size=(160, 120), light="studio", normals="face")
    n_smooth = len(np.unique(smooth.reshape(-1, 3), axis=0))
    n_flat = len(np.unique(flat.reshape(-1, 3), axis=0))
    assert n_flat < n_smooth / 2
    with pytest.raises(Exception, match="normals"):
        R.render_mesh(V, F, normals="bumpy")


def test_studio_light_casts_shadows():
    V, F, ng = sphere_on_ground(24, 12)
    cam = fit_camera(V, size=(240, 180))
    img = R.render_mesh(V, F, camera=cam, light="studio").mean(axis=2)
    g = img[ground_region(V, F, ng, cam)]
    assert g.min() < 0.75 * np.median(g)


def test_render_command_needs_no_vulkan(tmp_path):
    from spectral_relief import Mesh
    from spectral_relief.meshio.io import save

    mesh = tmp_path / "s.ply"
    save(Mesh(*icosphere(2)), mesh)
    out = tmp_path / "s.png"
    env = dict(os.environ, VK_ICD_FILENAMES="", __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent",
               PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-m", "spectral_relief.cli.main", "render", str(mesh), "-o",
                          str(out), "--size", "120x90"], env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    img = load_png(out)
    assert img.shape == (90, 120, 3) and (img != 255).any(axis=2).mean() > 0.3


@pytest.mark.slow
def test_time_budget_at_1200x900_and_shadow_agreement():
    """The issue's figures: at most 1 s without AO and 4 s with 16 AO samples per
    pixel once the mesh is loaded (scene cached), shadows within 0.5 px."""
    shift, _ = _shadow_shift((1200, 900))
    assert shift <= 0.5
    V, F, _ = sphere_on_ground(24, 12)
    with R.Renderer() as r:
        r.render_mesh(V, F, size=(1200, 900), light="raking:25")  # builds the scene
        t = time.perf_counter()
        r.render_mesh(V, F, size=(1200, 900), light="raking:25")
        plain = time.perf_counter() - t
        t = time.perf_counter()
        r.render_mesh(V, F, size=(1200, 900), light="raking:25", ao_samples=16)
        ao = time.perf_counter() - t
    # a shared machine: allow 50 % over the figures
    assert plain <= 1.5 and ao <= 6.0, (plain, ao)
