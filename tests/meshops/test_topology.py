import numpy as np

from spectral_relief.meshops import fans
from spectral_relief.meshops import topology as T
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


def test_fan_walk_matches_corner_graph():
    """The walk around the vertices (edges with at most two faces) counts the
    same non-manifold vertices as the corner graph, on pinched, flipped and
    cut meshes."""
    from conftest import grid

    rng = np.random.default_rng(0)
    tested = 0
    for trial in range(600):
        V, F = icosphere(int(rng.integers(0, 2))) if trial % 3 == 0 else \
            grid(int(rng.integers(2, 6)), int(rng.integers(2, 6)))
        F, n = F.copy(), len(V)
        if rng.random() < 0.6:
            F = F[rng.random(len(F)) > 0.3 * rng.random()]
        if rng.random() < 0.5:
            flip = rng.random(len(F)) < 0.3
            F[flip] = F[flip][:, ::-1]
        if rng.random() < 0.5:  # a second copy, pinched to the first at a few vertices
            F, n = np.vstack([F, F + n]), 2 * n
            for _ in range(int(rng.integers(1, 4))):
                F[F == rng.integers(n // 2, n)] = rng.integers(0, n // 2)
        if len(F) == 0:
            continue
        key, _ = T._edge_keys(F)
        order = np.argsort(key)
        ks = key[order]
        runs = np.diff(np.flatnonzero(np.r_[True, ks[1:] != ks[:-1], True]))
        if runs.max() > 2 or np.any((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2])
                                    | (F[:, 0] == F[:, 2])):
            continue
        tested += 1
        assert fans._split_fans_by_walk(n, F, order, ks) == fans._split_fans_by_graph(n, F, order, ks)
    assert tested > 300
