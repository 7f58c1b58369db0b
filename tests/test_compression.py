"""Tests of spectral_relief.compression (Karni-Gotsman coder, .srz files)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import icosphere, shared_mesh
from spectral_relief import compression as C
from spectral_relief.errors import MeshFileError, ParameterError


def _bumpy(sub=3):
    V, F = icosphere(sub)
    r = 1 + 0.1 * np.sin(3 * V[:, 0]) * np.cos(2 * V[:, 1])
    return V * r[:, None], F


def test_partition_covers_and_is_deterministic():
    V, F = icosphere(4)  # 2562 vertices
    lab = C.partition(V.shape[0], F, patch_size=300)
    assert lab.min() == 0 and lab.max() + 1 == round(2562 / 300)
    sizes = np.bincount(lab)
    assert sizes.min() > 100 and sizes.max() < 700
    assert np.array_equal(lab, C.partition(V.shape[0], F, patch_size=300))


def test_partition_gives_every_component_a_patch():
    V1, F1 = icosphere(3)
    V2, F2 = icosphere(2)
    F = np.vstack([F1, F2 + V1.shape[0]])
    lab = C.partition(V1.shape[0] + V2.shape[0], F, patch_size=200)
    assert set(lab[:V1.shape[0]]).isdisjoint(lab[V1.shape[0]:])


def test_decode_equals_quantised_reconstruction(tmp_path):
    V, F = _bumpy(3)  # 642 vertices, 6 patches
    rep = C.compress(V, F, tmp_path / "a.srz", k=120, bits=8, patch_size=100)
    assert rep["n_patches"] == 6
    V2, F2 = C.decompress(tmp_path / "a.srz")
    assert np.array_equal(F2, F)
    assert np.array_equal(V2, rep["reconstruction"])
    # and the file's size is what the report says
    assert (tmp_path / "a.srz").stat().st_size == rep["bytes"]


def test_reconstruction_matches_independent_projection():
    # Second implementation: one patch, basis by numpy's eigh of the graph Laplacian.
    V, F = _bumpy(2)  # 162 vertices
    n = V.shape[0]
    k = 40
    enc = C.encode(V, F, k=k, bits=24, patch_size=n)
    A = np.zeros((n, n))
    for a, b in [(0, 1), (1, 2), (2, 0)]:
        A[F[:, a], F[:, b]] = A[F[:, b], F[:, a]] = 1
    w, U = np.linalg.eigh(np.diag(A.sum(1)) - A)
    ref = U[:, :k] @ (U[:, :k].T @ V)
    # 24-bit quantisation is far below this tolerance; degenerate eigenvalues
    # at the cut would break this, so check the cut is a gap first
    assert w[k] - w[k - 1] > 1e-6
    np.testing.assert_allclose(enc.reconstruction, ref, atol=1e-5)


def test_all_coefficients_near_lossless():
    V, F = _bumpy(2)
    enc = C.encode(V, F, k=V.shape[0], bits=24, patch_size=60)
    assert C.rms_error(V, enc.reconstruction) < 1e-6
    assert C.kg_error(V, enc.reconstruction, F) < 1e-7


def test_rate_and_distortion_fall_and_rise_with_k(tmp_path):
    V, F = _bumpy(4)
    B = C.patch_bases(V.shape[0], F, patch_size=500)
    r1 = C.compress(V, F, tmp_path / "1.srz", k=100, bits=8, bases=B)
    r2 = C.compress(V, F, tmp_path / "2.srz", k=400, bits=8, bases=B)
    assert r1["bits_per_vertex"] < r2["bits_per_vertex"]
    assert r1["rms_error"] > r2["rms_error"]
    assert r2["rms_error"] < 0.01 and r2["bits_per_vertex"] < 4


def test_external_connectivity(tmp_path):
    V, F = _bumpy(3)
    rep = C.compress(V, F, tmp_path / "b.srz", k=100, bits=10, patch_size=200, embed_faces=False)
    with pytest.raises(ParameterError):
        C.decompress(tmp_path / "b.srz")
    with pytest.raises(ParameterError):
        C.decompress(tmp_path / "b.srz", faces=F[::-1])
    V2, _ = C.decompress(tmp_path / "b.srz", faces=F)
    assert np.array_equal(V2, rep["reconstruction"])
    assert rep["bytes"] == rep["geometry_bytes"]


def test_bad_files_and_parameters(tmp_path):
    (tmp_path / "x.srz").write_bytes(b"nope")
    with pytest.raises(MeshFileError):
        C.decompress(tmp_path / "x.srz")
    V, F = _bumpy(1)
    with pytest.raises(ParameterError):
        C.encode(V, F, k=0, bits=8)
    with pytest.raises(ParameterError):
        C.encode(V, F, k=5, bits=1)
    good = tmp_path / "g.srz"
    C.compress(V, F, good, k=10, bits=8)
    data = bytearray(good.read_bytes())
    data[-5] ^= 0xFF  # inside the zlib stream of the faces
    (tmp_path / "c.srz").write_bytes(bytes(data))
    with pytest.raises(MeshFileError):
        C.decompress(tmp_path / "c.srz")


@given(st.integers(2, 24), st.lists(st.integers(0, 2 ** 24 - 1), min_size=0, max_size=50))
@settings(max_examples=60, deadline=None)
def test_bit_packing_round_trip(bits, values):
    codes = np.array(values, dtype=np.uint32) & np.uint32((1 << bits) - 1)
    out = C._unpack(C._pack(codes, bits), bits, codes.size)
    assert np.array_equal(out, codes)


def test_errors_reference_values():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2]])
    diag = np.sqrt(2.0)
    assert C.rms_error(V, V + [0.3, 0.4, 0.0]) == pytest.approx(0.5 / diag)
    assert C.kg_error(V, V, F) == 0
    # pure translation: GL unchanged, only the geometric term
    assert C.kg_error(V, V + [0.0, 0.0, 1.0], F) == pytest.approx(np.sqrt(3.0) / 6)


@pytest.mark.meshes
@pytest.mark.slow
def test_horse_four_bits_per_vertex(tmp_path):
    from spectral_relief.io import load

    m = load(shared_mesh("horse.ply"))
    rep = C.compress(m.vertices, m.faces, tmp_path / "h.srz", k=m.n_vertices // 10, bits=8)
    assert rep["bits_per_vertex"] <= 4.0
    assert rep["rms_error"] < 0.01
    V2, F2 = C.decompress(tmp_path / "h.srz")
    assert np.array_equal(V2, rep["reconstruction"]) and np.array_equal(F2, m.faces)


def test_cli_compress_decompress(tmp_path, capsys):
    import json

    import spectral_relief as sr
    from spectral_relief.cli import main

    V, F = _bumpy(3)
    sr.save(sr.Mesh(V, F), tmp_path / "m.ply")
    assert main(["compress", str(tmp_path / "m.ply"), "-o", str(tmp_path / "m.srz"), "-k", "100",
                 "--bits", "8", "--patch-size", "200", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_patches"] == 3 and rep["bits_per_vertex"] < 3 * 100 * 8 / V.shape[0] + 1
    assert main(["decompress", str(tmp_path / "m.srz"), "-o", str(tmp_path / "d.ply")]) == 0
    d = sr.load(tmp_path / "d.ply")
    assert d.n_vertices == V.shape[0] and np.array_equal(d.faces, F)
    assert C.rms_error(V, d.vertices) == pytest.approx(rep["rms_error"], rel=1e-5)  # float32 in PLY
    assert main(["decompress", str(tmp_path / "nope.srz"), "-o", str(tmp_path / "e.ply")]) == 1
