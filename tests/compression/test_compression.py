"""Tests of spectral_relief.compression (Karni-Gotsman coder, .srz files)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import icosphere, shared_mesh
from spectral_relief import compression as C
from spectral_relief.compression.coder import decode_chunk, encode_chunk
from spectral_relief.errors import MeshFileError, ParameterError


def _bumpy(sub=3):
    V, F = icosphere(sub)
    r = 1 + 0.1 * np.sin(3 * V[:, 0]) * np.cos(2 * V[:, 1])
    return V * r[:, None], F


def test_partition_bounded_connected_and_deterministic():
    from scipy.sparse.csgraph import connected_components

    V, F = icosphere(4)  # 2562 vertices
    lab = C.partition(V.shape[0], F, patch_size=300)
    sizes = np.bincount(lab)
    assert sizes.max() <= 300 and sizes.size >= 2562 // 300
    assert np.array_equal(lab, C.partition(V.shape[0], F, patch_size=300))
    from spectral_relief.meshops.topology import unique_edges

    E = unique_edges(F)
    for p in range(sizes.size):
        idx = np.flatnonzero(lab == p)
        loc = -np.ones(V.shape[0], int)
        loc[idx] = np.arange(idx.size)
        e = E[(lab[E[:, 0]] == p) & (lab[E[:, 1]] == p)]
        import scipy.sparse as sp
        G = sp.coo_matrix((np.ones(len(e)), (loc[e[:, 0]], loc[e[:, 1]])), shape=(idx.size,) * 2)
        assert connected_components(G, directed=False)[0] == 1


def test_partition_isolated_vertices_do_not_make_a_giant_patch():
    # The bunny's OOM: unreferenced vertices used to pull the whole surface
    # into patch 0.  Here 50 isolated vertices come first.
    V, F = icosphere(4)
    F = F + 50
    lab = C.partition(V.shape[0] + 50, F, patch_size=200)
    assert np.bincount(lab).max() <= 200


def test_partition_gives_every_component_its_own_patches():
    V1, F1 = icosphere(3)
    V2, F2 = icosphere(2)
    F = np.vstack([F1, F2 + V1.shape[0]])
    lab = C.partition(V1.shape[0] + V2.shape[0], F, patch_size=200)
    assert set(lab[:V1.shape[0]]).isdisjoint(lab[V1.shape[0]:])


@pytest.mark.parametrize("connectivity", ["draco", "external"])
def test_decode_equals_quantised_reconstruction(tmp_path, connectivity):
    V, F = _bumpy(3)  # 642 vertices
    rep = C.compress(V, F, tmp_path / "a.srz", k=150, bits=12, patch_size=100, connectivity=connectivity)
    assert rep["n_patches"] >= 642 // 100
    d = C.decode_srz(tmp_path / "a.srz", faces=None if connectivity == "draco" else F)
    assert np.array_equal(d.vertices, rep["reconstruction"])
    assert np.array_equal(d.faces, rep["faces"])
    assert (tmp_path / "a.srz").stat().st_size == rep["bytes"]
    # the permutation maps the decoded mesh onto the input: same faces as sets
    perm = rep["permutation"]
    key = lambda G: set(map(tuple, np.sort(G, axis=1).tolist()))  # noqa: E731
    assert key(perm[d.faces]) == key(F)
    assert rep["rms_error"] < 0.01
    assert d.vertex_order == ("draco" if connectivity == "draco" else "input")


def test_reconstruction_matches_independent_projection():
    # Second implementation: one patch, basis by numpy's eigh of the graph Laplacian.
    V, F = _bumpy(2)  # 162 vertices
    n = V.shape[0]
    k = 40
    enc = C.encode(V, F, k=k, bits=24, patch_size=n, connectivity="external")
    A = np.zeros((n, n))
    for a, b in [(0, 1), (1, 2), (2, 0)]:
        A[F[:, a], F[:, b]] = A[F[:, b], F[:, a]] = 1
    w, U = np.linalg.eigh(np.diag(A.sum(1)) - A)
    ref = U[:, :k] @ (U[:, :k].T @ V)
    assert w[k] - w[k - 1] > 1e-6  # the cut is a spectral gap: the subspace is unique
    np.testing.assert_allclose(enc.reconstruction, ref, atol=1e-5)


def test_all_coefficients_near_lossless():
    V, F = _bumpy(2)
    enc = C.encode(V, F, k=V.shape[0], bits=24, patch_size=60)
    assert C.rms_error(V[enc.permutation], enc.reconstruction) < 1e-6


def test_prefix_decodes_to_a_coarser_mesh_and_reads_less(tmp_path):
    V, F = _bumpy(4)  # 2562 vertices
    rep = C.compress(V, F, tmp_path / "p.srz", k=1200, bits=12, patch_size=200)
    full = C.decode_srz(tmp_path / "p.srz")
    Vd = V[rep["permutation"]]
    errs, reads = [], []
    for N in (rep["n_patches"], 150, 400, None):
        d = C.decode_srz(tmp_path / "p.srz", coefficients=N)
        errs.append(C.rms_error(Vd, d.vertices))
        reads.append(d.bytes_read)
    assert errs == sorted(errs, reverse=True) and errs[0] > 3 * errs[-1]
    assert reads[0] < reads[-1] == rep["bytes"]
    assert np.array_equal(C.decode_srz(tmp_path / "p.srz", coefficients=10 ** 9).vertices, full.vertices)
    # reading only the first bytes_read bytes of the file is enough for that prefix
    d = C.decode_srz(tmp_path / "p.srz", coefficients=400)
    (tmp_path / "cut.srz").write_bytes((tmp_path / "p.srz").read_bytes()[: d.bytes_read])
    assert np.array_equal(C.decode_srz(tmp_path / "cut.srz", coefficients=400).vertices, d.vertices)
    with pytest.raises(MeshFileError, match="truncated"):
        C.decode_srz(tmp_path / "cut.srz")


def test_rate_and_distortion_fall_and_rise(tmp_path):
    V, F = _bumpy(4)
    r1 = C.compress(V, F, tmp_path / "1.srz", k=300, bits=10)
    r2 = C.compress(V, F, tmp_path / "2.srz", k=1200, bits=12)
    assert r1["bits_per_vertex"] < r2["bits_per_vertex"]
    assert r1["rms_error"] > r2["rms_error"]


def test_external_connectivity_needs_the_right_faces(tmp_path):
    V, F = _bumpy(3)
    rep = C.compress(V, F, tmp_path / "b.srz", k=100, bits=10, patch_size=200, connectivity="external")
    with pytest.raises(ParameterError):
        C.decompress(tmp_path / "b.srz")
    with pytest.raises(ParameterError):
        C.decompress(tmp_path / "b.srz", faces=F[::-1])
    V2, _ = C.decompress(tmp_path / "b.srz", faces=F)
    assert np.array_equal(V2, rep["reconstruction"])


def test_example_srz_is_valid(tmp_path):
    data = C.example_srz()
    assert data[:4] == C.MAGIC
    (tmp_path / "e.srz").write_bytes(data)
    d = C.decode_srz(tmp_path / "e.srz")
    assert d.vertices.shape == (256, 3) and np.isfinite(d.vertices).all()


def test_corrupt_and_truncated_files_give_one_clear_error(tmp_path):
    data = C.example_srz()
    p = tmp_path / "x.srz"
    rng = np.random.default_rng(1)
    cases = [b"nope", data[:3], data[:20], data[: len(data) // 2], data[:-1], b"\x89SRZ\x07\x00" + data[6:]]
    for i in rng.choice(len(data), 40, replace=False):
        b = bytearray(data)
        b[i] ^= 1 << int(rng.integers(8))
        cases.append(bytes(b))
    for bad in cases:
        p.write_bytes(bad)
        with pytest.raises(MeshFileError) as info:
            C.decode_srz(p)
        msg = str(info.value)
        assert "\n" not in msg and str(p) in msg
    p.write_bytes(b"\x89SRZ\x07\x00" + data[6:])
    with pytest.raises(MeshFileError, match="version 7"):
        C.decode_srz(p)
    with pytest.raises(MeshFileError, match="cannot read"):
        C.decode_srz(tmp_path / "absent.srz")


def test_bad_parameters():
    V, F = _bumpy(1)
    for kw in (dict(k=0), dict(k=5, bits=2), dict(k=5, patch_size=8), dict(k=5, connectivity="zip")):
        with pytest.raises(ParameterError):
            C.encode(V, F, **kw)


def test_chunk_coder_round_trip():
    rng = np.random.default_rng(0)
    for q in (np.zeros((7, 3), int), np.rint(rng.laplace(scale=[0.3, 5, 900], size=(500, 3))).astype(int),
              np.array([[1, -2 ** 20, 0]])):
        assert np.array_equal(decode_chunk(encode_chunk(q), q.shape[0]), q)
    # near the Laplace entropy: 500 symbols of scale 5 cost about log2(2 e 5) = 4.8 bits each
    q = np.rint(rng.laplace(scale=5, size=(5000, 3))).astype(int)
    assert len(encode_chunk(q)) * 8 / q.size < 4.9


def test_errors_reference_values():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2]])
    diag = np.sqrt(2.0)
    assert C.rms_error(V, V + [0.3, 0.4, 0.0]) == pytest.approx(0.5 / diag)
    assert C.kg_error(V, V, F) == 0
    assert C.kg_error(V, V + [0.0, 0.0, 1.0], F) == pytest.approx(np.sqrt(3.0) / 6)


@pytest.mark.meshes
@pytest.mark.slow
@pytest.mark.parametrize("name, frac, bound", [("horse.ply", 0.1, 0.005), ("stanford-bunny.obj", 0.1, 0.005),
                                               ("suzanne.obj", 2.0, 0.001), ("teapot.obj", 0.5, 0.005)])
def test_shared_meshes_round_trip(tmp_path, name, frac, bound):
    # suzanne (non-manifold, 3 parts) and teapot (19 parts, duplicate vertices):
    # Draco splits and merges vertices; all coefficients (k clamped to the decoded
    # count) must then be near lossless.
    from spectral_relief.meshio.io import load

    m = load(shared_mesh(name))
    rep = C.compress(m.vertices, m.faces, tmp_path / "h.srz", k=int(frac * m.n_vertices), bits=12)
    d = C.decode_srz(tmp_path / "h.srz")
    assert np.array_equal(d.vertices, rep["reconstruction"])
    assert rep["rms_error"] < bound


def test_cli_compress_decompress(tmp_path, capsys):
    import json

    import spectral_relief as sr
    from spectral_relief.cli.main import main

    V, F = _bumpy(3)
    sr.save(sr.Mesh(V, F), tmp_path / "m.ply")
    assert main(["compress", str(tmp_path / "m.ply"), "-o", str(tmp_path / "m.srz"), "-k", "200",
                 "--bits", "12", "--patch-size", "200", "--permutation", str(tmp_path / "perm.npy"),
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["bits_per_vertex"] == pytest.approx(8 * (tmp_path / "m.srz").stat().st_size / V.shape[0])
    perm = np.load(tmp_path / "perm.npy")
    assert main(["decompress", str(tmp_path / "m.srz"), "-o", str(tmp_path / "d.ply"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["vertex_order"] == "draco" and out["coefficients"] == out["total_coefficients"]
    d = sr.load(tmp_path / "d.ply")
    assert d.n_vertices == V.shape[0]
    assert C.rms_error(V[perm], d.vertices) == pytest.approx(rep["rms_error"], rel=1e-4)  # float32 PLY
    assert main(["decompress", str(tmp_path / "m.srz"), "-o", str(tmp_path / "c.ply"),
                 "--coefficients", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["coefficients"] == max(20, rep["n_patches"])
    assert main(["decompress", str(tmp_path / "nope.srz"), "-o", str(tmp_path / "e.ply")]) == 1


DATA = __import__("pathlib").Path(__file__).parent / "data"


def test_version_2_files_still_decode_to_their_bits():
    # torus-v2.srz: example_srz(size=12, k=5) written by the version-2 coder
    # (every patch keeps one coefficient, so the version-3 basis would differ
    # in its last bits); the .npy is what that coder decoded it to.
    d = C.decode_srz(DATA / "torus-v2.srz")
    assert np.array_equal(d.vertices, np.load(DATA / "torus-v2-decoded.npy"))


def test_version_3_files_still_decode_to_their_bits():
    # torus-v3.srz: example_srz() written by the version-3 coder (bisection
    # partition, 4 patches that all need an eigensolve); the .npy is what
    # that coder decoded it to.
    d = C.decode_srz(DATA / "torus-v3.srz")
    assert np.array_equal(d.vertices, np.load(DATA / "torus-v3-decoded.npy"))


def test_new_files_are_version_4_with_a_constant_dc_basis(tmp_path):
    V, F = _bumpy(3)
    enc = C.encode(V, F, k=8, bits=10, patch_size=64)
    assert enc.data[4:6] == (4).to_bytes(2, "little") == C.VERSION.to_bytes(2, "little")
    B = C.patch_bases(V.shape[0], enc.faces, k=8, patch_size=64)
    assert B.graph is not None and np.array_equal(B.labels, C.patch_labels(V.shape[0], enc.faces,
                                                                             patch_size=64))
    # the same patches with every basis from an eigensolve (as version 2 did)
    B2 = C.patch_bases(V.shape[0], enc.faces, k=8, patch_size=64, version=2, labels=B.labels)
    mp = C.coefficients_per_patch(B.sizes, 8)
    assert B.constant.any() and np.array_equal(B.constant, mp == 1) and not B2.constant.any()
    for p in np.flatnonzero(B.constant):
        # the eigensolver's lowest vector is the same constant, to rounding
        assert B.vectors[p] is None and np.abs(B.basis(p) - B2.vectors[p]).max() < 1e-12
    for p in np.flatnonzero(~B.constant):
        assert np.array_equal(B.vectors[p], B2.vectors[p])


def _components_of_patches(n, F, lab):
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from spectral_relief.meshops.topology import unique_edges

    E = unique_edges(F)
    E = E[lab[E[:, 0]] == lab[E[:, 1]]]
    G = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    _, comp = connected_components(G, directed=False)
    # every patch is one component of its own edges
    pairs = np.unique(np.stack([lab, comp], axis=1), axis=0)
    return pairs.shape[0] == lab.max() + 1


@pytest.mark.parametrize("ps", [16, 40, 300])
def test_regions_bounded_connected_deterministic(ps):
    from spectral_relief.compression.regions import grow_regions

    V, F = icosphere(4)  # 2562 vertices
    n = V.shape[0]
    lab = grow_regions(n, F, patch_size=ps)
    sizes = np.bincount(lab)
    assert lab.min() == 0 and sizes.min() >= 1 and sizes.max() <= ps
    assert sizes.size >= n // ps and sizes.size <= 4 * n // ps + 1
    assert _components_of_patches(n, F, lab)
    assert np.array_equal(lab, grow_regions(n, F, patch_size=ps))
    # numbered by their seed vertex: the lowest vertex of patch p rises with p
    first = np.full(sizes.size, n)
    np.minimum.at(first, lab, np.arange(n))
    assert first[0] == 0


def test_regions_cover_isolated_vertices_components_and_tiny_pieces():
    from spectral_relief.compression.regions import grow_regions

    V1, F1 = icosphere(3)  # 642 vertices
    V2, F2 = icosphere(2)  # 162
    n1, n2 = V1.shape[0], V2.shape[0]
    soup = np.arange(3 * 700).reshape(-1, 3)  # 700 separate triangles: many rounds of seeds
    iso = 5  # vertices no face uses, first
    F = np.vstack([F1 + iso, F2 + iso + n1, soup + iso + n1 + n2])
    n = iso + n1 + n2 + soup.size
    lab = grow_regions(n, F, patch_size=100)
    sizes = np.bincount(lab)
    assert sizes.max() <= 100 and np.all(sizes[lab[:iso]] == 1)
    assert set(lab[iso:iso + n1]).isdisjoint(lab[iso + n1:])
    tri = lab[iso + n1 + n2:].reshape(-1, 3)
    assert np.all(tri == tri[:, :1])  # a triangle is one patch ...
    assert np.unique(tri[:, 0]).size == 700  # ... of its own
    assert _components_of_patches(n, F, lab)


def test_dc_prediction_round_trip_and_gain():
    from spectral_relief.compression.dcpredict import dc_residuals, dc_values, patch_graph
    from spectral_relief.compression.regions import Corners, grow_regions

    V1, F1 = _bumpy(4)
    V2, F2 = icosphere(2)
    V = np.vstack([V1, V2 + 3.0])
    F = np.vstack([F1, F2 + V1.shape[0]])
    n = V.shape[0]
    Cn = Corners(n, F)
    lab = grow_regions(n, F, patch_size=64, corners=Cn)
    G = patch_graph(lab, F)
    assert G.roots.size == 2 and G.level.min() == 0
    sizes = np.bincount(lab)
    mean = np.stack([np.bincount(lab, V[:, i]) for i in range(3)], 1) / sizes[:, None]
    c = np.rint(mean * np.sqrt(sizes)[:, None] / 1e-3).astype(np.int64)
    r = dc_residuals(c, G)
    assert np.array_equal(dc_values(r, G), c)
    # on a smooth surface the neighbours predict better than the previous patch (version 3)
    prev = c[1:] - np.rint(c[:-1] * np.sqrt(sizes[1:] / sizes[:-1])[:, None])
    assert np.abs(r[1:]).mean() < 0.5 * np.abs(prev).mean()
    rng = np.random.default_rng(0)
    noise = rng.integers(-10 ** 6, 10 ** 6, c.shape)
    assert np.array_equal(dc_values(dc_residuals(noise, G), G), noise)


def test_hop_distances_match_dijkstra():
    from scipy.sparse.csgraph import dijkstra

    from spectral_relief.compression.bisection import _hops
    from spectral_relief.meshops.topology import adjacency, unique_edges

    V, F = _bumpy(3)
    G = adjacency(V.shape[0], unique_edges(F))
    for src in ([0], [5], [0, 17, 300]):
        ref = dijkstra(G.astype(float), indices=src, unweighted=True, min_only=True)
        assert np.array_equal(_hops(G, np.array(src)), ref)


def test_draco_codings_in_a_forked_child_give_the_same_bytes(monkeypatch):
    from spectral_relief.compression import connectivity as K

    V, F = _bumpy(2)
    Q = K.grid_points(V)
    serial = K._two_encodings(V, F, Q)
    monkeypatch.setattr(K, "FORK_MIN_VERTICES", 0)
    assert K._two_encodings(V, F, Q) == serial


def test_grid_match_gives_the_nearest_vertex_and_the_fallback_the_same(monkeypatch):
    from spectral_relief.compression import connectivity as K

    V, F = _bumpy(3)
    blob, perm, faces = K.encode_connectivity(V, F)
    Q = K.grid_points(V)
    assert np.array_equal(K.grid_match(Q, Q[perm]), perm)
    # the nearest-neighbour path (forced) finds the same permutation
    monkeypatch.setattr(K, "grid_match", lambda Q, P: None)
    blob2, perm2, faces2 = K.encode_connectivity(V, F)
    assert blob2 == blob and np.array_equal(perm2, perm) and np.array_equal(faces2, faces)


def test_vertices_sharing_a_grid_point_take_the_nearest_neighbour_path(monkeypatch):
    from spectral_relief.compression import connectivity as K

    V, F = _bumpy(3)
    Q = K.grid_points(V)
    assert K.grid_match(Q, Q[::-1]) is not None
    Q2 = Q.copy()
    Q2[1] = Q2[0]  # two vertices, one grid point
    assert K.grid_match(Q2, Q2) is None
    assert K.grid_match(Q, Q + 0.5) is None and K.grid_match(Q, Q + [[0, 0, 1]]) is None
    calls = []
    monkeypatch.setattr(K, "grid_points", lambda V: Q2)
    monkeypatch.setattr(K, "_match", lambda V, P, f=K._match: calls.append(1) or f(V, P))
    blob, perm, faces = K.encode_connectivity(V, F)
    key = lambda G: set(map(tuple, np.sort(G, axis=1).tolist()))  # noqa: E731
    assert calls and key(perm[faces]) == key(F)


def test_patch_bases_do_not_depend_on_when_lapack_is_loaded():
    # A fresh process: the first bases once differed in their last bits from
    # later ones (scipy's LAPACK loaded inside the thread limit, so unlimited).
    import subprocess
    import sys

    code = ("import numpy as np, sys; sys.path.insert(0, 'tests'); from conftest import icosphere; "
            "from spectral_relief import compression as C; V, F = icosphere(4); "
            "B = [C.patch_bases(V.shape[0], F, k=600, patch_size=200) for _ in range(2)]; "
            "print(all(np.array_equal(a, b) for a, b in zip(B[0].vectors, B[1].vectors) "
            "if a is not None))")
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         env={**__import__("os").environ, "PYTHONPATH": str(root)})
    assert out.stdout.strip() == "True", out.stderr[-500:]


def test_vertex_match_is_the_nearest_input_vertex():
    from scipy.spatial import cKDTree

    from spectral_relief.compression.connectivity import _match

    rng = np.random.default_rng(3)
    V = rng.random((500, 3))
    P = V[rng.permutation(500)] + 1e-7 * rng.standard_normal((500, 3))
    perm, d = _match(V, P)
    ref_d, ref = cKDTree(V).query(P)
    assert np.array_equal(perm, ref) and np.allclose(d, ref_d) and np.allclose(V[perm], P, atol=1e-6)
