"""Tests of spectral_relief.operators.laplacian against analytic results and libigl.

Sign convention: our L is positive semi-definite, libigl's cotmatrix is its
negative, so comparisons are against ``-igl.cotmatrix``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from conftest import grid, icosphere, shared_mesh_paths
from spectral_relief.errors import MeshError, ParameterError
from spectral_relief.operators.laplacian import (COT_MAX, cotangent_laplacian,
                                                 differential_coordinates, laplacian, mass_matrix,
                                                 uniform_laplacian)


def _rel(A, B) -> float:
    return sp.linalg.norm(A - B) / sp.linalg.norm(B)


def _check_psd_structure(L):
    assert sp.issparse(L) and L.format == "csr"
    assert abs(L - L.T).max() == 0.0 or abs(L - L.T).max() < 1e-15 * abs(L).max()
    assert np.allclose(np.asarray(L.sum(axis=1)).ravel(), 0.0, atol=1e-12 * max(1.0, abs(L).max()))
    assert np.all(np.isfinite(L.data))


def _load(path):
    from spectral_relief.meshio.io import load

    return tuple(load(path))


# ---------------------------------------------------------------- uniform


def test_uniform_tetrahedron_is_complete_graph_laplacian():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    L = uniform_laplacian(V, F).toarray()
    assert np.array_equal(L, 4 * np.eye(4) - np.ones((4, 4)))


def test_uniform_counts_shared_edges_once_and_ignores_self_loops():
    V, F = grid(4, 5)
    F2 = np.concatenate([F, F[:3], [[0, 0, 1]]])  # duplicate faces and a repeated index
    L = uniform_laplacian(V, F2)
    ref = uniform_laplacian(V, F)
    assert (L != ref).nnz == 0
    _check_psd_structure(L)
    # Off-diagonals are exactly -1 and the diagonal is the neighbour count.
    off = L - sp.diags(L.diagonal())
    assert set(np.unique(off.data)) <= {-1.0, 0.0}
    assert np.array_equal(L.diagonal(), -np.asarray(off.sum(axis=1)).ravel())


def test_uniform_differential_coordinates_are_degree_times_offset_from_mean():
    V, F = icosphere(1)
    L = uniform_laplacian(V, F)
    d = differential_coordinates(L, V)
    A = (sp.diags(L.diagonal()) - L).tocsr()
    deg = L.diagonal()
    expect = deg[:, None] * (V - (A @ V) / deg[:, None])
    assert np.allclose(d, expect, atol=1e-13)
    assert d.shape == V.shape
    assert differential_coordinates(L, V[:, 0]).shape == (V.shape[0],)


def test_differential_coordinates_shape_errors():
    V, F = grid(3, 3)
    L = uniform_laplacian(V, F)
    with pytest.raises(ParameterError):
        differential_coordinates(L, V[:-1])
    with pytest.raises(ParameterError):
        differential_coordinates(L[:, :-1], V)


# ---------------------------------------------------------------- cotangent


def test_cotangent_single_right_triangle_analytic():
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 1, 0]])
    L = cotangent_laplacian(V, [[0, 1, 2]]).toarray()
    # Angles: 90 deg at 0, atan(1/2) at 1, atan(2) at 2; edge {i, j} gets
    # -cot(opposite)/2.
    c1, c2 = 2.0, 0.5
    expect = -0.5 * np.array([[0, c2, c1], [c2, 0, 0.0], [c1, 0.0, 0]])
    expect -= np.diag(expect.sum(axis=1))
    assert np.allclose(L, expect, atol=1e-15)


def test_cotangent_is_psd_and_reproduces_linear_functions_inside():
    rng = np.random.default_rng(1)
    V, F = grid(9, 7)
    V[:, :2] += rng.uniform(-0.03, 0.03, size=(V.shape[0], 2))  # irregular, still planar
    L = cotangent_laplacian(V, F)
    _check_psd_structure(L)
    assert np.linalg.eigvalsh(L.toarray()).min() > -1e-12
    # Linear precision: L (a x + b y) = 0 at every interior vertex of a flat mesh.
    f = 0.3 * V[:, 0] - 1.7 * V[:, 1] + 2.0
    interior = (np.abs(V[:, 0]) > 0.05) & (np.abs(V[:, 0] - 1) > 0.05) & \
               (np.abs(V[:, 1]) > 0.05) & (np.abs(V[:, 1] - 1) > 0.05)
    assert interior.sum() > 10
    assert np.abs((L @ f)[interior]).max() < 1e-13


def test_cotangent_matches_libigl_on_a_perturbed_sphere():
    igl = pytest.importorskip("igl")
    rng = np.random.default_rng(2)
    V, F = icosphere(3)
    V = V * (1 + 0.1 * rng.standard_normal((V.shape[0], 1)))
    L = cotangent_laplacian(V, F)
    assert _rel(L, -igl.cotmatrix(V, F)) < 1e-12
    for kind, ik in (("voronoi", igl.MASSMATRIX_TYPE_VORONOI), ("barycentric", igl.MASSMATRIX_TYPE_BARYCENTRIC)):
        assert _rel(mass_matrix(V, F, kind=kind), igl.massmatrix(V, F, ik)) < 1e-12


# ---------------------------------------------------------------- mass


def test_mass_single_triangles_analytic():
    # Equilateral: a third each under both rules.
    h = np.sqrt(3) / 2
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, h, 0]])
    A = h / 2
    for kind in ("voronoi", "barycentric"):
        assert np.allclose(mass_matrix(V, [[0, 1, 2]], kind=kind).diagonal(), A / 3)
    # Obtuse at vertex 2: half the area there, a quarter at the other two (Meyer et al.).
    V = np.array([[0.0, 0, 0], [4, 0, 0], [2, 0.5, 0]])
    A = 1.0
    assert np.allclose(mass_matrix(V, [[0, 1, 2]]).diagonal(), [A / 4, A / 4, A / 2])
    assert np.allclose(mass_matrix(V, [[0, 1, 2]], kind="barycentric").diagonal(), A / 3)
    # Right triangle (legs 2, 1): the circumcentre is the hypotenuse midpoint.
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 1, 0]])
    assert np.allclose(mass_matrix(V, [[0, 1, 2]]).diagonal(), [0.5, 0.25, 0.25])


def test_mass_sums_to_surface_area():
    V, F = icosphere(4)
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    for kind in ("voronoi", "barycentric"):
        M = mass_matrix(V, F, kind=kind)
        assert M.format == "csr" and M.nnz == V.shape[0]
        assert np.isclose(M.diagonal().sum(), area, rtol=1e-12)
    assert abs(area - 4 * np.pi) < 0.01 * 4 * np.pi


def test_mass_kind_is_checked():
    V, F = grid(3, 3)
    with pytest.raises(ParameterError):
        mass_matrix(V, F, kind="full")


# ---------------------------------------------------------------- degenerate input


def test_zero_area_faces_and_duplicate_vertices_stay_finite_and_psd():
    V, F = grid(5, 5)
    n = V.shape[0]
    V = np.vstack([V, V[[6]], [[0.25, 0.0, 0.0]], [[9.0, 9.0, 9.0]]])  # duplicate, collinear point, unreferenced
    dup, col, lonely = n, n + 1, n + 2
    F = np.vstack([F, [[6, dup, 7]], [[0, col, 5]], [[6, 6, dup]]])  # zero-area faces
    L, M = laplacian(V, F)
    assert np.all(np.isfinite(L.data)) and np.all(np.isfinite(M.data))
    assert np.abs(L.data).max() <= 2 * COT_MAX  # clamped, not inf
    assert np.linalg.eigvalsh(L.toarray()).min() > -1e-9 * np.abs(L.data).max()
    m = M.diagonal()
    assert np.all(m > 0)
    assert m[lonely] < 1e-9 * m.mean()  # the documented floor
    for kind in ("voronoi", "barycentric"):
        assert np.all(np.isfinite(mass_matrix(V, F, kind=kind).data))
    assert np.all(np.isfinite(uniform_laplacian(V, F).data))


def test_non_finite_coordinates_raise_mesh_error():
    V, F = grid(3, 3)
    V[4, 2] = np.nan
    with pytest.raises(MeshError):
        cotangent_laplacian(V, F)


def test_laplacian_pairs():
    V, F = icosphere(2)
    L, M = laplacian(V, F, kind="uniform")
    assert (L != uniform_laplacian(V, F)).nnz == 0
    assert (M != sp.identity(V.shape[0])).nnz == 0
    L, M = laplacian(V, F)
    assert abs(L - cotangent_laplacian(V, F)).max() == 0
    assert abs(M - mass_matrix(V, F)).max() == 0
    with pytest.raises(ParameterError):
        laplacian(V, F, kind="robust")


# ---------------------------------------------------------------- sphere spectrum


def _sphere_eigs(subdivisions: int, k: int):
    V, F = icosphere(subdivisions)
    L, M = laplacian(V, F)
    w = eigsh(L, k=k, M=M, sigma=-0.01, which="LM", v0=np.ones(V.shape[0]),
              return_eigenvectors=False)
    ls = np.arange(0, 10)
    exact = np.repeat(ls * (ls + 1), 2 * ls + 1).astype(float)[:k]
    return np.sort(w), exact


def test_sphere_spectrum_10k_vertices():
    # 10,242 vertices, 16 eigenvalues (l = 0..3): measured max relative error
    # 1.2e-3 here; the bound leaves 4x for other BLAS/ARPACK builds.
    w, exact = _sphere_eigs(5, 16)
    assert abs(w[0]) < 1e-8
    assert np.max(np.abs(w[1:] - exact[1:]) / exact[1:]) < 5e-3


@pytest.mark.slow
def test_sphere_spectrum_40k_vertices_36_eigenvalues():
    # The anchor: 40,962 vertices, the first 36 eigenvalues (l = 0..5)
    # within 1% of l(l+1); measured max relative error 6.7e-4 (~40 s here).
    w, exact = _sphere_eigs(6, 36)
    assert abs(w[0]) < 1e-8
    assert np.max(np.abs(w[1:] - exact[1:]) / exact[1:]) < 1e-2


# ---------------------------------------------------------------- libigl on the shared meshes


@pytest.mark.meshes
@pytest.mark.parametrize("path", shared_mesh_paths(), ids=lambda p: p.name)
def test_matches_libigl_on_shared_meshes(path):
    igl = pytest.importorskip("igl")
    V, F = _load(path)
    L = cotangent_laplacian(V, F)
    assert _rel(L, -igl.cotmatrix(V, F)) < 1e-10
    assert _rel(mass_matrix(V, F), igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI)) < 1e-10
    assert _rel(mass_matrix(V, F, kind="barycentric"),
                igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC)) < 1e-10
    _check_psd_structure(L)
