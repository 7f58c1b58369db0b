"""Tests of the bas-relief pipeline (Weyrich et al. 2007) and its Poisson solver."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import binary_erosion, gaussian_filter

from conftest import grid, icosphere, shared_mesh
from spectral_relief.basrelief import BasReliefParams, bas_relief, bas_relief_from_depth
from spectral_relief.basrelief.gradients import compress_magnitude, edge_gradients
from spectral_relief.basrelief.poisson import poisson_matrix, poisson_solve
from spectral_relief.errors import ParameterError

EXACT = dict(alpha=0.0, silhouette=np.inf, height=1.0, width=None, solver_tol=1e-12)


def _disc(n, radius=0.4):
    yy, xx = np.mgrid[:n, :n] / (n - 1)
    r2 = ((xx - 0.5) ** 2 + (yy - 0.5) ** 2) / radius**2
    return xx, yy, r2


def test_compress_magnitude():
    x = np.array([0.0, 0.5, 1.0, 10.0])
    assert np.array_equal(compress_magnitude(x, 0.0), x)
    assert np.allclose(compress_magnitude(x, 2.0), np.log(1 + 2 * x) / 2)
    # alpha -> 0 tends to the identity
    assert np.allclose(compress_magnitude(x, 1e-9), x, rtol=1e-8)


def test_poisson_matrix_against_dense_loop():
    rng = np.random.default_rng(0)
    m = rng.random((9, 11)) < 0.75
    A = poisson_matrix(m).toarray()
    H, W = m.shape
    idx = -np.ones((H, W), int)
    idx[m] = np.arange(m.sum())
    D = np.zeros_like(A)
    for i in range(H):
        for j in range(W):
            if not m[i, j]:
                continue
            for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
                if 0 <= a < H and 0 <= b < W:
                    D[idx[i, j], idx[i, j]] += 1
                    if m[a, b]:
                        D[idx[i, j], idx[a, b]] -= 1
    assert np.array_equal(A, D)


@pytest.mark.parametrize("method", ["multigrid", "direct"])
def test_poisson_solve_matches_spsolve(method):
    rng = np.random.default_rng(1)
    n = 160
    _, _, r2 = _disc(n, 0.45)
    m = r2 < 1
    m[70:73, :] = False          # a cut into two parts
    m[rng.random(m.shape) < 0.01] = False  # pinholes
    m[:4, :] = True              # touches the image border (free boundary)
    b = rng.standard_normal(m.shape)
    h, info = poisson_solve(m, b, method=method, tol=1e-11)
    ref = spla.spsolve(poisson_matrix(m).tocsc(), b[m])
    assert np.abs(h[m] - ref).max() <= 1e-8 * np.abs(ref).max()
    assert np.all(h[~m] == 0)
    if method == "multigrid":
        assert info["iterations"] < 40


@settings(max_examples=25, deadline=None)
@given(st.integers(4, 40), st.integers(4, 40), st.floats(0.3, 0.95), st.integers(0, 2**31 - 1))
def test_poisson_solve_random_masks(H, W, density, seed):
    """Property: on any mask with background, multigrid-CG agrees with a direct solve."""
    rng = np.random.default_rng(seed)
    m = rng.random((H, W)) < density
    if m.all() or not m.any():
        m.flat[rng.integers(m.size)] = not m.all()
    b = rng.standard_normal((H, W))
    h, _ = poisson_solve(m, b, tol=1e-12)
    if m.all():
        return
    ref = spla.spsolve(poisson_matrix(m).tocsc(), b[m])
    assert np.abs(h[m] - ref).max() <= 1e-8 * max(np.abs(ref).max(), 1.0)


def test_round_trip_masked_exact():
    """Smooth depth, no silhouettes, alpha -> 0: the input comes back up to constant and scale."""
    n = 200
    xx, yy, r2 = _disc(n)
    mask = r2 < 1
    # Constant on the outline (a smooth bump inside), so holding the
    # background at 0 loses nothing.
    bump = np.where(r2 < 0.8, np.exp(-1 / np.clip(0.8 - r2, 1e-12, None)), 0.0)
    bump *= 1 + 0.3 * np.sin(9 * xx) * np.cos(5 * yy)
    depth = np.where(mask, 7.0 - bump, np.inf)
    for alpha in (0.0, 1e-9):
        res = bas_relief_from_depth(depth, params=BasReliefParams(**{**EXACT, "alpha": alpha}),
                                    pixel_size=1.0 / (n - 1))
        ref = bump / bump.max()
        err = np.abs(res.height - ref)[mask].max()
        assert err <= 1e-6, err
        assert res.metrics["silhouette_fraction"] == 0.0
        assert res.metrics["normal_deviation_mean_deg"] < 1e-3


def test_round_trip_full_image_neumann():
    n = 128
    xx, yy, _ = _disc(n)
    depth = 3 + np.sin(3 * xx) * np.cos(2 * yy) + 0.1 * xx
    res = bas_relief_from_depth(depth, params=BasReliefParams(**EXACT), pixel_size=1 / (n - 1))
    h = -depth
    ref = (h - h.min()) / np.ptp(h)
    assert np.abs(res.height - ref).max() <= 1e-6
    assert res.metrics["solver"] == "dct"


@pytest.mark.parametrize("slope", [0.7, -0.7])
def test_compression_keeps_directions_of_planes(slope):
    """A tilted plane stays a plane with the same gradient direction (Neumann case)."""
    n = 64
    yy, xx = np.mgrid[:n, :n].astype(float)
    depth = slope * (0.6 * xx + 0.8 * yy)
    p = BasReliefParams(alpha=5.0, silhouette=np.inf, height=1.0, width=None)
    res = bas_relief_from_depth(depth, params=p)
    gx, gy, _, _ = edge_gradients(res.height, np.ones((n, n), bool))
    assert np.isfinite(res.height).all()
    # Constant gradient: the relief is a plane, direction (-0.6, -0.8) * sign.
    assert np.ptp(gx) < 1e-9 and np.ptp(gy) < 1e-9
    d = np.array([gx.mean(), gy.mean()])
    d /= np.linalg.norm(d)
    assert np.allclose(d, -np.sign(slope) * np.array([0.6, 0.8]), atol=1e-9)


def _occluder_scene():
    """A rippled background plane and a rippled sphere floating in front of it."""
    Vb, Fb = grid(129, 129, size=2.0)
    Vb[:, :2] -= 1.0
    Vb[:, 2] = 0.01 * np.sin(8 * np.pi * Vb[:, 0]) * np.sin(8 * np.pi * Vb[:, 1])
    Vs, Fs = icosphere(5, radius=0.4)
    ripple = 1 + 0.03 * np.sin(12 * np.arctan2(Vs[:, 1], Vs[:, 0])) * np.sin(8 * Vs[:, 2])
    Vs = Vs * ripple[:, None]
    Vs[:, 2] += 0.6
    return np.vstack([Vb, Vs]), np.vstack([Fb, Fs + len(Vb)]), len(Fb)


def _highpass(h, region, sigma=6.0):
    w = region.astype(float)
    return h - gaussian_filter(h * w, sigma) / np.maximum(gaussian_filter(w, sigma), 1e-9)


def test_occluder_scene_silhouette_and_detail():
    V, F, n_bg = _occluder_scene()
    T = 5.0
    p = BasReliefParams(resolution=256, height=3.0, width=60.0, alpha=4.0, silhouette=T)
    res = bas_relief(V, F, params=p)
    dm = res.depth_map
    out, hin = res.height, dm.height()
    # Height range within the request.
    assert out.min() >= 0 and out.max() <= 3.0 + 1e-9 and np.ptp(out) == pytest.approx(3.0)
    # The jump at the occluder's outline, in slope units of the solve, is at
    # most the threshold (it was about 90 in the input).
    front = dm.triangle_ids >= n_bg
    ex, ey = front[:, 1:] != front[:, :-1], front[1:] != front[:-1]
    jump_out = max(np.abs(np.diff(out, axis=1))[ex].max(),
                   np.abs(np.diff(out, axis=0))[ey].max()) / res.metrics["height_scale"]
    jump_in = max(np.abs(np.diff(hin, axis=1))[ex].max(),
                  np.abs(np.diff(hin, axis=0))[ey].max()) / dm.pixel_size
    assert jump_in > 10 * T
    assert jump_out <= T
    assert res.metrics["silhouette_fraction"] > 0
    # Detail inside both objects: the ripples of the output correlate with
    # the input's, away from the outlines.
    for region in (front, dm.mask & ~front):
        core = binary_erosion(region, iterations=12)
        assert core.sum() > 2000
        c = np.corrcoef(_highpass(out, region)[core], _highpass(hin, region)[core])[0, 1]
        assert c > 0.75, c
    # Compression: output depth range (pixels) far below the input's.
    assert res.metrics["range_ratio"] < 0.2


def test_detail_enhancement_increases_high_frequencies():
    V, F, n_bg = _occluder_scene()
    base = BasReliefParams(resolution=128, height=3.0, alpha=4.0)
    r0 = bas_relief(V, F, params=base)
    r1 = bas_relief(V, F, params=BasReliefParams(resolution=128, height=3.0, alpha=4.0,
                                                 detail_strength=2.0, detail_radius=3.0))
    region = r0.depth_map.mask & (r0.depth_map.triangle_ids < n_bg)
    core = binary_erosion(region, iterations=8)
    e0 = _highpass(r0.height, region, 3.0)[core].std()
    e1 = _highpass(r1.height, region, 3.0)[core].std()
    assert e1 > 1.3 * e0


def test_bad_parameters():
    with pytest.raises(ParameterError):
        BasReliefParams(alpha=-1)
    with pytest.raises(ParameterError):
        BasReliefParams(height=0)
    with pytest.raises(ParameterError):
        BasReliefParams(solver="magic")
    with pytest.raises(ParameterError):
        bas_relief_from_depth(np.full((4, 4), np.inf))
    with pytest.raises(ParameterError):
        bas_relief_from_depth(np.zeros((4, 4)), np.ones((3, 3), bool))


@pytest.mark.meshes
@pytest.mark.parametrize("name,view,up", [("stanford-bunny.obj", "front", None),
                                          ("horse.ply", "right", (0.0, 0.0, 1.0))])
def test_shared_meshes_give_watertight_solids_and_png(tmp_path, name, view, up):
    import pymeshlab

    from spectral_relief.geometry.heightfield import heightfield_mesh, read_png16, write_png16
    from spectral_relief.meshio.io import load

    mesh = load(shared_mesh(name))
    p = BasReliefParams(resolution=1024, view=view, up=up, height=5.0, width=100.0)
    res = bas_relief(mesh.V, mesh.F, params=p)
    assert max(res.height.shape) == 1024
    assert np.ptp(res.height) == pytest.approx(5.0)
    assert 0.0 < res.metrics["silhouette_fraction"] < 0.2
    V, F = heightfield_mesh(res.height, pixel_size=res.pixel_size, base=2.0)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    topo = ms.get_topological_measures()
    assert topo["boundary_edges"] == 0 and topo["is_mesh_two_manifold"]
    assert topo["non_two_manifold_vertices"] == 0 and topo["genus"] == 0
    assert topo["connected_components_number"] == 1
    assert ms.get_geometric_measures()["mesh_volume"] > 0  # outward orientation
    info = write_png16(tmp_path / "relief.png", res.height, pixel_size=res.pixel_size)
    back, meta = read_png16(tmp_path / "relief.png")
    assert meta["bit_depth"] == 16
    assert np.abs(back - res.height).max() <= info["z_scale"]


def test_cli_mesh_to_solid_and_depth_to_png(tmp_path):
    import json

    from click.testing import CliRunner

    from spectral_relief.meshops import topology
    from spectral_relief.cli.main import cli
    from spectral_relief.geometry.heightfield import read_png16
    from spectral_relief.meshio.io import load, save

    V, F = icosphere(3)
    save((V * [1.0, 0.7, 0.5], F), tmp_path / "blob.ply")
    runner = CliRunner()
    r = runner.invoke(cli, ["basrelief", str(tmp_path / "blob.ply"), "-o", str(tmp_path / "r.stl"),
                            "--resolution", "64", "--base", "2", "--height", "4", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["mesh"]["watertight"] and rep["image"]["height_mm"] == pytest.approx(4.0)
    m = load(tmp_path / "r.stl")
    assert topology.boundary_edge_count(m.F) == 0
    assert np.ptp(m.V[:, 2]) == pytest.approx(6.0, rel=1e-6)  # 4 mm relief + 2 mm plate
    # A depth image from elsewhere: .npy distances with inf background.
    n = 80
    _, _, r2 = _disc(n)
    depth = np.where(r2 < 1, 5 - np.sqrt(np.clip(1.2 - r2, 0, None)), np.inf)
    np.save(tmp_path / "d.npy", depth)
    out = tmp_path / "d.png"
    r = runner.invoke(cli, ["basrelief", "--from-depth", str(tmp_path / "d.npy"), "-o", str(out),
                            "--pixel-size", str(2.5 / n), "--width", "50", "--json"])
    assert r.exit_code == 0, r.output
    h, info = read_png16(out)
    # --width is the plate's longer side (the whole image), as for relief --width.
    assert h.shape == (n, n) and info["pixel_size"] == pytest.approx(50 / (n - 1))
    assert h.max() == pytest.approx(5.0, abs=1e-3)
    # The dome's top is the highest point.
    assert np.unravel_index(np.argmax(h), h.shape) in {(39, 39), (39, 40), (40, 39), (40, 40)}
    # Bad usage is one line and exit code 1 through main().
    from spectral_relief.cli.main import main

    assert main(["basrelief", "-o", str(tmp_path / "x.png")]) == 2


def test_cli_render_writes_a_raking_light_view(tmp_path):
    from PIL import Image

    from spectral_relief.cli.main import main
    from spectral_relief.meshio.io import save

    V, F = icosphere(3)
    save((V * [1.0, 0.7, 0.5], F), tmp_path / "blob.ply")
    png = tmp_path / "view.png"
    assert main(["basrelief", str(tmp_path / "blob.ply"), "-o", str(tmp_path / "r.png"),
                 "--resolution", "64", "--render", str(png)]) == 0
    img = np.asarray(Image.open(png).convert("L"), dtype=float)
    assert img.std() > 5  # shading, not a blank image
