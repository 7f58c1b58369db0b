import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from spectral_relief import Mesh, MeshError, MeshFileError
from spectral_relief.meshio.io import MeshWarning, atomic_path, load, save
from conftest import BAD, icosphere


@pytest.fixture
def sphere():
    V, F = icosphere(2)
    rng = np.random.default_rng(1)
    return Mesh(V * (1 + 0.1 * rng.random((len(V), 1))), F, name="s")


@pytest.mark.parametrize("ext,binary,tol", [
    ("obj", True, 1e-12), ("ply", True, 0.0), ("ply", False, 1e-12),
    ("off", True, 1e-12), ("stl", True, 1e-6), ("stl", False, 1e-6)])
def test_round_trip(tmp_path, sphere, ext, binary, tol):
    p = save(sphere, tmp_path / f"m.{ext}", binary=binary)
    back = load(p)
    assert back.n_vertices == sphere.n_vertices
    assert back.n_faces == sphere.n_faces
    if ext == "stl":
        # STL stores corners per facet (float32): compare the triangles themselves.
        np.testing.assert_allclose(back.V[back.F], sphere.V[sphere.F], atol=tol)
    else:
        np.testing.assert_allclose(back.V, sphere.V, atol=tol, rtol=0)
        np.testing.assert_array_equal(back.F, sphere.F)
    assert list(tmp_path.iterdir()) == [p]  # no temporary left behind


def test_obj_keeps_vertex_order_and_unreferenced(tmp_path):
    # Vertices deliberately out of face order, plus an unreferenced one.
    text = "v 5 5 5\nv 0 0 0\nv 0 1 0\nv 1 0 0\nf 2 4 3\n"
    p = tmp_path / "a.obj"
    p.write_text(text)
    m = load(p)
    np.testing.assert_array_equal(m.V[0], [5, 5, 5])
    np.testing.assert_array_equal(m.F, [[1, 3, 2]])


def test_stl_corners_merged_by_exact_equality_in_first_use_order(tmp_path):
    tri = ("facet normal 0 0 1\n outer loop\n  vertex {}\n  vertex {}\n  vertex {}\n"
           " endloop\nendfacet\n")
    text = ("solid t\n" + tri.format("0 0 0", "1 0 0", "0 1 0")
            + tri.format("1 0 0", "1 1 0", "0 1 0") + "endsolid t\n")
    p = tmp_path / "t.stl"
    p.write_text(text)
    m = load(p)
    assert m.n_vertices == 4
    np.testing.assert_array_equal(m.F, [[0, 1, 2], [1, 3, 2]])
    np.testing.assert_array_equal(m.V[:3], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_quads_are_triangulated(tmp_path):
    p = tmp_path / "q.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    m = load(p)
    assert m.n_faces == 2 and m.n_vertices == 4


@pytest.mark.parametrize("fname", sorted(BAD))
def test_bad_files_raise_one_clear_error(tmp_path, fname):
    data, msg = BAD[fname]
    p = tmp_path / fname
    p.write_bytes(data)
    with pytest.raises(MeshError) as info:
        load(p)
    text = str(info.value)
    assert msg in text
    assert str(p) in text and "\n" not in text


def test_missing_file(tmp_path):
    with pytest.raises(MeshFileError, match="no such file"):
        load(tmp_path / "nope.obj")


def test_degenerate_faces_dropped_by_reader_warn(tmp_path):
    p = tmp_path / "d.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 1 2\n")
    with pytest.warns(MeshWarning, match="dropped 1 of 2 faces"):
        m = load(p)
    assert m.n_faces == 1 and m.n_vertices == 3


def test_save_is_atomic_on_failure(tmp_path, sphere):
    target = tmp_path / "keep.ply"
    target.write_bytes(b"old content")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("interrupted")
    assert target.read_bytes() == b"old content"
    assert sorted(os.listdir(tmp_path)) == ["keep.ply"]


def test_save_errors(tmp_path, sphere):
    with pytest.raises(MeshFileError, match="unknown mesh format"):
        save(sphere, tmp_path / "x.abc")
    with pytest.raises(MeshFileError, match="does not exist"):
        save(sphere, tmp_path / "no" / "x.ply")


@pytest.mark.parametrize("ext", [".ply", ".stl"])
def test_numpy_binary_writers_match_pymeshlabs(tmp_path, ext):
    """save's numpy writers (binary PLY, STL) against pymeshlab's writer: the
    same mesh when read back."""
    from spectral_relief.meshio import meshlab as _meshlab
    from spectral_relief.meshio.io import load, save

    V, F = icosphere(2)
    V = V * 3.7 + 0.25
    ours = save((V, F), tmp_path / f"ours{ext}")
    ms = _meshlab.meshset_from_arrays(V, F)
    ms.save_current_mesh(str(tmp_path / f"ref{ext}"), binary=True)
    a, b = load(ours), load(tmp_path / f"ref{ext}")
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_allclose(a.vertices, b.vertices, rtol=0, atol=0 if ext == ".ply" else 1e-6)
    if ext == ".ply":
        np.testing.assert_array_equal(a.vertices, V)  # doubles: exact


def test_stl_writer_bytes_are_the_facets_with_unit_normals(tmp_path):
    """write_stl_binary against a record-by-record reference: per facet, the float64
    cross product of its edges divided by its length (zero for a zero-area facet),
    then the corners, as float32; a degenerate facet and a tiny one included."""
    import struct

    from spectral_relief.meshio.writers import write_stl_binary

    V, F = icosphere(1)
    V = np.vstack([V * 3.7 + 0.25, [[2.0, 0, 0], [1e-300, 0, 0]]])
    n = V.shape[0]
    F = np.vstack([F, [[0, 1, 1], [0, 2, n - 2], [1, n - 1, 1], [0, 0, 0]]])
    write_stl_binary(tmp_path / "m.stl", V, F)
    ref = [b"binary STL written by spectral_relief".ljust(80, b" "), struct.pack("<I", len(F))]
    for f in F:
        c = V[f]
        nrm = np.cross(c[1] - c[0], c[2] - c[0])
        length = np.linalg.norm(nrm)
        nrm = nrm / length if length > 0 else np.zeros(3)
        ref.append(np.concatenate([nrm, c.reshape(-1)]).astype("<f4").tobytes() + b"\0\0")
    data = (tmp_path / "m.stl").read_bytes()
    assert data == b"".join(ref)
    assert data[-50:-38] == bytes(12)  # the facet of one repeated corner: a zero normal


def _ply_bytes(V, F, *, order="<", vtype="f8", extra_vertex=False, counts=None, itype="i4"):
    names = {"f4": "float", "f8": "double"}
    fmt = "binary_little_endian" if order == "<" else "binary_big_endian"
    head = [f"ply\nformat {fmt} 1.0\nelement vertex {len(V)}"]
    vfields = [(c, order + vtype) for c in "xyz"] + ([("red", "u1")] if extra_vertex else [])
    head += [f"property {names[vtype]} {c}" for c in "xyz"]
    if extra_vertex:
        head.append("property uchar red")
    head += [f"element face {len(F)}",
             f"property list uchar {'int' if itype == 'i4' else 'uint'} vertex_indices",
             "end_header\n"]
    vert = np.zeros(len(V), dtype=vfields)
    for k, c in enumerate("xyz"):
        vert[c] = V[:, k]
    face = np.zeros(len(F), dtype=[("n", "u1"), ("i", order + itype, (3,))])
    face["n"] = 3 if counts is None else counts
    face["i"] = F
    return "\n".join(head).encode() + vert.tobytes() + face.tobytes()


@pytest.mark.parametrize("kind", ["le-double", "be-float", "le-float-extra", "be-uint"])
def test_plain_binary_ply_reads_as_pymeshlab_does(tmp_path, sphere, kind):
    """The numpy reader (io.load's fast path) gives pymeshlab's arrays exactly."""
    from spectral_relief.meshio import meshlab as _meshlab
    from spectral_relief.meshio.plyread import read_simple_ply

    opts = {"le-double": {}, "be-float": dict(order=">", vtype="f4"),
            "le-float-extra": dict(vtype="f4", extra_vertex=True),
            "be-uint": dict(order=">", vtype="f4", itype="u4")}[kind]
    p = tmp_path / "m.ply"
    p.write_bytes(_ply_bytes(sphere.V, sphere.F, **opts))
    fast = read_simple_ply(p)
    assert fast is not None
    ms = _meshlab.pymeshlab().MeshSet()
    ms.load_new_mesh(str(p))
    V, F = _meshlab.arrays_from_meshset(ms, compact=False)
    np.testing.assert_array_equal(fast.vertices, V)
    np.testing.assert_array_equal(fast.faces, F)
    back = load(p)
    np.testing.assert_array_equal(back.V, V)


def test_plain_ply_big_endian_double(tmp_path, sphere):
    """Big-endian doubles: read as written (pymeshlab 2025.7 swaps their halves)."""
    p = tmp_path / "m.ply"
    p.write_bytes(_ply_bytes(sphere.V, sphere.F, order=">"))
    back = load(p)
    np.testing.assert_array_equal(back.V, sphere.V)
    np.testing.assert_array_equal(back.F, sphere.F)


def test_plain_ply_reader_leaves_other_files_to_pymeshlab(tmp_path, sphere):
    from spectral_relief.meshio.plyread import read_simple_ply

    V, F = sphere.V, sphere.F
    p = tmp_path / "m.ply"
    F2 = F.copy()
    F2[0, 1] = F2[0, 0]  # a repeated vertex: pymeshlab drops the face, load warns
    p.write_bytes(_ply_bytes(V, F2))
    assert read_simple_ply(p) is None
    V2 = V.copy()
    V2[3, 0] = np.nan  # pymeshlab drops the vertex, load stops with an error
    p.write_bytes(_ply_bytes(V2, F))
    assert read_simple_ply(p) is None
    p.write_bytes(_ply_bytes(V, F) + b"\0")  # trailing bytes
    assert read_simple_ply(p) is None
    save(sphere, p, binary=False)  # ascii
    assert read_simple_ply(p) is None
