import numpy as np

from spectral_relief import topology as T
from conftest import grid, icosphere


def test_closed_sphere():
    V, F = icosphere(2)
    assert T.boundary_edge_count(F) == 0
    assert T.non_manifold_edge_count(F) == 0
    assert T.non_manifold_vertex_count(len(V), F) == 0
    assert T.euler_characteristic(len(V), F) == 2
    assert T.unique_edges(F).shape[0] == 3 * F.shape[0] // 2


def test_grid_boundary_and_components():
    V, F = grid(5, 4)
    assert T.boundary_edge_count(F) == 2 * (4 + 3)
    count, labels = T.face_components(len(V), F)
    assert count == 1 and labels.shape == (F.shape[0],)


def test_bowtie_is_two_edge_components_one_vertex_component():
    # Two triangles sharing only vertex 0: a non-manifold vertex.
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    F = np.array([[0, 1, 2], [0, 3, 4]])
    assert T.face_components(5, F)[0] == 2
    assert T.face_components(5, F, connectivity="vertex")[0] == 1
    assert T.non_manifold_vertex_count(5, F) == 1
    assert T.vertex_components(5, F)[0] == 1


def test_non_manifold_edge():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    edges, counts = T.edge_face_counts(F)
    assert counts.max() == 3
    assert T.non_manifold_edge_count(F) == 1


def test_unreferenced_vertex_is_its_own_component():
    V, F = icosphere(1)
    n = len(V) + 1
    count, labels = T.vertex_components(n, F)
    assert count == 2 and labels[-1] != labels[0]
