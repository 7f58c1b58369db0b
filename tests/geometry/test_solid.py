import numpy as np
import pytest

from spectral_relief import ParameterError
from spectral_relief.meshops import topology
from spectral_relief.geometry.printable import relief_solid
from spectral_relief.geometry.solid import clip_at_plane, is_watertight
from conftest import icosphere


def test_clip_sphere_cuts_cleanly():
    V, F = icosphere(3)
    V = V + [0, 0, 0.3]
    r = clip_at_plane(V, F)
    assert r.vertices[:, 2].min() >= 0.0
    assert topology.non_manifold_edge_count(r.faces) == 0
    # The only boundary is the cut, and it lies on the plane.
    edges, counts = topology.edge_face_counts(r.faces)
    b = edges[counts == 1]
    assert b.size and np.allclose(r.vertices[b.reshape(-1), 2], 0.0)
    # Kept vertices map to themselves.
    k = np.flatnonzero(r.kept)
    np.testing.assert_array_equal(r.vertices[r.vertex_map[k]], V[k])
    assert np.all(r.kept == (V[:, 2] >= 0))
    # The cut area matches the analytic cap: 2 pi R h with h = 1.3.
    from spectral_relief.meshops.normals import face_areas

    assert face_areas(r.vertices, r.faces).sum() == pytest.approx(2 * np.pi * 1.3, rel=0.02)


def test_clip_drops_faces_with_a_repeated_corner():
    # In front of the plane or cut, a face with a repeated vertex has no area
    # and is not kept; with check=False (the pipeline's call) the same.
    V = np.array([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0], [1, 1, -1.0]])
    F = np.array([[0, 1, 2], [0, 0, 1], [1, 3, 3], [2, 1, 3]])
    for check in (True, False):
        r = clip_at_plane(V, F, check=check)
        assert np.all((r.faces[:, 0] != r.faces[:, 1]) & (r.faces[:, 1] != r.faces[:, 2])
                      & (r.faces[:, 2] != r.faces[:, 0]))
        assert r.faces.shape[0] == 3  # the front face and the quad left of the cut one


def test_clip_keeps_orientation():
    V = np.array([[0, 0, 1.0], [1, 0, -1.0], [0, 1, -1.0]])
    r = clip_at_plane(V, [[0, 1, 2]])
    n_in = np.cross(V[1] - V[0], V[2] - V[0])
    Vc, Fc = r.vertices, r.faces
    n_out = np.cross(Vc[Fc[0, 1]] - Vc[Fc[0, 0]], Vc[Fc[0, 2]] - Vc[Fc[0, 0]])
    assert n_in @ n_out > 0 and r.cut_vertices == 2


def test_solid_is_watertight_and_on_the_plate():
    V, F = icosphere(3)
    V = V + [0, 0, 0.5]
    r = clip_at_plane(V, F)
    Vs, Fs = relief_solid(r.vertices, r.faces, base=0.25, resolution=64)
    assert is_watertight(Vs, Fs)
    assert Vs[:, 2].min() == pytest.approx(-0.25)
    assert Vs[:, 2].max() == pytest.approx(1.5, abs=0.01)
    # Outward orientation: positive signed volume.
    a, b, c = Vs[Fs[:, 0]], Vs[Fs[:, 1]], Vs[Fs[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    assert vol > 0
    with pytest.raises(ParameterError):
        relief_solid(r.vertices, r.faces, base=0.0)


def test_clip_with_vertices_on_the_plane_makes_no_duplicates_or_slivers():
    from spectral_relief.meshops.normals import face_areas

    V = np.array([[0, 0, 0], [1, 0, 1], [0, 1, -1], [1, 1, 1.0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    r = clip_at_plane(V, F)
    assert np.unique(r.vertices, axis=0).shape[0] == r.vertices.shape[0]
    assert face_areas(r.vertices, r.faces).min() > 0
    assert r.vertices[:, 2].min() == 0.0
