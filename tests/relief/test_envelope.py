"""The envelope method (the default high relief): budget, image, fidelity, parts, cavities."""

import numpy as np
import pytest

from spectral_relief.geometry.raycast import RayCaster
from spectral_relief.relief import ReliefParams, ReliefSession, high_relief
from spectral_relief.relief.envelope import compress_envelope, envelope_relief
from spectral_relief.relief.envelope_map import front_map
from conftest import grid, icosphere

DOWN = np.array([0.0, 0.0, -1.0])


def bumpy_field(n=60, amp=0.2):
    """A height field over [-1, 1]^2 that is 0 on its border (the bas relief's
    background level), with a large bump and a small ripple."""
    V, F = grid(n, n, size=2.0)
    V[:, :2] -= 1.0
    x, y = V[:, 0], V[:, 1]
    V[:, 2] = amp * np.cos(np.pi * x / 2) ** 2 * np.cos(np.pi * y / 2) ** 2 * (1 + 0.2 * np.sin(5 * x))
    return V, F


def tube(radius=1.0, y0=-2.0, y1=0.0, nt=64, ny=24):
    """An open cylinder along y."""
    t = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    ys = np.linspace(y0, y1, ny)
    T, Y = np.meshgrid(t, ys, indexing="ij")
    V = np.stack([radius * np.sin(T).ravel(), Y.ravel(), radius * np.cos(T).ravel()], axis=1)
    idx = np.arange(nt * ny).reshape(nt, ny)
    nxt = np.roll(idx, -1, axis=0)
    a, b, c, d = idx[:, :-1].ravel(), nxt[:, :-1].ravel(), nxt[:, 1:].ravel(), idx[:, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)


def surface_z_at(res, P):
    """Height of the relief surface's first hit from above at the (x, y) of ``P``."""
    S = res.surface.vertices
    top = S[:, 2].max() + 1.0
    t, _ = RayCaster(S, res.surface.faces).cast(np.c_[P[:, :2], np.full(len(P), top)], DOWN)
    return top - t


def test_envelope_within_budget_full_depth_and_x_y_kept():
    V, F = bumpy_field()
    s = ReliefSession(V, F, params=ReliefParams(envelope_resolution=300, depth=0.05, view="front"))
    res = s.solve()
    z = res.surface.vertices[:, 2]
    assert z.min() >= 0 and z.max() == pytest.approx(0.05, rel=1e-9)
    # x and y are the forced perspective's (the deformed scene's): exactly for
    # what the viewer sees; hidden vertices that the occlusion stage moves back
    # along its rays (cast from 100 diagonals away) shift by < 1 % of the move.
    sc = s.scene
    shift = res.rotation @ res.translation
    Vs = sc.deformed - shift
    vm = res.vertex_map[sc.sub]
    seen = s._envelope.visible & (vm >= 0)
    np.testing.assert_array_equal(res.surface.vertices[vm[seen], :2], Vs[seen, :2])
    kept = vm >= 0
    assert np.abs(res.surface.vertices[vm[kept], :2] - Vs[kept, :2]).max() <= 1e-2 * 0.05
    # the function itself: X[:, :2] is V[:, :2]
    X, vis, info = envelope_relief(Vs, sc.faces, depth=0.05, resolution=300)
    np.testing.assert_array_equal(X[:, :2], Vs[:, :2])
    assert X[vis, 2].max() == pytest.approx(0.05) and info["ratio"] < 1


def test_without_compression_the_visible_surface_is_the_input():
    V, F = bumpy_field(amp=0.2)
    rng = float(np.ptp(V[:, 2]))
    res = high_relief(V, F, params=ReliefParams(envelope_resolution=300, depth=2 * rng, alpha=0.0, silhouette=1e6,
                                                gap=0.0, perspective=False, view="front"))
    out = res.surface.vertices[res.vertex_map]
    err = np.abs(out[:, 2] - V[:, 2])
    assert err.max() <= 1e-3 * rng


def test_head_resting_on_a_neck_has_no_step_along_the_contact():
    """A sphere whose equator sits on the open top of a cylinder (two parts): the
    front surfaces meet at the same depth, so the envelope is continuous there."""
    Vh, Fh = icosphere(4, radius=1.0)
    Vn, Fn = tube()
    V = np.vstack([Vh, Vn])
    F = np.vstack([Fh, Fn + len(Vh)])
    depth = 0.3
    res = high_relief(V, F, params=ReliefParams(envelope_resolution=300, depth=depth, gap=0.1, view="front"))
    # The contact line in the relief: the sphere's equator vertices in front.
    eq = np.flatnonzero((np.abs(Vh[:, 1]) < 1e-9) & (Vh[:, 2] > 0.3))
    P = res.surface.vertices[res.vertex_map[eq]]
    step = 0.03
    above = surface_z_at(res, P + [0, step, 0])
    below = surface_z_at(res, P - [0, step, 0])
    ok = np.isfinite(above) & np.isfinite(below)
    assert ok.sum() >= 5
    # a stacked part would stand gap * depth = 0.03 proud of the other
    assert np.abs(above - below)[ok].max() < 0.03 * depth


def sheet_in_front_of_sphere():
    Vs, Fs = icosphere(3, radius=1.0)
    Vg, Fg = grid(24, 24, size=1.2)
    Vg[:, :2] -= 0.6
    Vg[:, 2] = 1.3
    return np.vstack([Vs, Vg]), np.vstack([Fs, Fg + len(Vs)]), len(Vs), len(Fs)


def test_a_sheet_floating_in_front_of_a_sphere_stays_in_front_with_a_gap():
    V, F, ns, nf = sheet_in_front_of_sphere()
    depth = 0.4
    res = high_relief(V, F, params=ReliefParams(envelope_resolution=300, depth=depth, view="front"))
    S, vm = res.surface.vertices, res.vertex_map
    sheet_f = F[nf:]
    keep = (vm[sheet_f] >= 0).all(axis=1)
    Fsheet = vm[sheet_f[keep]]
    sph = np.flatnonzero(vm[:ns] >= 0)
    P = S[vm[sph]]
    top = S[:, 2].max() + 1.0
    t, _ = RayCaster(S, Fsheet).cast(np.c_[P[:, :2], np.full(len(P), top)], DOWN)
    covered = np.isfinite(t)
    assert covered.sum() > 20
    gap = (top - t[covered]) - P[covered, 2]
    assert gap.min() > 0, "a sphere vertex came in front of the sheet that covers it"
    # The sphere just outside the sheet's edge stays below the sheet's edge.
    edge = np.flatnonzero(np.isclose(np.abs(V[ns:, 0]), 0.6) & (np.abs(V[ns:, 1]) < 0.3)) + ns
    Pe = S[vm[edge]]
    out = Pe + np.c_[np.sign(Pe[:, 0]) * 0.02 * np.ptp(S[:, 0]), np.zeros(len(Pe)), np.zeros(len(Pe))]
    z_out = surface_z_at(res, out)
    ok = np.isfinite(z_out)
    assert ok.sum() >= 4 and np.all(Pe[ok, 2] - z_out[ok] > 0)


def test_a_dimple_is_no_deeper_than_under_the_same_compression_of_the_depth_map():
    """A plate with a hemisphere standing on it and a dimple pressed into it."""
    V, F = grid(80, 80, size=4.0)
    V[:, :2] -= 2.0
    x, y = V[:, 0], V[:, 1]
    r_b = np.hypot(x - 0.8, y)
    r_d = np.hypot(x + 0.8, y)
    V[:, 2] = np.where(r_b < 0.7, np.sqrt(np.clip(0.49 - r_b ** 2, 0, None)), 0.0) \
        - 0.1 * np.exp(-(r_d / 0.15) ** 2)
    p = ReliefParams(envelope_resolution=300, depth=0.1, perspective=False, view="front")
    res = high_relief(V, F, params=p)
    z = res.surface.vertices[res.vertex_map, 2]
    bottom = int(np.argmin(V[:, 2]))
    rim = np.flatnonzero((r_d > 0.5) & (r_d < 0.6))
    relief_depth = (np.median(z[rim]) - z[bottom]) / float(np.ptp(z))
    # The same compression of the input's depth map (the bas relief's field).
    Vs = V - [0, 0, V[:, 2].min()]
    fm, _ = front_map(Vs, F, p.envelope_resolution)
    Hc, _ = compress_envelope(fm.height, fm.mask, fm.pixel, alpha=p.alpha,
                              silhouette=p.silhouette, gap=0.0, target=1.0)
    i0, j0, _, _ = fm.cells(Vs[[bottom]])
    ir, jr, _, _ = fm.cells(Vs[rim])
    map_depth = float(np.median(Hc[ir, jr]) - Hc[i0[0], j0[0]])
    assert relief_depth <= map_depth * 1.05 + 0.01
