import numpy as np
import pytest

from spectral_relief.operators.laplacian import cotangent_laplacian, mass_matrix, uniform_laplacian
from spectral_relief.spectral.prolongation import (build_proxy, closest_barycentric,
                                                   lifted_subspace, prolongation_matrix,
                                                   smooth_prolongation)
from spectral_relief.spectral.subspace import ritz
from conftest import grid, icosphere


def test_closest_point_on_a_plane_is_the_vertical_projection():
    Vc, Fc = grid(6, 6, size=2.0)
    rng = np.random.default_rng(1)
    Q = np.column_stack([rng.uniform(0.1, 1.9, 50), rng.uniform(0.1, 1.9, 50),
                         rng.uniform(-0.3, 0.3, 50)])
    tri, bary = closest_barycentric(Q, Vc, Fc)
    hit = np.einsum("ij,ijk->ik", bary, Vc[Fc[tri]])
    # The closest point of a plane is the orthogonal projection (analytic).
    np.testing.assert_allclose(hit[:, :2], Q[:, :2], atol=1e-5)
    np.testing.assert_allclose(hit[:, 2], 0.0, atol=1e-12)
    assert np.all(bary >= 0) and np.allclose(bary.sum(1), 1.0)


def test_prolongation_reproduces_linear_functions_on_the_proxy_surface():
    Vc, Fc = grid(5, 5, size=1.0)
    Vf, Ff = grid(17, 17, size=1.0)  # every fine vertex lies on the coarse surface
    P = prolongation_matrix(Vf, Vc, Fc)
    assert P.shape == (len(Vf), len(Vc))
    np.testing.assert_allclose(np.asarray(P.sum(1)).ravel(), 1.0)
    f = 2.0 * Vc[:, 0] - 3.0 * Vc[:, 1] + 0.5
    np.testing.assert_allclose(P @ f, 2.0 * Vf[:, 0] - 3.0 * Vf[:, 1] + 0.5, atol=1e-6)
    Ps = smooth_prolongation(P, uniform_laplacian(Vf, Ff), steps=2)
    np.testing.assert_allclose(np.asarray(Ps.sum(1)).ravel(), 1.0, atol=1e-12)
    assert Ps.nnz > P.nnz


def test_build_proxy_hits_its_target():
    V, F = icosphere(5)  # 10242 vertices
    for method in ("clustering", "quadric"):
        proxy = build_proxy(V, F, target_vertices=1000, method=method)
        assert 500 <= proxy.n_vertices <= 2000, (method, proxy.n_vertices)


def test_lifted_basis_spans_the_sphere_harmonics():
    # A basis computed through a 2562-vertex proxy of a 10242-vertex sphere:
    # after Rayleigh-Ritz with the full mesh's cotangent operator its values
    # approach the analytic l (l + 1) and its span holds the low harmonics.
    V, F = icosphere(5)
    S = lifted_subspace(V, F, 16, laplacian="cotan", proxy_vertices=2500, method="quadric",
                        smoothing=1)
    assert S.P.shape[0] == len(V) and S.info["proxy_vertices"] <= 5000
    S = ritz(S, cotangent_laplacian(V, F), mass_matrix(V, F))
    ref = np.repeat([0.0, 2.0, 6.0, 12.0], [1, 3, 5, 7])[:16]
    np.testing.assert_allclose(S.eigenvalues, ref, atol=0.05 * 12)
    # The coordinate functions (l = 1) lie in the span: projection error small.
    M = mass_matrix(V, F)
    Phi = S.apply(np.eye(S.m))
    for c in range(3):
        x = V[:, c]
        r = x - Phi @ (Phi.T @ (M @ x))
        assert np.sqrt(r @ (M @ r)) < 0.02 * np.sqrt(x @ (M @ x))


def test_lifted_basis_rejects_too_large_m():
    from spectral_relief import ParameterError

    V, F = icosphere(3)
    with pytest.raises(ParameterError, match="basis size"):
        lifted_subspace(V, F, 200, proxy_vertices=150)
