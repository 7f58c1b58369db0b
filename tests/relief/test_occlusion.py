"""Hidden stays hidden (relief/occlusion.py)."""

import numpy as np
import pytest

from conftest import grid, shared_mesh
from spectral_relief.relief import ReliefParams, high_relief
from spectral_relief.relief.attenuation import visible_vertices
from spectral_relief.relief.occlusion import keep_hidden_behind


def two_sheets(n=12):
    """A visible sheet at z = 0 and a hidden one at z = -1 behind it, eye at z = 10."""
    Vf, Ff = grid(n, n, size=2.0)
    Vf[:, :2] -= 1.0
    Vb = Vf.copy()
    Vb[:, 2] = -1.0
    V = np.vstack([Vf, Vb])
    F = np.vstack([Ff, Ff + len(Vf)])
    vis = np.r_[np.ones(len(Vf), bool), np.zeros(len(Vb), bool)]
    return V, F, vis, np.array([0.0, 0.0, 10.0])


def _ray_direction(P, eye):
    D = P - eye
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def test_a_hidden_sheet_folded_through_the_visible_one_goes_back_behind_it():
    V, F, vis, eye = two_sheets()
    X = V.copy()
    back = np.flatnonzero(~vis)
    poke = back[np.hypot(X[back, 0], X[back, 1]) < 0.6]
    X[poke, 2] = 0.5  # the hidden sheet's middle now stands in front of the visible sheet
    assert not visible_vertices(X, F, eye)[vis].all()
    out, moved = keep_hidden_behind(X, F, vis, eye, gap=0.01, spread=0)
    assert moved == poke.size
    assert visible_vertices(out, F, eye)[vis].all()
    assert np.all(out[poke, 2] < 0.0)
    # Moved along their own rays: the image in the view is unchanged.
    np.testing.assert_allclose(_ray_direction(out[poke], eye), _ray_direction(X[poke], eye),
                               atol=1e-12)
    # Nothing else moved.
    rest = np.setdiff1d(np.arange(len(X)), poke)
    np.testing.assert_array_equal(out[rest], X[rest])


def test_the_moves_spread_smoothly_over_nearby_hidden_vertices_only():
    V, F, vis, eye = two_sheets()
    X = V.copy()
    back = np.flatnonzero(~vis)
    poke = back[np.hypot(X[back, 0], X[back, 1]) < 0.6]
    X[poke, 2] = 0.5
    sharp, _ = keep_hidden_behind(X, F, vis, eye, gap=0.01, spread=0)
    out, moved = keep_hidden_behind(X, F, vis, eye, gap=0.01, spread=3)
    assert visible_vertices(out, F, eye)[vis].all()
    np.testing.assert_array_equal(out[vis], X[vis])  # the visible sheet never moves
    np.testing.assert_array_equal(out[poke], sharp[poke])  # the moved ones keep their move
    ring = np.setdiff1d(np.flatnonzero(np.any(out != X, axis=1)), poke)
    assert ring.size and moved == poke.size + ring.size and not vis[ring].any()
    # Each along its own ray, back (away from the eye), by less than the largest move.
    np.testing.assert_allclose(_ray_direction(out[ring], eye), _ray_direction(X[ring], eye),
                               atol=1e-12)
    d = np.linalg.norm(out - eye, axis=1) - np.linalg.norm(X - eye, axis=1)
    assert np.all(d[ring] > 0) and d[ring].max() < d[poke].max()
    # Within 3 rings of a moved vertex (grid spacing 2/11: 3 rings < 0.6 + 3 * 0.26).
    r = np.hypot(X[ring, 0], X[ring, 1])
    assert r.max() < 0.6 + 3 * np.hypot(2 / 11, 2 / 11)


def test_nothing_moves_when_the_hidden_surface_stays_behind():
    V, F, vis, eye = two_sheets()
    out, moved = keep_hidden_behind(V, F, vis, eye, gap=0.01)
    assert moved == 0 and out is V


def test_a_large_hidden_face_covering_a_visible_vertex_is_moved_by_its_corners():
    # One big hidden triangle whose corners project outside the visible sheet, in
    # front of it: no corner passes test 1, the covered visible vertices trigger test 2.
    V, F, vis, eye = two_sheets(6)
    tri = np.array([[-3.0, -3.0, 0.3], [3.0, -3.0, 0.3], [0.0, 3.0, 0.3]])
    X = np.vstack([V, tri])
    F2 = np.vstack([F, [len(V), len(V) + 1, len(V) + 2]])
    vis2 = np.r_[vis, np.zeros(3, bool)]
    assert not visible_vertices(X, F2, eye)[vis2].any()
    out, moved = keep_hidden_behind(X, F2, vis2, eye, gap=0.01)
    assert moved >= 3
    assert visible_vertices(out, F2, eye)[vis2].all()


@pytest.mark.meshes
def test_keep_hidden_uncovers_the_rocker_arms_visible_surface():
    import spectral_relief as sr
    from spectral_relief.meshops.repairing import repair

    V, F = repair(sr.load(shared_mesh("rocker-arm.obj")))[0]
    kw = dict(width=120.0, depth=8.0, base=2.0, view="front", method="seed")  # the seed folds
    off = high_relief(V, F, params=ReliefParams(keep_hidden=False, **kw)).metrics
    on = high_relief(V, F, params=ReliefParams(**kw)).metrics  # the default
    # Measured: 0.656 -> 0.991 (docs/quality.md).
    assert off["visible_still_visible"] < 0.7
    assert on["visible_still_visible"] > 0.98
    assert on["depth_compression"]["hidden_moved"] > 0
    assert on["normal_deviation"]["mean_deg"] <= off["normal_deviation"]["mean_deg"] + 0.5


def test_relief_no_keep_hidden_flag_reaches_the_pipeline(tmp_path, capsys):
    import json

    from conftest import REPO
    from spectral_relief.cli.main import main

    out = tmp_path / "r.ply"
    args = ["relief", str(REPO / "data" / "scene.ply"), "-o", str(out), "--k", "16", "--json"]
    assert main(args) == 0  # on by default
    on = json.loads(capsys.readouterr().out)
    assert main(args + ["--no-keep-hidden"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert "hidden_moved" in on["depth_compression"] and "hidden_moved" not in off["depth_compression"]
    assert on["visible_still_visible"] >= off["visible_still_visible"]
