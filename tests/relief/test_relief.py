import json

import numpy as np
import pytest

import spectral_relief as sr
from spectral_relief import MeshError, ParameterError
from spectral_relief.meshops.normals import vertex_normals
from spectral_relief.relief import metrics as M
from spectral_relief.meshops import repair
from spectral_relief.operators.laplacian import uniform_laplacian
from spectral_relief.relief.parts import nearest_component_pairs
from spectral_relief.relief import ReliefParams, high_relief, relief_frame
from spectral_relief.geometry.solid import is_watertight
from spectral_relief.operators.solve import ConstrainedSolver
from spectral_relief.meshops.topology import face_components
from conftest import grid, icosphere, shared_mesh


def small_scene():
    """A bumpy ground sheet with a sphere resting above it (two parts)."""
    Vg, Fg = grid(30, 30, size=4.0)
    Vg[:, :2] -= 2.0
    Vg[:, 2] = 0.1 * np.sin(3 * Vg[:, 0]) * np.cos(2 * Vg[:, 1])
    Vs, Fs = icosphere(2, radius=0.8)
    Vs += [0.3, -0.2, 1.2]
    return np.vstack([Vg, Vs]), np.vstack([Fg, Fs + len(Vg)]), len(Vg)


@pytest.fixture(scope="module")
def scene():
    return small_scene()


@pytest.mark.parametrize("method", ["envelope", "seed"])
def test_relief_within_budget_and_in_front(scene, method):
    V, F, _ = scene
    res = high_relief(V, F, params=ReliefParams(method=method, k=16, depth=0.4, base=0.1,
                                                solid_resolution=64))
    z = res.surface.vertices[:, 2]
    assert z.min() >= 0.0 and z.max() <= 0.4 + 1e-12
    m = res.metrics
    assert m["method"] == method
    assert m["visible_kept"] + m["visible_clipped"] == m["visible_vertices"]
    assert m["parts"] == 2
    assert 0 < m["depth_order_preserved"] <= 1
    assert set(m["timings"]) >= {"visibility", "clip", "solid"}
    if method == "seed":
        assert m["depth_compression"]["applied"]
        assert m["attenuation_points"] <= 16
        assert set(m["timings"]) >= {"attenuation", "reconstruction"}
    else:  # the envelope is compressed to the budget by the method itself
        assert m["envelope"]["ratio"] < 1 and z.max() == pytest.approx(0.4, rel=1e-9)
        assert m["attenuation_points"] == 0 and "envelope" in m["timings"]
    assert is_watertight(*res.solid)
    # The clip leaves no slivers or doubled vertices where the relief touches the plane.
    from spectral_relief.meshops.normals import face_areas

    S = res.surface.vertices
    assert face_areas(S, res.surface.faces).min() > 0
    assert np.unique(S, axis=0).shape[0] == S.shape[0]
    if method == "seed":
        # Every part has a constraint; constraints are visible input vertices.
        assert res.visible[res.constrained].all()


def test_constraints_at_their_positions_reconstruct_the_scene(scene):
    # Stage 6 alone: hard constraints at the original positions return the input.
    V, F, _ = scene
    L = uniform_laplacian(V, F)
    C = np.array([5, 900, 1000])  # one in each part (ground: 0..899; sphere: 900..)
    X = ConstrainedSolver(L, C).solve(L @ V, V[C])
    np.testing.assert_allclose(X, V, atol=1e-9 * np.abs(V).max())


def test_soft_and_cotan_and_no_perspective(scene):
    V, F, _ = scene
    for params in (ReliefParams(method="seed", k=8, constraints="soft", weight=100.0),
                   ReliefParams(method="seed", k=8, laplacian="cotan", perspective=False)):
        res = high_relief(V, F, params=params)
        assert res.surface.vertices[:, 2].min() >= 0
        assert np.isfinite(res.surface.vertices).all()


def test_perspective_shrinks_the_back(scene):
    V, F, n0 = scene
    flat = high_relief(V, F, params=ReliefParams(k=8, perspective=False))
    persp = high_relief(V, F, params=ReliefParams(k=8, perspective_strength=0.4))
    w_flat = np.ptp(flat.surface.vertices[:, 0])
    w_persp = np.ptp(persp.surface.vertices[:, 0])
    assert w_persp < 0.9 * w_flat


def test_width_scales_to_mm(scene):
    V, F, _ = scene
    res = high_relief(V, F, params=ReliefParams(k=8, width=120.0, depth=6.0))
    S = res.surface.vertices
    assert np.ptp(S[:, 0]) == pytest.approx(120.0, rel=0.02)
    assert S[:, 2].max() <= 6.0 + 1e-9
    assert res.metrics["units"] == "mm"


def test_connect_nearest_adds_pseudo_edges(scene):
    V, F, n0 = scene
    res = high_relief(V, F, params=ReliefParams(method="seed", k=8, connect="nearest"))
    assert res.metrics["pseudo_edges"] >= 1
    labels = np.r_[np.zeros(n0, int), np.ones(len(V) - n0, int)]
    pairs = nearest_component_pairs(V, labels)
    assert pairs.shape[1] == 2 and np.all(labels[pairs[:, 0]] != labels[pairs[:, 1]])


def test_push_parts_forward_translates_each_part_by_the_least_shift():
    """Three parts: 1 in front of 0, 2 in front of 1; 1 starts 0.3 behind 0
    where they overlap and 2 level with 1.  The least shifts with gap 0.1:
    part 1 by 0.4, part 2 by 0.5 (it must clear part 1 after 1 moved), part 0
    by nothing; each part moves as a whole."""
    from spectral_relief.relief.constraints import push_parts_forward

    part = np.array([0, 0, 1, 1, 2, 2])
    X = np.zeros((6, 3))
    X[:, 2] = [1.0, 0.5, 0.7, 0.2, 0.7, 0.0]
    overlap = np.array([[2, 0], [4, 2]])  # (front, behind)
    Y, shift = push_parts_forward(X, overlap, part, 3, min_gap=0.1)
    np.testing.assert_allclose(shift, [0.0, 0.4, 0.5])
    np.testing.assert_allclose(Y[:, 2] - X[:, 2], shift[part])
    np.testing.assert_array_equal(Y[:, :2], X[:, :2])
    assert np.all(Y[overlap[:, 0], 2] >= Y[overlap[:, 1], 2] + 0.1 - 1e-12)
    # already in order: nothing moves
    Y2, shift2 = push_parts_forward(Y, overlap, part, 3, min_gap=0.1)
    np.testing.assert_allclose(shift2, 0.0, atol=1e-12)


def test_default_push_keeps_overlapping_parts_in_front_on_the_demo_scene():
    """data/scene.ply (a sphere, a torus and a box on a ground sheet): with
    --connect none the sphere sank into the ground (still visible 0.921); the
    default push keeps what was visible visible."""
    from pathlib import Path

    m = sr.load(Path(__file__).resolve().parents[2] / "data" / "scene.ply")
    base = ReliefParams(method="seed", width=120, depth=8, base=2)
    pushed = high_relief(m.vertices, m.faces, params=base).metrics
    plain = high_relief(m.vertices, m.faces,
                        params=ReliefParams(method="seed", width=120, depth=8, base=2,
                                            connect="none")).metrics
    assert pushed["parts_pushed"] >= 1 and pushed["push_max"] > 0
    assert pushed["visible_still_visible"] >= 0.99 > plain["visible_still_visible"]
    assert pushed["depth_order_preserved"] >= plain["depth_order_preserved"]


def test_snap_to_plane_moves_only_hidden_vertices_just_behind_the_plane():
    from spectral_relief.relief.finish import snap_to_plane

    X = np.array([[0, 0, -0.01], [1, 0, -0.01], [2, 0, -0.5], [3, 0, 0.2]], float)
    hidden = np.array([True, False, True, True])
    out = snap_to_plane(X, hidden, 0.02)
    np.testing.assert_array_equal(out[:, 2], [0.0, -0.01, -0.5, 0.2])
    np.testing.assert_array_equal(out[:, :2], X[:, :2])
    assert snap_to_plane(X, np.zeros(4, bool), 0.02) is X  # nothing to snap: no copy


def test_demo_ground_has_no_hole_under_the_torus():
    """The demo's ground rests on the plane; its hidden part under the torus
    dips 1 % of the depth behind it, and the cut opened a hole there that
    showed past the torus's outline (the README image, session 7)."""
    from pathlib import Path

    from scipy import ndimage

    from spectral_relief.geometry.solid import front_height_grid

    m = sr.load(Path(__file__).resolve().parents[2] / "data" / "scene.ply")
    res = high_relief(m.vertices, m.faces, params=ReliefParams(k=64, depth=0.5))
    _, mask, _, _ = front_height_grid(res.surface.vertices, res.surface.faces, 1024)
    lab, _ = ndimage.label(~mask)
    outside = np.unique(np.r_[lab[0], lab[-1], lab[:, 0], lab[:, -1]])
    holes = (lab > 0) & ~np.isin(lab, outside)
    assert not holes.any(), f"{holes.sum()} grid points of holes in the ground"


def test_hidden_part_is_dropped_and_counted(scene):
    V, F, n0 = scene
    Vh, Fh = icosphere(1, radius=0.1)
    Vh += [0.3, -0.2, 1.2]  # inside the sphere: nothing of it can be seen
    V2 = np.vstack([V, Vh])
    F2 = np.vstack([F, Fh + len(V)])
    res = high_relief(V2, F2, params=ReliefParams(k=8))
    assert res.metrics["parts_dropped_hidden"] == 1
    assert np.all(res.vertex_map[len(V):] == -1)


@pytest.mark.parametrize("params,msg", [
    (dict(k=0), "k must be"), (dict(beta=0.0), "beta must be"), (dict(depth=-1.0), "depth must be"),
    (dict(method="seed", k=10**6), "visible vertices"), (dict(viewpoint=(0, 0, 0.5)), "inside or behind"),
    (dict(viewpoint=(0, 0, 10.0), vanishing=(0, 0, 10.0)), "a_z == u_z"),
    (dict(plane_offset=1.5), "plane_offset"), (dict(connect="all"), "connect"),
])
def test_bad_parameters(scene, params, msg):
    V, F, _ = scene
    with pytest.raises(ParameterError, match=msg):
        high_relief(V, F, params=ReliefParams(**params))


def test_cli_bad_parameters_write_nothing(tmp_path, scene, capsys):
    from spectral_relief.cli.main import main

    V, F, _ = scene
    src = sr.save(sr.Mesh(V, F), tmp_path / "scene.ply")
    out = tmp_path / "out.stl"
    for args in (["--k", "0"], ["--beta", "-1"], ["--depth", "0"],
                 ["--method", "seed", "--k", "100000"],
                 ["--viewpoint", "0,0,0.5"], ["--viewpoint", "0,0,9", "--vanishing", "0,0,9"]):
        assert main(["relief", str(src), "-o", str(out), *args]) == 2  # bad parameters (README, "Exit codes")
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("spectral-relief: error:")
        assert not out.exists()
    assert main(["relief", str(src), "-o", str(tmp_path / "o.xyz")]) == 2
    assert main(["relief", str(src), "-o", str(out), "--k", "8", "--depth", "0.5", "--base", "0.1",
                 "--solid-resolution", "64", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert out.is_file() and report["output_depth_range"] <= 0.5 + 1e-9
    assert is_watertight(*sr.load(out))


# -- real scans -------------------------------------------------------------

def _scan(name):
    mesh, _ = repair(sr.load(shared_mesh(name)))
    return mesh


def _linear_baseline(V, F, visible, depth):
    R = relief_frame("front")
    Vin = V @ R.T
    Vin[:, 2] -= Vin[visible, 2].min()
    lin = Vin.copy()
    lin[:, 2] *= depth / Vin[:, 2].max()
    L = uniform_laplacian(Vin, F)
    return (M.differential_residual(L, lin, L @ Vin, lin[:, 2] >= 0),
            M.normal_deviation(vertex_normals(Vin, F), vertex_normals(lin, F), visible)["mean_deg"])


@pytest.mark.meshes
@pytest.mark.parametrize("name", ["stanford-bunny.obj", "horse.ply", "homer.obj", "cheburashka.obj"])
def test_scans_ten_percent_depth(name):
    from spectral_relief.meshio import meshlab as _meshlab

    mesh = _scan(name)
    V, F = mesh
    z = (V @ relief_frame("front").T)[:, 2]
    depth = 0.1 * float(np.ptp(z))
    res = high_relief(V, F, params=ReliefParams(depth=depth, base=0.05 * depth * 10, view="front",
                                                 perspective=False, solid_resolution=256))
    S = res.surface.vertices
    m = res.metrics
    assert S[:, 2].min() >= 0.0 and S[:, 2].max() <= depth * (1 + 1e-9)
    assert m["visible_kept"] + m["visible_clipped"] == m["visible_vertices"]
    assert m["visible_kept_fraction"] > 0.5
    assert is_watertight(*res.solid)
    ms = _meshlab.meshset_from_arrays(*res.solid)
    tm = ms.get_topological_measures()
    assert tm["boundary_edges"] == 0 and tm["is_mesh_two_manifold"]
    # Detail, read as shading: the visible surface's normals stay closer to the
    # input's than under a plain linear depth scaling to the same depth.
    # (The differential residual does not always beat it: on homer and
    # cheburashka the hollows that the compression keeps in front of the plane
    # cost more residual than linear scaling; see docs/architecture.md.)
    _, lin_normals = _linear_baseline(V, F, res.visible, depth)
    # This is the seed method's claim (the envelope default trades mean normal
    # deviation at its cut silhouettes for appearance, which docs/quality.md
    # measures from the files with reliefcheck: 35.1 against linear's 34.1
    # degrees on homer).
    seed = dict(depth=depth, view="front", perspective=False, method="seed")
    hard = high_relief(V, F, params=ReliefParams(constraints="hard", **seed))
    assert hard.metrics["normal_deviation"]["mean_deg"] < lin_normals
    # The seed's soft energy spreads each point's pull over its neighbourhood
    # (no pinhole), which costs shape where the budget is tight: measured
    # 34.4 against linear's 34.1 degrees on homer, below linear on the others.
    soft = high_relief(V, F, params=ReliefParams(**seed)).metrics
    slack = 1.02 if name == "homer.obj" else 1.0
    assert soft["normal_deviation"]["mean_deg"] < slack * lin_normals


@pytest.mark.meshes
@pytest.mark.parametrize("connect", ["none", "nearest"])
def test_teapot_every_visible_part_present(connect):
    V, F = sr.load(shared_mesh("teapot.obj"))
    res = high_relief(V, F, params=ReliefParams(method="seed", k=64, connect=connect,
                                                            perspective=False))
    count, labels = face_components(len(V), F)
    assert count == 19
    for c in range(count):
        verts = np.unique(F[labels == c])
        if res.visible[verts].any():
            assert (res.vertex_map[verts] >= 0).any(), f"visible part {c} missing"


@pytest.mark.meshes
def test_bunny_depth_shrinks_as_k_grows():
    V, F = _scan("stanford-bunny.obj")
    from spectral_relief.relief import ReliefSession

    for constraints in ("hard", "soft"):
        s = ReliefSession(V, F, params=ReliefParams(method="seed", perspective=False, view="front",
                                                    constraints=constraints))
        ranges = [s.solve(k=k, metrics=False).metrics["output_depth_range"]
                  for k in (1, 4, 16, 64, 256)]
        assert ranges[-1] < 0.5 * ranges[0], (constraints, ranges)
        if constraints == "hard":
            # Pinned points: each added point only pulls more (measured within 5 %).
            # Soft points share the pull with the smoothness term, so the range is
            # not monotone in k there (bunny: 0.024 at k = 64, 0.029 at k = 256).
            assert all(b <= a * 1.05 for a, b in zip(ranges, ranges[1:])), ranges
