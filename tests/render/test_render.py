"""Rendering: ray-cast renders checked against silhouettes, repeatability,
reference images, colour maps, sheets and the CLI (the renderer's own
properties, shadows, hue, AO, are in test_raytrace.py; Filament in
test_render_filament.py).

Reference images live in tests/reference_images/; rewrite them with
SPECTRAL_RELIEF_REGEN_IMAGES=1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import grid, icosphere, shared_mesh
from spectral_relief import render as R
from spectral_relief.render.colormap import apply_cmap, colorbar_panel, scalar_range
from spectral_relief.errors import ParameterError
from spectral_relief.testing import check_reference_image, load_png

REF = Path(__file__).parent / "reference_images"
SIZE = (160, 120)


@pytest.fixture(scope="module")
def renderer():
    with R.Renderer() as r:
        yield r


def bumpy_relief(n: int = 48):
    """A heightfield-like relief: a grid with asymmetric bumps (not mirror-symmetric,
    so a flipped image would not match its silhouette)."""
    V, F = grid(n, int(n * 0.75), size=1.0)
    V[:, 1] *= 0.75
    x, y = V[:, 0], V[:, 1]
    V[:, 2] = (0.08 * np.exp(-((x - 0.3) ** 2 + (y - 0.4) ** 2) / 0.01)
               + 0.05 * np.sin(9 * x) * np.cos(7 * y) ** 2 + 0.03 * x)
    # cut a notch so the outline is not a rectangle
    c = V[F].mean(axis=1)
    F = F[~((c[:, 0] > 0.75) & (c[:, 1] < 0.2))]
    return V, F


def foreground(img, background=(255, 255, 255)):
    return (img != np.asarray(background, dtype=np.uint8)).any(axis=2)


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


# ------------------------------------------------------------------ silhouettes

@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("view", ["z", "iso", (0.3, -1.0, 0.5)])
def test_sphere_matches_raycast_silhouette(renderer, projection, view):
    V, F = icosphere(3)
    V = V * [1.0, 0.6, 0.8] + [3.0, -1.0, 2.0]  # an ellipsoid away from the origin
    img = renderer.render_mesh(V, F, view=view, projection=projection, size=SIZE, light="studio")
    assert img.shape == (SIZE[1], SIZE[0], 3) and img.dtype == np.uint8
    fg = foreground(img)
    assert 0.05 < fg.mean() < 0.95, "image is blank or full"
    assert img[fg].std() > 5, "no shading on the object"
    mask = R.silhouette_mask(V, F, R.fit_camera(V, view=view, projection=projection, size=SIZE))
    assert iou(fg, mask) >= 0.98


def test_relief_raking_light_silhouette_and_shadows(renderer):
    V, F = bumpy_relief()
    img = renderer.render_mesh(V, F, view="z", size=SIZE, light="raking:20")
    fg = foreground(img)
    cam = R.fit_camera(V, view="z", size=SIZE)
    assert iou(fg, R.silhouette_mask(V, F, cam)) >= 0.98
    gray = img.mean(axis=2)[fg]
    # a raking light leaves dark (shadowed, facing away) and bright (facing it) parts
    assert np.percentile(gray, 5) < 90 and np.percentile(gray, 95) > 180
    shade = R.vertex_shading(V, F, cam, "raking:20")
    flat = R.vertex_shading(V, F, cam, "raking:20", normals=np.tile([0, 0, 1.0], (len(V), 1)))
    assert shade.std() > flat.std()  # relief slopes change the shading


def test_perspective_differs_from_orthographic(renderer):
    V, F = bumpy_relief(24)
    V[:, 2] *= 6
    a = foreground(renderer.render_mesh(V, F, view="iso", size=SIZE, light="flat"))
    b = foreground(renderer.render_mesh(V, F, view="iso", projection="perspective", size=SIZE,
                                        light="flat"))
    assert iou(a, b) < 0.98


# ------------------------------------------------------------------ determinism and references

def test_two_renders_are_identical(renderer):
    V, F = bumpy_relief(32)
    a = renderer.render_mesh(V, F, size=SIZE, light="raking:30")
    renderer.render_mesh(*icosphere(1), size=SIZE)  # something else in between
    b = renderer.render_mesh(V, F, size=SIZE, light="raking:30")
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 1


def test_reference_images(renderer, tmp_path):
    V, F = bumpy_relief(32)
    img = renderer.render_mesh(V, F, size=SIZE, light="raking:25")
    check_reference_image(img, REF / "relief_raking.png", diff_dir=tmp_path)
    Vs, Fs = icosphere(2)
    img = renderer.render_mesh(Vs, Fs, size=SIZE, light="studio", scalars=Vs[:, 2],
                               colorbar=True)
    check_reference_image(img, REF / "sphere_scalars.png", diff_dir=tmp_path)


def test_colors_come_out_as_given(renderer):
    V, F = grid(4, 4)
    img = renderer.render_mesh(V, F, size=SIZE, light="flat", color=(0.25, 0.5, 0.75),
                               background=(0.0, 0.0, 0.0))
    fg = foreground(img, (0, 0, 0))
    assert fg.mean() > 0.3
    assert np.allclose(np.median(img[fg], axis=0), [64, 128, 191], atol=2)
    assert (img[~fg] == 0).all()


# ------------------------------------------------------------------ eigenvector sheet

def _eigenvectors(V, F, k):
    try:
        from spectral_relief.spectral.compute import compute_basis
    except ImportError:  # pragma: no cover
        compute_basis = None
    if compute_basis is not None:
        b = compute_basis(V, F, k)
        return np.asarray(b.eigenvectors), np.asarray(b.eigenvalues)
    import scipy.sparse.linalg as sla  # pragma: no cover

    from spectral_relief.operators.laplacian import cotangent_laplacian, mass_matrix
    lam, phi = sla.eigsh(cotangent_laplacian(V, F), k, M=mass_matrix(V, F), sigma=-1e-3)
    return phi, lam


def test_eigenvector_sheet(renderer):
    V, F = icosphere(3)
    phi, lam = _eigenvectors(V, F, 5)
    panel = (120, 120)
    sheet = R.eigenvector_sheet(V, F, phi, [1, 2, 3, 4], eigenvalues=lam, size=panel,
                                renderer=renderer)
    assert sheet.shape[1] >= 4 * panel[0] and sheet.shape[0] > panel[1]
    # each panel shows both signs: blue-ish and red-ish pixels
    pad = 8
    for j in range(4):
        cell = sheet[pad:pad + panel[1], pad + j * (panel[0] + pad): pad + j * (panel[0] + pad) + panel[0]]
        fg = foreground(cell)
        assert fg.mean() > 0.3
        px = cell[fg].astype(int)
        assert ((px[:, 2] - px[:, 0]) > 40).any() and ((px[:, 0] - px[:, 2]) > 40).any()
        mask = R.silhouette_mask(V, F, R.fit_camera(V, size=panel))
        assert iou(fg, mask) >= 0.98
    # labels under the panels: dark text pixels
    labels = sheet[pad + panel[1]:, :]
    assert (labels.mean(axis=2) < 100).sum() > 20


def test_eigenvector_sheet_rejects_bad_indices(renderer):
    V, F = icosphere(1)
    with pytest.raises(ParameterError, match="out of range"):
        R.eigenvector_sheet(V, F, np.zeros((len(V), 3)), [0, 5], renderer=renderer)


# ------------------------------------------------------------------ parameters, colour maps, sheets

def test_bad_parameters(renderer):
    V, F = icosphere(1)
    with pytest.raises(ParameterError, match="unknown view"):
        renderer.render_mesh(V, F, view="sideways")
    with pytest.raises(ParameterError, match="light"):
        renderer.render_mesh(V, F, light="disco")
    with pytest.raises(ParameterError, match="elevation"):
        R.parse_light("raking:95")
    with pytest.raises(ParameterError, match="scalars"):
        renderer.render_mesh(V, F, scalars=np.zeros(3))
    with pytest.raises(ParameterError, match="size"):
        renderer.render_mesh(V, F, size=(4, 4))
    with pytest.raises(ParameterError, match="at most one"):
        renderer.render_mesh(V, F, color=(1, 0, 0), scalars=V[:, 0])


def test_parse_light():
    assert R.parse_light("raking:30").elevation == 30
    assert R.parse_light("raking:30:90").azimuth == 90
    assert R.parse_light("raking").elevation == 25
    assert R.parse_light("none").kind == "flat"


def test_fit_camera_frames_the_object():
    V, F = icosphere(2)
    for proj in ("orthographic", "perspective"):
        cam = R.fit_camera(V, size=(200, 100), projection=proj, margin=0.0)
        m = R.silhouette_mask(V, F, cam)
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        # the limiting side (height) is filled edge to edge, and centred
        assert rows.min() <= 1 and rows.max() >= 98
        assert abs((cols.min() + cols.max()) / 2 - 99.5) <= 1.5


def test_up_vector_rotates_the_image():
    V, F = grid(10, 3, size=1.0)  # long in x, short in y
    V[:, 1] *= 0.2
    tall = R.silhouette_mask(V, F, R.fit_camera(V, size=(100, 100), up=(1, 0, 0)))
    wide = R.silhouette_mask(V, F, R.fit_camera(V, size=(100, 100)))
    assert tall.any(axis=1).sum() > 3 * tall.any(axis=0).sum()
    assert wide.any(axis=0).sum() > 3 * wide.any(axis=1).sum()
    with pytest.raises(ParameterError, match="up"):
        R.fit_camera(V, view="z", up=(0, 0, 1))


def test_colormap():
    c = apply_cmap(np.array([0.0, 0.5, 1.0, np.nan]), cmap="viridis")
    assert np.allclose(c[0], [0.267, 0.005, 0.329]) and np.allclose(c[2], [0.993, 0.906, 0.144])
    assert np.allclose(c[3], 0.5)
    assert np.allclose(apply_cmap(np.array([0.0]), cmap="coolwarm", vmin=-1, vmax=1), 0.865)
    assert scalar_range(np.array([-1.0, 3.0]), symmetric=True) == (-3.0, 3.0)
    assert scalar_range(np.array([2.0, 2.0])) == (1.5, 2.5)
    with pytest.raises(ParameterError):
        apply_cmap(np.zeros(2), cmap="jet")
    bar = colorbar_panel(200, vmin=-1, vmax=1, cmap="coolwarm", width=70, label="a long label")
    assert bar.shape == (200, 70, 3)
    assert bar[30:170, 10, 2].max() > 150 and bar[30:170, 10, 0].max() > 150  # blue and red


def test_render_sheet_layout():
    a = np.zeros((40, 60, 3), np.uint8)
    b = np.full((30, 50, 3), 128, np.uint8)
    s = R.render_sheet([a, b, a], ["a", "b", "c"], columns=2, pad=4)
    assert s.shape[1] == 2 * 60 + 3 * 4
    assert s.shape[0] > 2 * 40 + 3 * 4
    assert (s[4:44, 4:64] == 0).all()
    with pytest.raises(ParameterError):
        R.render_sheet([a], ["x", "y"])


def test_save_png_roundtrip(tmp_path):
    img = (np.arange(40 * 30 * 3) % 251).astype(np.uint8).reshape(30, 40, 3)
    p = R.save_png(img, tmp_path / "sub" / "x.png")
    assert np.array_equal(load_png(p), img)
    assert not [q for q in p.parent.iterdir() if q.name.endswith(".tmp")]
    with pytest.raises(ParameterError):
        R.save_png(img.astype(float), tmp_path / "y.png")


def test_mean_curvature_of_a_sphere_is_one_over_radius():
    V, F = icosphere(4, radius=2.0)
    H = R.mean_curvature(V, F)
    assert np.allclose(H, 0.5, rtol=0.02)


def test_distance_to_mesh():
    V, F = icosphere(3)
    d = R.distance_to_mesh(V * 1.1, V, F)
    assert np.allclose(d, 0.1, atol=0.01)


def test_module_render_mesh_uses_a_shared_renderer():
    V, F = icosphere(1)
    try:
        img = R.render_mesh(V, F, size=(64, 48))
        assert R.shared_renderer() is R.shared_renderer()
        assert R.shared_renderer().stats["renders"] >= 1
        assert foreground(img).any()
    finally:
        R.shared_renderer().close()


# ------------------------------------------------------------------ CLI

def test_cli_render_and_sheet(tmp_path):
    from spectral_relief import Mesh
    from spectral_relief.cli.main import main
    from spectral_relief.meshio.io import save

    V, F = bumpy_relief(24)
    mesh = tmp_path / "relief.ply"
    save(Mesh(V, F), mesh)
    out = tmp_path / "r.png"
    try:
        assert main(["render", str(mesh), "-o", str(out), "--size", "120x90",
                     "--light", "raking:20", "--color", "depth"]) == 0
        img = load_png(out)
        assert img.shape == (90, 120, 3) and foreground(img).mean() > 0.2
        out2 = tmp_path / "s.png"
        assert main(["render", str(mesh), "-o", str(out2), "--size", "80x60",
                     "--sheet", "z,x,iso", "--color", "eigen:2", "--light", "headlight"]) == 0
        assert load_png(out2).shape[1] >= 3 * 80
        assert main(["render", str(mesh), "-o", str(out), "--size", "80x60",
                     "--color", "curvature", "--up", "1,0,0"]) == 0
        assert main(["render", str(mesh), "-o", str(out), "--light", "disco"]) == 2
        assert main(["render", str(mesh), "-o", str(out), "--color", "eigen:x"]) == 2
    finally:
        R.shared_renderer().close()


def test_cli_view_without_display(tmp_path, monkeypatch, capsys):
    from spectral_relief.cli.main import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(tmp_path / "m.ply")]) == 1
    err = capsys.readouterr().err.strip()
    assert "no display" in err and len(err.splitlines()) == 1


# ------------------------------------------------------------------ real meshes

@pytest.mark.meshes
def test_bunny_render_matches_silhouette(renderer):
    from spectral_relief.meshio.io import load

    m = load(shared_mesh("stanford-bunny.obj"))
    # one ray per pixel: the silhouette is the camera's, without anti-aliased fringes
    img = renderer.render_mesh(m.V, m.F, size=SIZE, light="raking:25", supersample=1)
    mask = R.silhouette_mask(m.V, m.F, R.fit_camera(m.V, size=SIZE))
    assert iou(foreground(img), mask) >= 0.98
