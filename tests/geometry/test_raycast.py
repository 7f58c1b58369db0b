"""Tests of spectral_relief.geometry.raycast against a brute-force Moller-Trumbore reference."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import grid, icosphere
from spectral_relief.errors import MeshError, ParameterError, RenderError
from spectral_relief.geometry.depthmap import depth_map, view_direction
from spectral_relief.geometry.raycast import RayCaster, cast_rays


def _brute_force(V, F, O, D):
    """First hit of each ray by testing every triangle (Moller-Trumbore), float64."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = b - a, c - a  # (m, 3)
    p = np.cross(D[:, None, :], e2[None])  # (r, m, 3)
    det = np.einsum("rmk,mk->rm", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = O[:, None, :] - a[None]
        u = np.einsum("rmk,rmk->rm", s, p) * inv
        q = np.cross(s, e1[None])
        v = np.einsum("rk,rmk->rm", D, q) * inv
        t = np.einsum("mk,rmk->rm", e2, q) * inv
    ok = (np.abs(det) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    t = np.where(ok, t, np.inf)
    tri = np.argmin(t, axis=1)
    tmin = t[np.arange(len(t)), tri]
    tri = np.where(np.isfinite(tmin), tri, -1)
    return tmin, tri


def test_single_triangle_hits_and_misses():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    O = np.array([[0.2, 0.2, 3.0], [2.0, 2.0, 3.0], [0.1, 0.1, -1.0]])
    D = np.array([[0, 0, -2.0], [0, 0, -1.0], [0, 0, -1.0]])
    t, tri = cast_rays(V, [[0, 1, 2]], O, D)
    # Non-unit direction: t is in units of its length (3 / 2).
    assert t[0] == pytest.approx(1.5)
    assert tri.tolist() == [0, -1, -1]
    assert np.isinf(t[1]) and np.isinf(t[2])
    assert t.dtype == np.float64 and tri.dtype == np.int64


def test_against_brute_force_on_sphere():
    V, F = icosphere(2)
    rng = np.random.default_rng(3)
    O = rng.normal(size=(300, 3))
    O = 3.0 * O / np.linalg.norm(O, axis=1, keepdims=True)
    D = rng.normal(scale=0.3, size=(300, 3)) - O  # mostly toward the sphere
    t, tri = cast_rays(V, F, O, D)
    tr, trir = _brute_force(V, F, O, D)
    assert np.array_equal(np.isinf(t), np.isinf(tr))
    hit = np.isfinite(tr)
    assert hit.sum() > 100 and (~hit).sum() > 0
    assert np.allclose(t[hit], tr[hit], rtol=1e-5, atol=1e-6)
    # Triangle ids agree except on rays through a shared edge (ties).
    assert np.mean(tri[hit] == trir[hit]) > 0.97


def test_broadcast_and_reuse():
    V, F = grid(5, 5)
    rc = RayCaster(V, F)
    O = np.array([[0.3, 0.3, 1.0], [0.7, 0.2, 1.0]])
    t1, _ = rc.cast(O, [0, 0, -1.0])
    t2, _ = rc.cast(O + [0, 0, 1.0], [0, 0, -1.0])
    assert np.allclose(t1, 1.0) and np.allclose(t2, 2.0)
    # Far from the origin, float32 precision is kept by the recentring.
    Vf = V + 1e5
    t3, _ = cast_rays(Vf, F, O + 1e5, [0, 0, -1.0])
    assert np.allclose(t3, 1.0, atol=1e-6)


def test_crossed_faces_lists_every_triangle_a_ray_crosses_before_tmax():
    # three stacked triangles at z = 0, -1, -2 and one off to the side
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    V = np.vstack([tri, tri - [0, 0, 1], tri - [0, 0, 2], tri + [5, 0, 0]])
    F = np.arange(12).reshape(4, 3)
    rc = RayCaster(V, F)
    O = np.array([0.2, 0.2, 1.0])
    D = np.array([[0, 0, -2.0]])  # t is in units of its length: z = 0 at 0.5, -1 at 1.0, -2 at 1.5
    assert rc.crossed_faces(O, D).tolist() == [0, 1, 2]
    assert rc.crossed_faces(O, D, tmax=1.2).tolist() == [0, 1]
    assert rc.crossed_faces(O, [[0, 0, 1.0]]).tolist() == []  # pointing away
    assert rc.crossed_faces(np.zeros((0, 3)), np.zeros((0, 3))).tolist() == []
    with pytest.raises(ParameterError):  # the checks of cast
        rc.crossed_faces(O, [[0, 0, 0.0]])


def test_bad_input():
    V, F = grid(3, 3)
    with pytest.raises(ParameterError):
        cast_rays(V, F, np.zeros((2, 2)), np.ones((2, 3)))
    with pytest.raises(ParameterError):
        cast_rays(V, F, np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ParameterError):
        cast_rays(V, F, np.zeros((2, 3)), np.ones((3, 3)))
    with pytest.raises(MeshError):
        RayCaster(V, np.zeros((0, 3), int))
    t, tri = cast_rays(V, F, np.zeros((0, 3)), np.zeros((0, 3)))
    assert t.shape == (0,) and tri.shape == (0,)


def test_open3d_failure_becomes_render_error():
    V, F = grid(3, 3)
    rc = RayCaster(V, F)

    class Broken:
        def cast_rays(self, rays):
            raise RuntimeError("native failure")

    rc._scene = Broken()
    with pytest.raises(RenderError, match="native failure"):
        rc.cast([[0.5, 0.5, 1]], [[0, 0, -1]])


def test_orthographic_depth_of_sphere():
    V, F = icosphere(4)
    dm = depth_map(V, F, resolution=128, margin=0.05)
    assert dm.shape == (128, 128)
    cam = dm.camera
    O, D = cam.rays()
    P = O + np.where(dm.mask, dm.depth, 0.0).reshape(-1, 1) * D
    hit = dm.mask.ravel()
    r = np.linalg.norm(P[hit], axis=1)
    # Hit points lie on the (faceted) unit sphere; faceting of level 4 < 0.2%.
    assert np.all(r > 0.997) and np.all(r < 1.0 + 1e-6)
    # Mask area ~ pi r^2 in pixels.
    area = hit.sum() * dm.pixel_size**2
    assert area == pytest.approx(np.pi, rel=0.02)
    # Front view: planar depth = z of camera plane - z of hit; nearest at the pole.
    i, j = np.unravel_index(np.argmin(dm.depth), dm.shape)
    assert abs(i - 63.5) <= 1.5 and abs(j - 63.5) <= 1.5
    # project() maps hit points back to their own pixels.
    rows, cols, depth = cam.project(P[hit])
    ii, jj = np.nonzero(dm.mask)
    assert np.allclose(rows, ii, atol=1e-4) and np.allclose(cols, jj, atol=1e-4)
    assert np.allclose(depth, dm.depth[dm.mask], atol=1e-5)
    assert np.all(np.isinf(dm.depth[~dm.mask])) and np.all(dm.triangle_ids[~dm.mask] == -1)


def test_perspective_and_views():
    V, F = icosphere(3)
    V = V * [2.0, 1.0, 0.5]  # ellipsoid: the image aspect follows the view
    dm = depth_map(V, F, resolution=96, projection="perspective", fov=40)
    assert dm.shape[1] == 96 and dm.shape[0] < 70
    O, D = dm.camera.rays()
    P = O + np.where(dm.mask, dm.depth, 0.0).reshape(-1, 1) * D
    q = P[dm.mask.ravel()] / [2.0, 1.0, 0.5]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=0.02)
    rows, cols, _ = dm.camera.project(P[dm.mask.ravel()])
    ii, jj = np.nonzero(dm.mask)
    assert np.allclose(rows, ii, atol=1e-3) and np.allclose(cols, jj, atol=1e-3)
    top = depth_map(V, F, view="top", resolution=64)
    assert top.shape[1] == 64 and top.shape[0] < 40  # x by z: 4 x 1
    # a vector names the side the eye is on: the camera looks back along it
    assert np.allclose(view_direction("0,0,-2"), [0, 0, 1])
    assert np.allclose(view_direction("front"), [0, 0, -1])
    with pytest.raises(ParameterError):
        view_direction("sideways")
    with pytest.raises(ParameterError):
        depth_map(V, F, projection="fisheye")
