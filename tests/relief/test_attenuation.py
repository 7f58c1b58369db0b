import numpy as np
import pytest

from spectral_relief import ParameterError
from spectral_relief.relief.attenuation import (attenuation_points, cluster_xy, migrate,
                                         migration_factors, visible_vertices)
from conftest import grid


def two_layers():
    """A 2x2 square at z = 0 and a smaller square at z = 1 over its middle."""
    V0, F0 = grid(21, 21, size=2.0)
    V0[:, :2] -= 1.0
    V1, F1 = grid(5, 5, size=0.8)
    V1[:, :2] -= 0.4
    V1[:, 2] = 1.0
    return np.vstack([V0, V1]), np.vstack([F0, F1 + len(V0)]), len(V0)


def test_visibility_known_hidden_set():
    V, F, n0 = two_layers()
    H = 50.0
    vis = visible_vertices(V, F, [0.0, 0.0, H])
    # A lower vertex is hidden when its ray crosses z = 1 inside the upper square.
    s = (H - 1.0) / H
    inside = np.all(np.abs(V[:n0, :2] * s) < 0.4, axis=1)
    on_edge = np.any(np.isclose(np.abs(V[:n0, :2] * s), 0.4, atol=0.02), axis=1)
    sel = ~on_edge
    np.testing.assert_array_equal(vis[:n0][sel], ~inside[sel])
    assert vis[n0:].all()
    assert inside.sum() > 10  # the test has a hidden set to find


def test_kmeans_selection_is_visible_closest_per_cluster():
    rng = np.random.default_rng(3)
    n, k = 2000, 12
    xy = rng.random((n, 2))
    depth = rng.random(n)
    visible = rng.random(n) < 0.5
    labels = cluster_xy(xy, k, seed=1)
    assert labels.min() == 0 and labels.max() == k - 1
    np.testing.assert_array_equal(labels, cluster_xy(xy, k, seed=1))  # reproducible
    clusters, verts = attenuation_points(depth, labels, visible, k)
    assert clusters.size == np.unique(labels[visible]).size
    for c, v in zip(clusters, verts):
        members = np.flatnonzero((labels == c) & visible)
        assert visible[v] and labels[v] == c
        assert depth[v] == depth[members].min()


def test_attenuation_point_ties_go_to_the_lowest_index():
    # Quantised depths make ties in every cluster: the definition (smallest
    # depth, then lowest index) checked by brute force.
    rng = np.random.default_rng(8)
    n, k = 3000, 9
    depth = rng.integers(0, 4, n).astype(float)
    labels = rng.integers(0, k, n)
    visible = rng.random(n) < 0.7
    clusters, verts = attenuation_points(depth, labels, visible, k)
    want = []
    for c in range(k):
        members = np.flatnonzero((labels == c) & visible)
        if members.size:
            want.append((c, members[np.argmin(depth[members])]))  # argmin: first of the ties
    assert [(int(c), int(v)) for c, v in zip(clusters, verts)] == want


def test_attenuation_points_any_labels_and_nan_depth_last():
    depth = np.array([np.nan, 2.0, 1.0, np.nan, 5.0, 3.0])
    labels = np.array([-4, -4, -4, 7, 7, 7])
    visible = np.ones(6, bool)
    clusters, verts = attenuation_points(depth, labels, visible, 2)
    assert clusters.tolist() == [-4, 7] and verts.tolist() == [2, 5]


def test_cluster_without_visible_vertex_gets_none():
    depth = np.array([1.0, 2.0, 3.0, 4.0])
    labels = np.array([0, 0, 1, 1])
    visible = np.array([False, True, False, False])
    clusters, verts = attenuation_points(depth, labels, visible, 2)
    assert clusters.tolist() == [0] and verts.tolist() == [1]


def test_migration_hand_computed():
    # Cluster 0: visible depths 1, 3 -> c = 1, mu = 2, g = 1
    # Cluster 1: visible depths 2, 2 -> c = 2, mu = 2, g = 0
    # Cluster 2: visible depths 1, 9 -> c = 1, mu = 5, g = 4
    depth = np.array([1, 3, 2, 2, 1, 9.0])
    labels = np.array([0, 0, 1, 1, 2, 2])
    visible = np.ones(6, bool)
    att = migrate(depth, labels, visible, 3, beta=0.5)
    np.testing.assert_allclose(att.g, [1, 0, 4])
    f = np.log1p(np.array([1, 0, 4.0])) / np.log1p(4.0)
    np.testing.assert_allclose(att.f, f)
    np.testing.assert_allclose(att.new_depth, (1 - f) * 0.5 * np.array([1, 2, 1.0]))
    assert att.new_depth[2] == pytest.approx(0.0)  # the roughest goes to the plane
    # Per-cluster beta.
    att2 = migrate(depth, labels, visible, 3, beta=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(att2.new_depth, (1 - f) * np.array([0.1, 0.2, 0.3]) * [1, 2, 1])


def test_equal_g_means_no_pull():
    np.testing.assert_array_equal(migration_factors([2.0, 2.0, 2.0]), [0, 0, 0])
    depth = np.array([1.0, 2.0, 5.0, 6.0])
    att = migrate(depth, np.array([0, 0, 1, 1]), np.ones(4, bool), 2, beta=0.1)
    np.testing.assert_allclose(att.new_depth, [0.1, 0.5])


def test_bad_parameters():
    with pytest.raises(ParameterError):
        cluster_xy(np.zeros((3, 2)), 4)
    with pytest.raises(ParameterError):
        migrate(np.ones(3), np.zeros(3, int), np.ones(3, bool), 1, beta=0.0)
