"""The envelope's map points seen through an opening of the figure (behind the plane)."""

import numpy as np

from spectral_relief.relief import ReliefParams, high_relief
from spectral_relief.relief.envelope_map import openings
from conftest import grid


def test_openings_keeps_only_enclosed_regions_seen_across_a_discontinuity():
    n, pixel = 60, 0.1
    yy, xx = np.mgrid[:n, :n]
    hit = np.ones((n, n), bool)
    h = np.ones((n, n))
    # an enclosed slot seen across a jump (a gap between a lid and its rim)
    h[10:14, 10:30] = -3.0
    # an enclosed dip that crosses the plane smoothly (the plane cuts a bowl)
    r = np.hypot(yy - 40, xx - 40)
    bowl = r < 8
    h[bowl] = 0.05 * (r[bowl] - 4.0)
    # behind the plane next to a point without a hit (a sliver at the outline)
    hit[50:, :5] = False
    h[45:50, :5] = -3.0
    # behind the plane at the map's border
    h[:, -2:] = -3.0
    got = openings(hit, h, pixel, silhouette=5.0)
    assert got[10:14, 10:30].all()
    assert got.sum() == 4 * 20
    assert not (got & bowl).any()


def test_nothing_behind_the_plane_means_no_openings():
    h = np.ones((20, 30))
    assert not openings(np.ones(h.shape, bool), h, 0.1, 5.0).any()


def plate_over_pit(n=41, hole=0.2):
    """A bump with a square hole at its top over a wider pit (an undercut): one part,
    no vertex of the pit seen from the front, its floor, behind the relief plane,
    seen through the hole."""
    V, F = grid(n, n, size=2.0)
    V[:, :2] -= 1.0
    c = V[F].mean(axis=1)
    F = F[~((np.abs(c[:, 0]) < hole) & (np.abs(c[:, 1]) < hole))]
    loop = np.flatnonzero(np.isclose(np.max(np.abs(V[:, :2]), axis=1), hole))
    loop = loop[np.argsort(np.arctan2(V[loop, 1], V[loop, 0]))]
    m = len(loop)
    top = np.arange(m)
    base, nxt = len(V) + top, (top + 1) % m
    walls = np.r_[np.c_[loop[top], base[nxt], loop[nxt]], np.c_[loop[top], base, base[nxt]]]
    floor = np.c_[np.full(m - 2, base[0]), base[2:], base[1:-1]]
    x, y = V[:, 0], V[:, 1]
    V[:, 2] = 0.2 * np.cos(np.pi * x / 2) ** 2 * np.cos(np.pi * y / 2) ** 2
    V = np.vstack([V, np.c_[2.0 * V[loop, :2], np.full(m, -1.0)]])
    return V, np.vstack([F, walls, floor]).astype(np.int64), len(V) - m


def test_a_gap_onto_surface_behind_the_plane_leaves_no_moat():
    """The teapot seen from the top: through the gap between lid and rim the rays
    hit the inside of the pot, behind the plane.  The surface around the gap keeps
    rising to it as the input does (as background it held the gap at the plane
    and dug a moat around it: the rim came down to half the depth)."""
    V, F, n = plate_over_pit()
    depth = 0.1
    res = high_relief(V, F, params=ReliefParams(envelope_resolution=200, depth=depth,
                                                perspective=False, view="front"))
    assert res.metrics["envelope"]["opening_points"] > 0
    z = res.surface.vertices[res.vertex_map[:n], 2]
    used = np.zeros(n, bool)
    used[F[F < n]] = True
    rim = used & np.isclose(np.max(np.abs(V[:n, :2]), axis=1), 0.2)
    # the rim is the input's highest ring (its corners lower): so in the relief
    assert z[rim].max() >= 0.99 * depth
    assert np.all(z[rim] >= 0.9 * depth * V[:n][rim, 2] / V[:n][rim, 2].max())
    # along y = 0 the relief rises monotonically from the outline to the gap
    row = np.flatnonzero(used & (np.abs(V[:n, 1]) < 1e-9) & (V[:n, 0] < 0))
    row = row[np.argsort(V[row, 0])]
    assert np.all(np.diff(z[row]) >= -1e-3 * depth)
