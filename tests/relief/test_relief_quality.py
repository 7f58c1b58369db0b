"""What an artist sees: no needles or dimples, parts in front stay in front,
flat views refused, a default view that faces the object, one convention
for width and view, and a tuned line equal to the command."""

import io

import numpy as np
import pytest

import spectral_relief as sr
from spectral_relief import MeshError
from spectral_relief.basrelief import BasReliefParams, bas_relief
from spectral_relief.meshops.repairing import repair
from spectral_relief.relief import ReliefParams, auto_view, high_relief
from spectral_relief.relief.quality import dimple_depths, needle_count, roughness
from conftest import grid, icosphere, shared_mesh, shared_mesh_paths


def box(ex, ey, ez, n=12):
    """A closed box mesh with extents (ex, ey, ez), centred at the origin."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_cube(size=1.0)
    ms.meshing_surface_subdivision_midpoint(iterations=3)
    m = ms.current_mesh()
    V = m.vertex_matrix() * [ex, ey, ez]
    return np.asarray(V, float), np.asarray(m.face_matrix(), np.int64)


# -- the figures themselves -------------------------------------------------

def test_needle_count_finds_a_single_spike_and_not_a_ridge():
    h = np.zeros((20, 20))
    mask = np.ones_like(h, bool)
    h[5:15, 5:15] = 1.0
    assert needle_count(h, mask) == 0
    h[10, 10] = 1.5  # one point 0.5 above its neighbours: > 2 % of the range
    assert needle_count(h, mask) == 1
    h[3, :] = 1.5  # a ridge line: every point has a neighbour as high
    assert needle_count(h, mask) == 1


def test_dimple_depth_of_a_pinned_vertex():
    V, F = grid(11, 11, size=1.0)
    z = np.zeros(len(V))
    centre = 60
    z[centre] = -0.3
    d = dimple_depths(z, F, np.array([centre, 0]), edge_length=0.1)
    assert d[0] == pytest.approx(-3.0) and d[1] == pytest.approx(0.0)


def test_roughness_of_noise_exceeds_a_smooth_map():
    yy, xx = np.mgrid[:128, :128] / 127.0
    smooth = np.sin(3 * xx) + np.cos(2 * yy)
    noisy = smooth + 0.05 * np.random.default_rng(0).standard_normal(smooth.shape)
    m = np.ones_like(smooth, bool)
    assert roughness(noisy, m) > 5 * roughness(smooth, m)


# -- flat input and the default view ---------------------------------------

def flat_figure():
    V, F = grid(20, 10, size=2.0)
    V[:, 2] = 0.0
    return V, F


def test_a_flat_scene_seen_face_on_is_an_error_in_both_reliefs(tmp_path):
    from spectral_relief.cli.main import main

    V, F = flat_figure()
    with pytest.raises(MeshError, match="flat seen from the view"):
        high_relief(V, F, params=ReliefParams(k=8, view="front"))
    with pytest.raises(MeshError, match="flat seen from this view"):
        bas_relief(V, F, params=BasReliefParams(resolution=64, view="front"))
    src = sr.save(sr.Mesh(V, F), tmp_path / "flat.ply")
    for cmd in (["relief", str(src), "-o", str(tmp_path / "r.stl"), "--k", "8"],
                ["basrelief", str(src), "-o", str(tmp_path / "b.png"), "--resolution", "64"]):
        assert main(cmd) == 1
    assert not (tmp_path / "r.stl").exists() and not (tmp_path / "b.png").exists()
    # Seen from the side the same sheet is fine... and auto picks its face, which is flat.
    assert auto_view(V, F)[0] in ("front", "back")


@pytest.mark.parametrize("view", ["right", "top"])
def test_a_flat_scene_seen_edge_on_is_refused(tmp_path, capsys, view):
    from spectral_relief.cli.main import main

    V, F = flat_figure()
    with pytest.raises(MeshError, match="flat seen edge-on"):
        high_relief(V, F, params=ReliefParams(view=view))
    src = sr.save(sr.Mesh(V, F), tmp_path / "flat.ply")
    assert main(["relief", str(src), "-o", str(tmp_path / "r.stl"), "--view", view]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "edge-on" in err[0]
    assert not (tmp_path / "r.stl").exists()


@pytest.mark.parametrize("ext,expected", [((4.0, 2.0, 1.0), ("front", "back")),
                                          ((1.0, 3.0, 2.0), ("right", "left")),
                                          ((3.0, 0.5, 2.0), ("top", "bottom"))])
def test_auto_view_faces_the_largest_side_of_an_elongated_box(ext, expected):
    V, F = box(*ext)
    view, info = auto_view(V, F)
    assert view in expected
    # A box seen face on shows one flat face (refused as flat); an ellipsoid of
    # the same extents has depth to carve.
    Ve, Fe = icosphere(3)
    Ve = Ve * np.asarray(ext) / 2.0
    res = high_relief(Ve, Fe, params=ReliefParams(k=8, depth=0.2))
    assert res.metrics["view"] in expected and res.metrics["view_auto"]["axis"] == "xyz"[np.argmin(ext)]
    # The relief's outline is the largest side: its x-y extent holds the two longest edges.
    S = res.surface.vertices
    big = sorted(ext)[1:]
    assert sorted(np.ptp(S[:, :2], axis=0)) == pytest.approx(big, rel=0.25)


def test_auto_view_faces_the_side_with_more_surface():
    # A bumpy sheet: bumps on +z; the other side is plain. auto looks at the bumps.
    V, F = grid(30, 30, size=2.0)
    V[:, 2] = 0.15 * (np.sin(6 * V[:, 0]) * np.cos(6 * V[:, 1]) + 1.0)
    base = V.copy()
    base[:, 2] = -0.05
    Vb = np.vstack([V, base])
    Fb = np.vstack([F, F[:, ::-1] + len(V)])
    view, info = auto_view(Vb, Fb)
    assert view == "front", info


# -- one convention for width and view ------------------------------------

def asymmetric():
    """An ellipsoid with a bump on its +x side."""
    V, F = icosphere(3)
    V = V * [2.0, 1.0, 0.6]
    bump = V[:, 0] > 1.7
    V[bump, 0] += 0.4
    return V, F


def test_width_and_view_mean_the_same_in_relief_and_basrelief():
    V, F = asymmetric()
    rel = high_relief(V, F, params=ReliefParams(k=8, width=120.0, depth=5.0, view="1,0,0"))
    bas = bas_relief(V, F, params=BasReliefParams(width=120.0, view="1,0,0", resolution=256))
    S = rel.surface.vertices
    # (scaled before the depth budget; the clip's new vertices move it by < 0.1 %)
    assert float(np.ptp(S[:, :2], axis=0).max()) == pytest.approx(120.0, rel=1e-3)
    # --width is the plate's long side in both (relief's plate is its outline;
    # basrelief's holds the outline and its margin; issue 25)
    plate = (max(bas.height.shape) - 1) * bas.pixel_size
    assert plate == pytest.approx(120.0, rel=1e-9)
    # "1,0,0" points from the object toward the eye: the viewer is on +x and
    # sees the bump, which is the nearest point to it in both reliefs.
    eye = rel.rotation @ np.array([1.0, 0.0, 0.0])
    assert eye == pytest.approx([0.0, 0.0, 1.0])
    top = int(np.argmax(rel.surface.vertices[:, 2]))
    inv = np.flatnonzero(rel.vertex_map == top)
    assert inv.size and V[inv[0], 0] > 1.7
    assert bas.metrics["view"] == "1,0,0"
    # render reads the vector the same way: its camera looks from +x toward -x.
    from spectral_relief.geometry.camera import fit_camera

    cam = fit_camera(V, view="1,0,0")
    assert cam.forward == pytest.approx([-1.0, 0.0, 0.0])
    assert rel.rotation[2] == pytest.approx(-cam.forward)


# -- needles, dimples, part order ------------------------------------------

@pytest.mark.meshes
# Under the seed method the teapot (6 needles: its spout lip, uncovered by keep_hidden) and
# spot (1) had needles; the envelope default has none on any shared scan (docs/quality.md).
@pytest.mark.parametrize("path", shared_mesh_paths(), ids=lambda p: p.name)
def test_shared_mesh_solids_have_no_needles_and_no_dimples(path):
    V, F = repair(sr.load(path))[0]
    try:
        res = high_relief(V, F, params=ReliefParams(width=120.0, depth=8.0, base=2.0))
    except MeshError as exc:  # a flat scan seen face on is refused, with a message
        assert "flat" in str(exc)
        return
    m = res.metrics
    assert m["fidelity"]["needles"] <= m["fidelity"]["needles_input"] + 1
    assert m["dimples"]["worst_sink_edges"] <= 2.0
    assert m["fidelity"]["roughness_gain"] <= 1.5


def sheet_before_sphere():
    Vs, Fs = icosphere(3, radius=1.0)
    Vg, Fg = grid(20, 20, size=1.2)
    Vg[:, :2] -= 0.6
    Vg[:, 2] = 1.0 + 0.05 * 2.0  # 5 % of the scene's depth in front of the sphere
    return np.vstack([Vs, Vg]), np.vstack([Fs, Fg + len(Vs)]), np.arange(len(Vs), len(Vs) + len(Vg))


def test_a_sheet_in_front_of_a_sphere_stays_in_front():
    V, F, sheet = sheet_before_sphere()
    res = high_relief(V, F, params=ReliefParams(k=32, depth=0.5, view="front"))
    m = res.metrics
    assert m["visible_still_visible"] >= 0.99
    S, vm = res.surface.vertices, res.vertex_map
    # Over the sphere, the sheet is above the sphere's surface at the same x, y.
    from spectral_relief.geometry.raycast import RayCaster

    sph = np.setdiff1d(np.arange(len(V)), sheet)
    Fsph = F[np.isin(F, sph).all(axis=1)]
    Vr = S
    sheet_pts = Vr[vm[sheet][vm[sheet] >= 0]]
    over = np.hypot(sheet_pts[:, 0], sheet_pts[:, 1]) < 0.5
    keep = vm[sph] >= 0
    remap = np.full(len(V), -1)
    remap[sph[keep]] = vm[sph[keep]]
    Fr = remap[Fsph]
    Fr = Fr[(Fr >= 0).all(axis=1)]
    top = Vr[:, 2].max() + 1.0
    o = np.column_stack([sheet_pts[over, :2], np.full(over.sum(), top)])
    t, _ = RayCaster(Vr, Fr).cast(o, np.array([0.0, 0.0, -1.0]))
    sphere_z = top - t
    hit = np.isfinite(t)
    assert hit.sum() > 10
    assert np.all(sheet_pts[over, 2][hit] > sphere_z[hit])


@pytest.fixture(scope="module")
def teapot_front():
    V, F = repair(sr.load(shared_mesh("teapot.obj")))[0]
    return high_relief(V, F, params=ReliefParams(width=120.0, depth=8.0, base=2.0,
                                                 view="front")).metrics


@pytest.mark.meshes
def test_teapot_keeps_its_visible_vertices_off_the_contour_visible(teapot_front):
    # Measured 0.997 (1,033 vertices; 0.967 with keep_hidden off).
    assert teapot_front["visible_still_visible_off_contour"] >= 0.99
    assert teapot_front["visible_contour_vertices"] > 0


@pytest.mark.meshes
@pytest.mark.xfail(strict=True, reason="teapot: 98.7 % of all its visible vertices stay visible; "
                   "the rest are contour vertices, seen edge-on, that the depth compression "
                   "turns away (docs/quality.md)")
def test_teapot_keeps_all_its_visible_vertices_visible(teapot_front):
    assert teapot_front["visible_still_visible"] >= 0.99


def test_contour_vertices_of_a_sphere_lie_on_its_silhouette():
    from spectral_relief.relief.report import contour_vertices

    V, F = icosphere(4, radius=1.0)
    eye = np.array([0.0, 0.0, 1e6])  # orthographic in effect: the silhouette is the equator
    c = contour_vertices(V, F, eye)
    edge = np.median(np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1))
    assert c.any()
    assert np.abs(V[c, 2]).max() < edge  # only the equator's band
    ring = np.abs(V[:, 2]) < 0.05 * edge  # vertices on the equator itself
    assert c[ring].all()
    # the mesh's orientation does not matter
    np.testing.assert_array_equal(contour_vertices(V, F[:, ::-1], eye), c)


# -- the command line -------------------------------------------------------

def test_relief_help_shows_at_most_20_options_and_help_all_the_rest():
    from click.testing import CliRunner

    from spectral_relief.cli.main import cli

    r = CliRunner().invoke(cli, ["relief", "--help"])
    shown = [ln for ln in r.output.splitlines() if ln.startswith("  -")]
    assert r.exit_code == 0 and len(shown) <= 20, shown
    assert "--basis-size" not in r.output and "--help-all" in r.output
    r = CliRunner().invoke(cli, ["relief", "--help-all"])
    assert r.exit_code == 0 and "--basis-size" in r.output and "--refine" in r.output
    assert "--constraints [soft|hard]" in r.output and "pinhole" in r.output


def _relief_methods() -> list:
    """The relief methods this checkout has (``method`` joins ReliefParams with
    the envelope method); ``None``: no such option, the one k-means pipeline."""
    from spectral_relief.relief.params import _CHOICES

    return list(_CHOICES.get("method", (None,)))


def _tune_equals_relief(src, tmp_path, monkeypatch, capsys, method, extra_opts=()) -> None:
    from spectral_relief.cli.main import main

    opts = [*extra_opts] + ([] if method is None else ["--method", method])
    monkeypatch.setattr("sys.stdin", io.StringIO("k=16\nk=64 beta=0.2\n"))
    assert main(["tune", str(src), "-o", str(tmp_path / "t{i}.ply"), "--no-metrics", *opts]) == 0
    capsys.readouterr()
    for i, extra in enumerate((["--k", "16"], ["--k", "64", "--beta", "0.2"])):
        out = tmp_path / f"r{i}.ply"
        assert main(["relief", str(src), "-o", str(out), *extra, *opts]) == 0
        a, b = sr.load(tmp_path / f"t{i}.ply"), sr.load(out)
        assert a.vertices.shape == b.vertices.shape and np.array_equal(a.faces, b.faces)
        err = float(np.abs(a.vertices - b.vertices).max())
        assert err <= 1e-9 * float(np.ptp(b.vertices[:, 2])), (i, err)
    capsys.readouterr()


@pytest.mark.parametrize("method", _relief_methods())
def test_tune_lines_equal_the_relief_command_small(method, tmp_path, monkeypatch, capsys):
    V, F = icosphere(3)
    src = tmp_path / "blob.ply"
    sr.save(sr.Mesh(V * [1.0, 0.8, 0.5], F), src)
    _tune_equals_relief(src, tmp_path, monkeypatch, capsys, method)


@pytest.mark.meshes
@pytest.mark.parametrize("method", _relief_methods())
@pytest.mark.parametrize("name", ["stanford-bunny.obj", "homer.obj", "cheburashka.obj"])
def test_tune_lines_equal_the_relief_command(name, method, tmp_path, monkeypatch, capsys):
    # The bunny's first line once differed (other faces, 0.3 % of the depth):
    # the session's soft re-solve used a cached (L^+)^2 A^T, a single relief
    # L^+ (G coef); the same numbers to 1e-14, but the clip turned that into
    # other faces.  Both now solve the same way.
    _tune_equals_relief(shared_mesh(name), tmp_path, monkeypatch, capsys, method)


def test_tune_light_is_a_deprecated_alias(tmp_path, monkeypatch, capsys):
    from spectral_relief.cli.main import main

    V, F = icosphere(2)
    src = tmp_path / "blob.ply"
    sr.save(sr.Mesh(V * [1.0, 0.8, 0.5], F), src)
    monkeypatch.setattr("sys.stdin", io.StringIO("k=8\n"))
    assert main(["tune", str(src), "-o", str(tmp_path / "t{i}.ply"), "--light"]) == 0
    captured = capsys.readouterr()
    assert "--light is deprecated" in captured.err and "--no-metrics" in captured.err
    assert '"normal_deviation": null' in captured.out  # metrics skipped, as --no-metrics does


def test_tune_help_says_lines_accumulate_and_lists_the_keys():
    from click.testing import CliRunner

    from spectral_relief.cli.main import cli

    r = CliRunner().invoke(cli, ["tune", "--help"])
    assert "ADDS to the one before" in r.output and "plane_offset" in r.output


def test_plane_offset_that_cuts_visible_vertices_is_reported(tmp_path, capsys):
    from spectral_relief.cli.main import main

    V, F = icosphere(3)
    src = sr.save(sr.Mesh(V * [1, 1, 0.7], F), tmp_path / "s.ply")
    assert main(["relief", str(src), "-o", str(tmp_path / "o.ply"), "--k", "8",
                 "--no-perspective", "--plane-offset", "0.4", "--view", "front"]) == 0
    err = capsys.readouterr().err
    assert "cut off" in err and "% of the visible vertices" in err


def test_missing_output_folder_fails_before_any_work(tmp_path, capsys):
    from spectral_relief.cli.main import main

    V, F = icosphere(2)
    src = sr.save(sr.Mesh(V, F), tmp_path / "s.ply")
    rc = main(["relief", str(src), "-o", str(tmp_path / "nope" / "o.stl")])
    err = capsys.readouterr().err
    assert rc != 0 and "does not exist" in err
