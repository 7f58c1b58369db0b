import json

import numpy as np
import pytest

import spectral_relief as sr
from spectral_relief import ParameterError
from spectral_relief.operators.laplacian import cotangent_laplacian, mass_matrix
from spectral_relief.relief import ReliefParams, ReliefSession, high_relief
from spectral_relief.relief.depth_budget import fit_base_to_budget
from spectral_relief.spectral.subspace import Subspace, ritz
from spectral_relief.spectral.compute import compute_basis
from conftest import grid, icosphere, shared_mesh


def small_scene():
    """A bumpy ground sheet with a sphere above it (two parts), ~560 vertices."""
    Vg, Fg = grid(20, 20, size=4.0)
    Vg[:, :2] -= 2.0
    Vg[:, 2] = 0.1 * np.sin(3 * Vg[:, 0]) * np.cos(2 * Vg[:, 1])
    Vs, Fs = icosphere(2, radius=0.8)
    Vs += [0.3, -0.2, 1.2]
    return np.vstack([Vg, Vs]), np.vstack([Fg, Fs + len(Vg)])


@pytest.fixture(scope="module")
def scene():
    return small_scene()


@pytest.fixture(scope="module")
def session(scene):
    V, F = scene
    return ReliefSession(V, F, params=ReliefParams(method="seed", k=12, solver="spectral", basis_size=120))


def _by_input_vertex(res, n):
    """Relief positions per input vertex (NaN where removed)."""
    out = np.full((n, 3), np.nan)
    ok = res.vertex_map >= 0
    out[ok] = res.surface.vertices[res.vertex_map[ok]]
    return out


@pytest.mark.parametrize("laplacian", ["uniform", "cotan"])
def test_full_basis_without_compression_equals_full_soft_solve(scene, laplacian):
    # m = n spans every function: the reduced problem is the full soft one.
    V, F = scene
    n = len(V)
    full = high_relief(V, F, params=ReliefParams(method="seed", k=12, constraints="soft", weight=10.0,
                                                  laplacian=laplacian))
    red = high_relief(V, F, params=ReliefParams(method="seed", k=12, solver="spectral", basis_size=n,
                                                 weight=10.0, laplacian=laplacian))
    a, b = _by_input_vertex(full, n), _by_input_vertex(red, n)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a[:, 0])
    assert np.abs(a[ok] - b[ok]).max() < 1e-6 * np.ptp(a[ok, 2])
    assert red.metrics["reduced"]["basis_size"] == n
    assert red.metrics["solver"] == "spectral"


def test_session_resolve_matches_a_fresh_session(scene, session):
    V, F = scene
    r1 = session.solve(k=8, beta=0.2, plane_offset=0.1)
    light = session.solve(k=8, beta=0.2, plane_offset=0.1, metrics=False)
    np.testing.assert_array_equal(light.surface.vertices, r1.surface.vertices)
    assert light.metrics["normal_deviation"] is None
    fresh = ReliefSession(V, F, params=ReliefParams(method="seed", k=8, beta=0.2, plane_offset=0.1,
                                                    solver="spectral", basis_size=120))
    r2 = fresh.solve()
    np.testing.assert_allclose(r1.surface.vertices, r2.surface.vertices, atol=1e-9)
    # The re-solve reuses the scene and basis: its solve costs less than building them.
    assert r1.metrics["reduced"]["solve_seconds"] < fresh.timings["solver_setup"]


def test_depth_budget_and_spectral_compression(session):
    free = session.solve(k=12)
    budget = session.solve(k=12, depth=0.3)
    z = budget.surface.vertices[:, 2]
    assert z.min() >= 0 and z.max() <= 0.3 + 1e-12
    assert budget.metrics["depth_compression"]["applied"]
    soft = session.solve(k=12, spectral_compression=0.6)
    info = soft.metrics["depth_compression"]
    assert info["base_scale"] == pytest.approx(0.4) and info["detail_scale_factor"] == 1.0
    assert soft.metrics["output_depth_range"] < 0.8 * free.metrics["output_depth_range"]
    # Strength 0 and no budget leaves the solve as it is.
    assert not free.metrics["depth_compression"]["applied"]


def test_compress_keeps_detail_and_meets_budget():
    rng = np.random.default_rng(0)
    base = np.linspace(0, 2, 200)
    detail = 0.05 * rng.standard_normal(200)
    z = base + detail
    # Bumps keep their depth over the scaled base; hollows fall back to the
    # linear map (the same rule as depth_budget.compress_depth), so nothing in front
    # of the plane goes behind it.
    out, _, _ = fit_base_to_budget(z, base, detail, None, s_max=0.5)
    np.testing.assert_allclose(out, np.maximum(0.5 * base + detail, 0.5 * z))
    bumps = detail > 0
    np.testing.assert_allclose((out - 0.5 * base)[bumps], detail[bumps])
    out, s, _ = fit_base_to_budget(z, base, detail, 0.6, s_max=0.5)
    assert out.max() <= 0.6 + 1e-12 and s <= 0.5
    np.testing.assert_allclose(out, np.minimum(np.maximum(s * base + detail, s * z), 0.6))


def test_ritz_gives_m_orthonormal_basis_with_sphere_spectrum():
    V, F = icosphere(3)
    B = compute_basis(V, F, 16, laplacian="uniform")
    Lc, M = cotangent_laplacian(V, F), mass_matrix(V, F)
    S = ritz(Subspace.from_basis(B), Lc, M)
    Phi = S.apply(np.eye(S.m))
    np.testing.assert_allclose(Phi.T @ (M @ Phi), np.eye(S.m), atol=1e-9)
    G = Phi.T @ (Lc @ Phi)
    np.testing.assert_allclose(G, np.diag(S.eigenvalues), atol=1e-8)
    # Uniform and cotangent spans agree on the sphere's low harmonics:
    # Ritz values near l (l + 1) = 0, 2 (x3), 6 (x5), 12 (x7).
    ref = np.repeat([0.0, 2.0, 6.0, 12.0], [1, 3, 5, 7])
    np.testing.assert_allclose(S.eigenvalues, ref, atol=0.1)


def test_refinement_brings_a_small_basis_closer_to_the_full_solve(scene):
    # The patch solves restore the sharp response at the attenuation points
    # that 30 basis functions cannot hold; each cycle must get closer.  The
    # parts are not pushed (connect="none"): a push follows the solution, so
    # it would add a shift of its own to what is compared.
    V, F = scene
    common = dict(k=12, weight=10.0, perspective=False, connect="none")
    full = _by_input_vertex(high_relief(V, F, params=ReliefParams(method="seed", constraints="soft", **common)), len(V))
    s = ReliefSession(V, F, params=ReliefParams(method="seed", solver="spectral", basis="exact", basis_size=30, **common))
    assert s.solve().metrics["reduced"]["refine"] == 2  # the default with an exact basis
    errs = []
    for cycles in (0, 1, 3):
        res = s.solve(refine=cycles)
        assert res.metrics["reduced"]["refine"] == cycles
        b = _by_input_vertex(res, len(V))
        ok = ~np.isnan(full[:, 2]) & ~np.isnan(b[:, 2])
        errs.append(float(np.sqrt(np.mean((full[ok, 2] - b[ok, 2]) ** 2))))
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[2] < 0.5 * errs[0], errs


@pytest.mark.parametrize("params,msg", [
    (dict(solver="spectral", spectral_compression=1.5), "spectral_compression"),
    (dict(solver="exact", spectral_compression=0.5), "needs solver='spectral'"),
    (dict(solver="spectral", basis_size=0), "basis_size"),
    (dict(solver="fast"), "solver"), (dict(solver="spectral", basis="svd"), "basis"),
    (dict(solver="spectral", proxy_vertices=10), "proxy_vertices"),
    (dict(solver="spectral", refine=-1), "refine"),
    (dict(solver="spectral", refine_patch=0.0), "refine_patch"),
])
def test_bad_spectral_parameters(params, msg):
    with pytest.raises(ParameterError, match=msg):
        ReliefParams(method="seed", **params)


def test_session_refuses_what_it_cannot_reuse(session):
    with pytest.raises(ParameterError, match="view"):
        session.solve(view="top")
    with pytest.raises(ParameterError, match="basis_size"):
        session.solve(basis_size=500)
    smaller = session.solve(basis_size=60)
    assert smaller.metrics["reduced"]["basis_size"] == 60


def test_cli_spectral_relief_and_tune(tmp_path, scene, capsys, monkeypatch):
    import io

    from spectral_relief.cli.main import main

    V, F = scene
    src = sr.save(sr.Mesh(V, F), tmp_path / "scene.ply")
    out = tmp_path / "r.ply"
    assert main(["relief", str(src), "-o", str(out), "--method", "seed", "--k", "8", "--solver", "spectral",
                 "--basis-size", "80", "--spectral-compression", "0.3", "--depth", "0.5",
                 "--refine", "1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert out.is_file() and rep["reduced"]["basis_size"] == 80 and rep["reduced"]["refine"] == 1
    assert rep["output_depth_range"] <= 0.5 + 1e-9
    lines = ("k=8 depth=0.4 refine=0\n# a comment\n{\"beta\": 0.3, \"spectral_compression\": 0.5}\n"
             "k=0\n")
    monkeypatch.setattr("sys.stdin", io.StringIO(lines))
    pattern = str(tmp_path / "t{i}.ply")
    assert main(["tune", str(src), "-o", pattern, "--method", "seed", "--k", "8", "--solver", "spectral",
                 "--basis-size", "80"]) == 2  # a bad parameter line (README, "Exit codes")
    recs = [json.loads(x) for x in capsys.readouterr().out.strip().splitlines()]
    assert len(recs) == 3
    assert recs[0]["output_depth_range"] <= 0.4 + 1e-9 and recs[0]["solve_seconds"] > 0
    assert recs[1]["depth_compression"]["spectral_compression"] == 0.5
    assert "error" in recs[2] and "k must be" in recs[2]["error"]
    assert (tmp_path / "t0.ply").is_file() and (tmp_path / "t1.ply").is_file()


# -- real scans -------------------------------------------------------------

@pytest.mark.meshes
@pytest.mark.slow
@pytest.mark.parametrize("name", ["stanford-bunny.obj", "horse.ply"])
def test_scans_spectral_close_to_full_soft_and_improving(name):
    from spectral_relief.meshops.repairing import repair

    mesh, _ = repair(sr.load(shared_mesh(name)))
    V, F = mesh
    common = dict(perspective=False, weight=10.0)
    full = high_relief(V, F, params=ReliefParams(method="seed", constraints="soft", **common))
    a = _by_input_vertex(full, len(V))
    session = ReliefSession(V, F, params=ReliefParams(method="seed", solver="spectral", basis="exact",
                                                      basis_size=300, **common))
    errs = []
    for m in (100, 200, 300):
        b = _by_input_vertex(session.solve(basis_size=m), len(V))
        ok = ~np.isnan(a[:, 2]) & ~np.isnan(b[:, 2])
        errs.append(float(np.sqrt(np.mean((a[ok, 2] - b[ok, 2]) ** 2))
                          / full.metrics["output_depth_range"]))
    # Measured (docs/benchmarks/reduced.md), with the default 2 refinement
    # cycles: horse 0.81%, bunny 1.56% at m = 300 on the clipped surfaces
    # (plain Galerkin: 0.99% and 3.2%).
    assert errs[-1] < 0.02, errs
    assert errs[0] > errs[1] > errs[2], errs


def test_session_with_a_proxy_basis(scene):
    # The lifted basis path end to end on a small mesh (a 300-vertex proxy).
    V, F = scene
    s = ReliefSession(V, F, params=ReliefParams(method="seed", k=12, solver="spectral", basis="proxy",
                                                proxy_vertices=300, basis_size=40, depth=0.4))
    sp_ = s.solver.space
    assert sp_.info["kind"] == "lifted" and sp_.P.shape[0] == len(V)
    res = s.solve()
    z = res.surface.vertices[:, 2]
    assert np.isfinite(z).all() and z.min() >= 0 and z.max() <= 0.4 + 1e-12
    assert res.metrics["reduced"]["basis"] == "lifted"
    assert res.metrics["reduced"]["refine"] == 0  # the default with a proxy basis


def test_the_spectral_solver_answers_the_solver_interface(session):
    from threadpoolctl import threadpool_info

    s = session.solver
    p = ReliefParams(method="seed", solver="spectral", basis_size=60, refine=1, refine_patch=3.0,
                     spectral_compression=0.25, detail_scale=0.1)
    assert s.solve_options(p) == {"basis_size": 60, "refine": 1, "refine_patch": 3.0}
    assert s.budget_extras(p) == {"spectral_compression": 0.25}
    split, s_max = s.budget_split(p, 2.0)
    assert s_max == 0.75
    z = session.scene.deformed[:, 2]
    base, detail = split(z)
    ref = s.depth_split(z, t=(0.1 * 2.0) ** 2, basis_size=60)
    assert np.array_equal(base, ref[0]) and np.array_equal(detail, ref[1])
    with s.solve_context():
        blas = [i for i in threadpool_info() if i["user_api"] == "blas"]
        assert blas and all(i["num_threads"] == 1 for i in blas)
