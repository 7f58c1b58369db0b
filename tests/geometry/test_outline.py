"""The outline of a mesh seen from +z, from its own edges."""

import numpy as np
import pytest

from spectral_relief import MeshError
from spectral_relief.geometry.outline import contour_edges, edge_loops, outline_polygons
from conftest import grid, icosphere


def area(P):
    return 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])


def test_flat_sheet_outline_is_its_boundary():
    V, F = grid(6, 5, size=2.0)
    E = contour_edges(V, F)
    assert E.shape[0] == 2 * (5 + 4)            # the free boundary, once
    (P,) = outline_polygons(V, F)
    assert area(P) == pytest.approx(4.0)        # counter-clockwise, the square
    # Seen from below (the sheet flipped) the outline is the same.
    (Q,) = outline_polygons(V * [1, 1, -1], F[:, ::-1])
    assert area(Q) == pytest.approx(4.0)


def test_sphere_silhouette_counts_twice_and_fills_once():
    V, F = icosphere(3)
    E = contour_edges(V, F)
    loops = edge_loops(E)
    assert sum(len(L) for L in loops) == E.shape[0]
    assert len(loops) == 2 and len(loops[0]) == len(loops[1])
    (P,) = outline_polygons(V, F)
    # The silhouette of the faceted sphere: its area is the convex hull's of
    # the projected vertices (a convex body).
    from scipy.spatial import ConvexHull

    assert area(P) == pytest.approx(ConvexHull(V[:, :2]).volume, rel=1e-9)


def test_overlapping_sheets_unite_and_keep_a_hole():
    V1, F1 = grid(3, 3, size=2.0)
    V2 = V1 + [1.0, 1.0, 0.5]                   # overlaps a quarter, in front
    V3 = V1 * [2.5, 2.5, 1] + [5.0, 0, 0]       # far away, separate
    V = np.vstack([V1, V2, V3])
    F = np.vstack([F1, F1 + 9, F1 + 18])
    polys = outline_polygons(V, F)
    assert sum(area(p) for p in polys) == pytest.approx(4 + 4 - 1 + 25)
    # An annulus: the hole is a clockwise contour.
    th = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    ring = np.concatenate([np.stack([np.cos(th), np.sin(th), 0 * th], 1),
                           np.stack([2 * np.cos(th), 2 * np.sin(th), 0 * th], 1)])
    i = np.arange(32)
    j = (i + 1) % 32
    F = np.concatenate([np.stack([i, 32 + i, 32 + j], 1), np.stack([i, 32 + j, j], 1)])
    polys = outline_polygons(ring, F)
    assert sorted(np.sign([area(p) for p in polys])) == [-1, 1]


def test_edge_loops_errors_and_edge_on_faces():
    assert edge_loops(np.zeros((0, 2), int)) == []
    with pytest.raises(MeshError, match="closed loops"):
        edge_loops([[0, 1], [1, 2]])
    V = np.array([[0, 0, 0.0], [1, 0, 0], [0, 0, 1]])
    assert contour_edges(V, [[0, 1, 2]]).shape == (0, 2)
    with pytest.raises(MeshError, match="no area"):
        outline_polygons(V, [[0, 1, 2]])
