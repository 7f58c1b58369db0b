import numpy as np
import pytest

from spectral_relief import Mesh, ParameterError
from spectral_relief.meshops import decimate, describe, repair
from spectral_relief.meshio.io import load
from conftest import icosphere, shared_mesh, shared_mesh_paths


def test_describe_sphere():
    V, F = icosphere(3)
    d = describe(Mesh(V, F))
    assert (d.vertices, d.faces, d.components, d.boundary_edges) == (len(V), len(F), 1, 0)
    assert d.genus == 0 and d.is_closed and d.is_two_manifold
    assert d.area == pytest.approx(4 * np.pi, rel=0.02)


def test_repair_merges_duplicates_and_drops_degenerate():
    V, F = icosphere(1)
    n = len(V)
    # Duplicate every vertex of face 0, add a zero-area face and an unreferenced vertex.
    V2 = np.vstack([V, V[F[0]], [[9, 9, 9]]])
    F2 = np.vstack([F[1:], [[n, n + 1, n + 2]], [[0, 0, 1]]])
    m, report = repair(Mesh(V2, F2))
    d = describe(m)
    assert m.n_vertices == n and m.n_faces == len(F)
    assert d.duplicate_vertices == 0 and d.degenerate_faces == 0 and d.unreferenced_vertices == 0
    assert d.genus == 0
    assert report.vertices_before == n + 4 and report.vertices_after == n
    assert report.steps["merge_duplicate_vertices"]["vertices"] == -3


def test_repair_fixes_non_manifold_edge():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    m, _ = repair(Mesh(V, F))
    assert describe(m).non_manifold_edges == 0


def test_repair_small_components():
    V, F = icosphere(2)
    Vs, Fs = icosphere(0)
    m, report = repair(Mesh(np.vstack([V, Vs + 5]), np.vstack([F, Fs + len(V)])), min_component=50)
    assert describe(m).components == 1 and m.n_faces == len(F)


def test_decimate_targets_and_errors():
    V, F = icosphere(4)
    m = Mesh(V, F)
    out = decimate(m, target_faces=500)
    assert out.n_faces <= 500 and describe(out).non_manifold_edges == 0
    assert decimate(m, ratio=0.25).n_faces <= round(0.25 * len(F))
    assert decimate(m, target_faces=10**9) is m
    fast = decimate(m, target_faces=500, method="clustering")
    assert 0 < fast.n_faces < len(F)
    for bad in [dict(), dict(target_faces=0), dict(ratio=0.0), dict(ratio=2.0),
                dict(target_faces=10, ratio=0.5), dict(target_faces=10, method="magic")]:
        with pytest.raises(ParameterError):
            decimate(m, **bad)


@pytest.mark.meshes
@pytest.mark.parametrize("path", shared_mesh_paths(), ids=lambda p: p.name)
def test_info_matches_pymeshlab(path, capsys):
    import json
    from types import SimpleNamespace

    from spectral_relief.meshio import meshlab as _meshlab
    from spectral_relief.cli.main import main

    assert main(["info", str(path), "--json"]) == 0
    d = SimpleNamespace(**json.loads(capsys.readouterr().out))
    ms = _meshlab.pymeshlab().MeshSet()
    ms.load_new_mesh(str(path))
    tm = ms.get_topological_measures()
    assert d.vertices == tm["vertices_number"]
    assert d.faces == tm["faces_number"]
    assert d.edges == tm["edges_number"]
    assert d.components == tm["connected_components_number"]
    assert d.boundary_edges == tm["boundary_edges"]
    # pymeshlab's own non_two_manifold_edges is not repeatable (suzanne: 1, 1, then 2
    # in one process); the faces incident to them are, and pin our count down.
    assert d.faces_on_non_manifold_edges == tm["incident_faces_on_non_two_manifold_edges"]
    assert (d.non_manifold_edges == 0) == (tm["incident_faces_on_non_two_manifold_edges"] == 0)
    assert d.non_manifold_vertices == tm["non_two_manifold_vertices"]
    assert d.unreferenced_vertices == tm["unreferenced_vertices"]
    assert d.is_two_manifold == tm["is_mesh_two_manifold"]
    if tm["genus"] >= 0 and d.genus is not None:
        assert d.genus == tm["genus"]
    if tm["number_holes"] >= 0:
        assert d.boundary_loops == tm["number_holes"]


@pytest.mark.meshes
def test_clean_decimate_bunny_to_2000(tmp_path):
    from spectral_relief.cli.main import main

    src = shared_mesh("stanford-bunny.obj")
    out = tmp_path / "b.ply"
    assert load(src).n_faces > 69000
    assert main(["clean", str(src), "-o", str(out), "--decimate", "2000"]) == 0
    d = describe(load(out))
    assert 0 < d.faces <= 2000
    assert d.non_manifold_edges == 0


def test_cluster_vertices_against_its_definition_and_pymeshlab():
    # Each output vertex is the mean of the input vertices in one grid cell;
    # faces span three distinct cells and appear once; the counts are close
    # to pymeshlab's own vertex clustering with the same cell size.
    from spectral_relief.meshio import meshlab as _meshlab
    from spectral_relief.meshops.simplify import cluster_vertices

    V, F = icosphere(5)
    V = V * np.array([1.0, 0.8, 1.3])
    cell = 0.12
    Vc, Fc = cluster_vertices(V, F, cell)
    ijk = np.floor((V - V.min(0)) / cell).astype(int)
    cells = {}
    for i, c in enumerate(map(tuple, ijk)):
        cells.setdefault(c, []).append(i)
    means = {c: V[idx].mean(0) for c, idx in cells.items()}
    out_cells = [tuple(np.floor((v - V.min(0)) / cell).astype(int)) for v in Vc]
    for v, c in zip(Vc, out_cells):
        assert c in means and np.allclose(v, means[c])
    assert len(set(out_cells)) == len(Vc)
    assert np.all((Fc[:, 0] != Fc[:, 1]) & (Fc[:, 1] != Fc[:, 2]) & (Fc[:, 0] != Fc[:, 2]))
    assert len({tuple(sorted(f)) for f in Fc.tolist()}) == len(Fc)
    assert np.array_equal(np.unique(Fc), np.arange(len(Vc)))
    ms = _meshlab.meshset_from_arrays(V, F)
    _meshlab.apply_filter(ms, "clustering_decimation", threshold=_meshlab.pymeshlab().PureValue(cell))
    Vp, Fp = _meshlab.arrays_from_meshset(ms)
    assert abs(len(Vc) - len(Vp)) < 0.15 * len(Vp)
    assert abs(len(Fc) - len(Fp)) < 0.15 * len(Fp)
    with pytest.raises(ParameterError):
        cluster_vertices(V, F, 0.0)
    with pytest.raises(ParameterError):
        cluster_vertices(V, F, 1e-300)


def test_cluster_vertices_ignores_unreferenced_vertices():
    from spectral_relief.meshops.simplify import cluster_vertices

    V, F = icosphere(3)
    Vx = np.vstack([V, V[:5] + 0.01])  # stray points next to used ones
    a = cluster_vertices(V, F, 0.3)
    b = cluster_vertices(Vx, F, 0.3)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_allclose(a[0], b[0])


@pytest.mark.parametrize("path", shared_mesh_paths(), ids=lambda p: p.name)
def test_repair_skips_pymeshlab_only_when_it_would_change_nothing(path, monkeypatch):
    """The numpy checks (repair_needed) against pymeshlab's passes: where they
    find nothing, pymeshlab's repair returns the mesh unchanged; where pymeshlab
    changes something, they found it."""
    import spectral_relief.meshops.repairing as cleanup

    m = load(path)
    needed = cleanup.repair_needed(m.vertices, m.faces)
    fast, rep_fast = repair(m)
    monkeypatch.setattr(cleanup, "repair_needed", lambda V, F: ["forced"])
    slow, rep_slow = repair(m)
    changed = bool(rep_slow.steps)
    assert changed <= bool(needed), (path.name, rep_slow.steps)
    if not needed:
        assert not changed
        np.testing.assert_array_equal(fast.vertices, slow.vertices)
        np.testing.assert_array_equal(fast.faces, slow.faces)
        assert rep_fast.steps == {}


def test_repair_needed_finds_each_defect():
    from spectral_relief.meshops.repairing import repair_needed

    V, F = icosphere(1)
    assert repair_needed(V, F) == []
    assert "merge_duplicate_vertices" in repair_needed(np.vstack([V, V[:1]]), F)
    assert "remove_unreferenced_vertices" in repair_needed(np.vstack([V, [[9.0, 9, 9]]]), F)
    assert "remove_duplicate_faces" in repair_needed(V, np.vstack([F, F[:1, ::-1]]))
    assert "remove_zero_area_faces" in repair_needed(V, np.vstack([F, [[0, 0, 1]]]))
    assert "repair_non_manifold_edges" in repair_needed(
        np.vstack([V, [[5.0, 5, 5]]]), np.vstack([F, [[F[0, 0], F[0, 1], len(V)]]]))
    # a second sphere sharing vertex 0 with the first: a vertex with two fans
    F2 = np.where(F == 0, 0, F + len(V) - 1)
    pinch = repair_needed(np.vstack([V, V[1:] + 3.0]), np.vstack([F, F2]))
    assert "repair_non_manifold_vertices" in pinch
