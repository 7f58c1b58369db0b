"""The printable solids: the heightfield solid's outline against the surface's,
watertightness and manifoldness checked by open3d, the plate, the undercut kept."""

import numpy as np
import pytest

from spectral_relief import MeshError, ParameterError
from spectral_relief.geometry.printable import heightfield_solid, relief_solid, undercut_solid
from spectral_relief.geometry.raycast import RayCaster
from spectral_relief.geometry.solid import clip_at_plane, is_watertight
from conftest import icosphere, shared_mesh


def blob(width):
    """A five-lobed blob lifted so its silhouette is 0.3 of its radius above the plane, clipped."""
    V, F = icosphere(4)
    ang = np.arctan2(V[:, 1], V[:, 0])
    V[:, :2] *= (1.0 + 0.25 * np.cos(5 * ang))[:, None]
    V = V * (0.5 * width / np.abs(V[:, :2]).max()) + [0, 0, 0.15 * width]
    r = clip_at_plane(V, F)
    return r.vertices, r.faces


def manifold_by_open3d(V, F):
    """Closed (no boundary edge), edge- and vertex-manifold, orientable: open3d's own checks.

    Not open3d's ``is_watertight``, which also asks for no self-intersection:
    manifold3d's Booleans are exact up to its precision, and open3d flags
    the zero-area slivers they can leave along a cut as intersecting."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(V, float)),
                                  o3d.utility.Vector3iVector(np.array(F, np.int32)))
    return (m.is_edge_manifold(allow_boundary_edges=False) and m.is_vertex_manifold()
            and m.is_orientable())


def signed_volume(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6)


def crossings(inside, coords):
    """Positions along a line where a 0/1 profile changes (midpoints of the samples)."""
    k = np.flatnonzero(np.diff(inside.astype(np.int8)))
    return 0.5 * (coords[k] + coords[k + 1])


def outline_error(Vs, Fs, Vr, Fr, step=0.005, lines=15, level=None):
    """Largest distance between the outline crossings of the surface and of the
    solid along lines in x and in y, ray cast straight down every ``step``.

    The surface is inside where a ray hits it; the solid where it is hit
    above its plate (z > 1e-3: open3d casts in float32).  With ``level``,
    both are inside where the first hit is above that height (the outline of
    what stands above it).  Computed from the two meshes alone."""
    surf, sol = RayCaster(Vr, Fr), RayCaster(Vs, Fs)
    lo, hi = Vr.min(0), Vr.max(0)
    top = float(Vs[:, 2].max()) + 1.0
    worst, found = 0.0, 0
    for axis in (0, 1):
        t = np.arange(lo[axis] - 1.0, hi[axis] + 1.0, step)
        for c in np.linspace(lo[1 - axis], hi[1 - axis], lines + 2)[1:-1]:
            O = np.zeros((t.size, 3))
            O[:, axis], O[:, 1 - axis], O[:, 2] = t, c, top
            ts, _ = surf.cast(O, [0, 0, -1.0])
            tq, _ = sol.cast(O, [0, 0, -1.0])
            if level is None:
                a, b = crossings(np.isfinite(ts), t), crossings(top - tq > 1e-3, t)
            else:
                a, b = crossings(top - ts > level, t), crossings(top - tq > level, t)
            assert a.size == b.size
            if a.size:
                worst = max(worst, np.abs(np.sort(a) - np.sort(b)).max())
                found += a.size
    assert found > 20
    return worst


@pytest.mark.parametrize("width", [120.0, 400.0])
def test_heightfield_outline_follows_the_surface(width):
    Vr, Fr = blob(width)
    Vs, Fs = heightfield_solid(Vr, Fr, base=2.0, resolution=256)
    # Crossings are located to one sample (5 um) on either mesh.
    assert outline_error(Vs, Fs, Vr, Fr) <= 0.05
    assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs)


def test_heightfield_step_between_parts_is_on_the_front_part_outline():
    # A disc floating 10 mm above a ground sheet that covers the whole
    # relief: the disc's outline is a step inside the outline of the whole.
    from conftest import grid

    Vg, Fg = grid(40, 30, size=1.0)
    Vg = Vg * [120.0, 90.0, 0] + [-60.0, -45.0, 1.0]
    Vd, Fd = blob(50.0)
    Vd = Vd * [1, 1, 0.2] + [5.0, 3.0, 10.0]
    V, F = np.vstack([Vg, Vd]), np.vstack([Fg, Fd + len(Vg)])
    Vs, Fs = heightfield_solid(V, F, base=2.0, resolution=256)
    assert outline_error(Vs, Fs, V, F, level=5.0) <= 0.05
    assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs)


def test_heightfield_solid_plate_and_walls():
    Vr, Fr = blob(120.0)
    Vs, Fs = heightfield_solid(Vr, Fr, base=2.5, resolution=128)
    assert Vs[:, 2].min() == pytest.approx(-2.5)
    assert signed_volume(Vs, Fs) > 0
    # The plate spans the relief's bounding box and is 2.5 thick outside the relief.
    np.testing.assert_allclose(Vs[:, :2].min(0), Vr[:, :2].min(0))
    np.testing.assert_allclose(Vs[:, :2].max(0), Vr[:, :2].max(0))
    rc = RayCaster(Vs, Fs)
    corner = Vr[:, :2].min(0) + 1.0
    t_down, _ = rc.cast([corner[0], corner[1], 100.0], [0, 0, -1.0])
    t_up, _ = rc.cast([corner[0], corner[1], -100.0], [0, 0, 1.0])
    assert 100.0 - t_down[0] == pytest.approx(0.0, abs=1e-9)
    assert -100.0 + t_up[0] == pytest.approx(-2.5, abs=1e-9)
    # The wall is vertical: just inside the outline the top is near the
    # silhouette's height (0.15 of the width), not a ramp down to the plate.
    R = RayCaster(Vr, Fr)
    x = np.linspace(0, 80, 8001)
    O = np.stack([x, np.zeros_like(x), np.full_like(x, 100.0)], 1)
    ts, _ = R.cast(O, [0, 0, -1.0])
    edge = x[np.isfinite(ts)].max()
    tq, _ = rc.cast([edge - 0.05, 0, 100.0], [0, 0, -1.0])
    assert 100.0 - tq[0] > 0.1 * 120


def mushroom(n=48):
    """A cap on a thin stem (a surface of revolution open at z = 0): an undercut."""
    prof = np.array([[0.3, 0.0], [0.3, 0.5], [0.3, 1.0], [0.65, 1.0], [1.0, 1.0],
                     [0.95, 1.25], [0.7, 1.45], [0.35, 1.55]])
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    k = len(prof)
    V = np.concatenate([np.stack([r * np.cos(th), r * np.sin(th), np.full(n, z)], 1) for r, z in prof])
    V = np.vstack([V, [[0, 0, 1.6]]])
    F = []
    for i in range(k - 1):
        a = i * n + np.arange(n)
        b = i * n + (np.arange(n) + 1) % n
        F += [np.stack([a, b, b + n], 1), np.stack([a, b + n, a + n], 1)]
    a = (k - 1) * n + np.arange(n)
    F.append(np.stack([a, (k - 1) * n + (np.arange(n) + 1) % n, np.full(n, k * n)], 1))
    return V * 10.0, np.vstack(F)


def occupancy(V, F, points):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    return scene.compute_occupancy(o3d.core.Tensor(np.asarray(points, np.float32))).numpy() > 0


def test_undercut_solid_keeps_the_undercut_the_heightfield_fills():
    V, F = mushroom()
    Vu, Fu = undercut_solid(V, F, base=2.0)
    Vh, Fh = heightfield_solid(V, F, base=2.0, resolution=128)
    for Vs, Fs in ((Vu, Fu), (Vh, Fh)):
        assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs)
        assert signed_volume(Vs, Fs) > 0
        assert Vs[:, 2].min() == pytest.approx(-2.0)
    under_cap = [[6.5, 0, 5.0], [0, -6.5, 2.0]]   # below the cap, outside the stem
    in_stem, in_cap, plate = [[0, 0, 5.0]], [[0, 0, 12.0]], [[9.0, 9.0, -1.0]]
    assert not occupancy(Vu, Fu, under_cap).any()
    assert occupancy(Vh, Fh, under_cap).all()
    for Vs, Fs in ((Vu, Fu), (Vh, Fh)):
        assert occupancy(Vs, Fs, in_stem + in_cap + plate).all()
    # The undercut solid holds the stem, the cap and the plate, and no more.
    plate_vol = 20.0 * 20.0 * 2.0
    assert signed_volume(Vu, Fu) < plate_vol + np.pi * 10.0 ** 2 * 6.0
    assert signed_volume(Vh, Fh) > signed_volume(Vu, Fu) + 0.5 * np.pi * (10.0 ** 2 - 3.0 ** 2) * 10.0


def test_undercut_solid_closes_free_boundaries_above_the_plane():
    # The blob cut at 0.6 of its height: an open dome whose rim floats above the plane.
    V, F = icosphere(3)
    r = clip_at_plane(V + [0, 0, -0.4], F)
    Vs, Fs = undercut_solid(r.vertices + [0, 0, 0.5], r.faces, base=0.3)
    assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs)
    assert Vs[:, 2].min() == pytest.approx(-0.3)


def test_solid_errors():
    Vr, Fr = blob(10.0)
    with pytest.raises(ParameterError, match="base"):
        relief_solid(Vr, Fr, base=0.0)
    with pytest.raises(ParameterError, match="solid must be one of"):
        relief_solid(Vr, Fr, base=1.0, kind="voxel")
    with pytest.raises(ParameterError, match="resolution"):
        heightfield_solid(Vr, Fr, base=1.0, resolution=4)
    with pytest.raises(MeshError, match="no faces"):
        undercut_solid(Vr, np.zeros((0, 3), np.int64), base=1.0)
    # Three faces on one edge: not a surface the undercut solid can close.
    V = np.array([[0, 0, 1.0], [1, 0, 1], [0, 1, 1], [0, -1, 1], [0, 0, 2]])
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match="more than two faces"):
        undercut_solid(V, F, base=1.0)
    # Seen edge-on only: no outline.
    V = np.array([[0, 0, 0.0], [1, 0, 0], [0, 0, 1]])
    with pytest.raises(MeshError, match="no area"):
        heightfield_solid(V, [[0, 1, 2]], base=1.0)


def test_relief_params_and_pipeline_choose_the_solid():
    from spectral_relief.relief import ReliefParams, high_relief

    with pytest.raises(ParameterError, match="solid"):
        ReliefParams(solid="voxel")
    V, F = icosphere(3)
    res = high_relief(V, F, params=ReliefParams(k=8, depth=0.4, base=0.1, solid="undercut",
                                                view="front", solid_resolution=64))
    Vs, Fs = res.solid.vertices, res.solid.faces
    assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs)


def relief_solids(V, F, width=120.0):
    from spectral_relief.relief import ReliefParams, high_relief

    out = {}
    for kind in ("heightfield", "undercut"):
        res = high_relief(V, F, params=ReliefParams(width=width, depth=8.0, base=2.0, solid=kind,
                                                    view="front"))
        out[kind] = res
    return out


def test_demo_scene_solids_are_watertight_and_manifold():
    from pathlib import Path

    from spectral_relief.meshio.io import load

    V, F = load(Path(__file__).resolve().parents[2] / "data" / "scene.ply")
    for kind, res in relief_solids(V, F).items():
        Vs, Fs = res.solid.vertices, res.solid.faces
        assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs), kind
        assert signed_volume(Vs, Fs) > 0 and Vs[:, 2].min() == pytest.approx(-2.0)


@pytest.mark.meshes
@pytest.mark.parametrize("name", ["homer.obj", "stanford-bunny.obj"])
def test_shared_scan_solids_are_watertight_and_manifold(name):
    from spectral_relief.meshio.io import load

    V, F = load(shared_mesh(name))
    for kind, res in relief_solids(V, F).items():
        Vs, Fs = res.solid.vertices, res.solid.faces
        assert is_watertight(Vs, Fs) and manifold_by_open3d(Vs, Fs), kind
        assert signed_volume(Vs, Fs) > 0
