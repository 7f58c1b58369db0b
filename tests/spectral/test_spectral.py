"""Tests of spectral_relief.spectral.basis (eigenbasis) and spectral_filters (smoothing).

References: analytic spectra (sphere l(l+1), Neumann square pi^2 (i^2 + j^2)),
libigl's operators with LAPACK's dense solver, exact identities.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from conftest import grid, icosphere, shared_mesh
from spectral_relief.errors import ParameterError, SolverError
from spectral_relief.operators.laplacian import laplacian, uniform_laplacian
from spectral_relief.spectral.basis import SpectralBasis
from spectral_relief.spectral.compute import compute_basis, orthonormality_error, residuals
from spectral_relief.spectral.filters import (apply_filter, butterworth, heat_kernel,
                                              ideal_lowpass, smooth)


def _sphere_levels(count):
    ls = np.repeat(np.arange(12), 2 * np.arange(12) + 1)[:count]
    return ls, ls * (ls + 1.0)


def _check_sphere(B, count):
    ls, exact = _sphere_levels(count)
    lam = B.eigenvalues[:count]
    assert abs(lam[0]) < 1e-10
    assert np.all(np.abs(lam[1:] - exact[1:]) / exact[1:] < 0.01)
    # multiplicities: eigenvalues of one level l cluster far tighter than the
    # gap 2(l+1) to the next level
    for l in range(1, ls.max() + 1):
        group = lam[ls == l]
        assert group.size == 2 * l + 1
        assert np.ptp(group) < 0.1 * (2 * (l + 1))


def test_sphere_anchor_small():
    # 2562 vertices resolve l <= 4 (25 pairs) to 1%; l = 5 is 1.07% off here,
    # the 40k-vertex sphere of the next test holds all 36.
    V, F = icosphere(4)
    B = compute_basis(V, F, 36)
    assert B.info["method"] == "arpack"
    _check_sphere(B, 25)


def test_sphere_anchor_40k():  # ~8 s here
    V, F = icosphere(6)  # 40962 vertices
    B = compute_basis(V, F, 36)
    _check_sphere(B, 36)
    L, _ = laplacian(V, F, kind="cotan")
    assert residuals(B, L).max() < 1e-6


def test_square_neumann_spectrum():
    side = 2.0
    V, F = grid(61, 61, size=side)
    B = compute_basis(V, F, 20)
    exact = np.sort([np.pi ** 2 * (i * i + j * j) / side ** 2 for i in range(8) for j in range(8)])[:20]
    assert abs(B.eigenvalues[0]) < 1e-10
    assert np.all(np.abs(B.eigenvalues[1:] - exact[1:]) / exact[1:] < 0.01)


def test_against_libigl_dense():
    igl = pytest.importorskip("igl")
    V, F = icosphere(2)
    V = V * np.array([1.0, 0.7, 1.3])  # break the symmetry: simple eigenvalues
    B = compute_basis(V, F, 15, method="arpack")
    Lg = -igl.cotmatrix(V, F)  # libigl's cotmatrix is negative semi-definite
    Mg = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI)
    lam, phi = la.eigh(Lg.toarray(), Mg.toarray(), subset_by_index=[0, 14])
    np.testing.assert_allclose(B.eigenvalues[1:], lam[1:], rtol=1e-8)
    # same vectors up to sign
    phi /= np.sqrt(np.einsum("ij,ij->j", phi, Mg @ phi))
    dots = np.abs(np.einsum("ij,ij->j", phi, Mg @ B.eigenvectors))
    np.testing.assert_allclose(dots[1:], 1.0, atol=1e-7)


def test_methods_agree_and_signs_are_canonical():
    V, F = icosphere(3)
    V = V * np.array([1.0, 0.8, 1.2])
    Bs = [compute_basis(V, F, 12, method=m) for m in ("dense", "arpack", "block")]
    for B in Bs[1:]:
        np.testing.assert_allclose(B.eigenvalues, Bs[0].eigenvalues, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(B.eigenvectors, Bs[0].eigenvectors, atol=1e-6)
    # Repeatable to round-off (not bit for bit: OpenBLAS kernels round
    # differently with the alignment of their work arrays).
    again = compute_basis(V, F, 12, method="arpack")
    np.testing.assert_allclose(again.eigenvectors, Bs[1].eigenvectors, atol=1e-12)


def test_uniform_laplacian_has_identity_mass():
    V, F = icosphere(2)
    B = compute_basis(V, F, 10, laplacian="uniform")
    assert B.laplacian_kind == "uniform"
    assert abs(B.mass - sp.identity(V.shape[0])).max() == 0
    L = uniform_laplacian(V, F)
    ref = la.eigh(L.toarray(), eigvals_only=True, subset_by_index=[0, 9])
    np.testing.assert_allclose(B.eigenvalues, ref, atol=1e-9)


def test_disconnected_mesh_one_zero_per_component():
    V1, F1 = icosphere(3)
    V2, F2 = icosphere(2, radius=0.5)
    V = np.vstack([V1, V2 + 3.0])
    F = np.vstack([F1, F2 + V1.shape[0]])
    B = compute_basis(V, F, 6, method="arpack")
    assert np.array_equal(B.eigenvalues[:2], [0.0, 0.0])
    assert B.eigenvalues[2] > 1.0
    # null vectors are the normalised component indicators, largest first
    n1 = V1.shape[0]
    assert np.ptp(B.eigenvectors[:n1, 0]) == 0 and np.all(B.eigenvectors[n1:, 0] == 0)
    assert np.ptp(B.eigenvectors[n1:, 1]) == 0 and np.all(B.eigenvectors[:n1, 1] == 0)
    assert orthonormality_error(B) < 1e-10
    # the rest is the merged spectrum of the two spheres
    own = np.sort(np.r_[compute_basis(V1, F1, 5).eigenvalues, compute_basis(V2, F2, 5).eigenvalues])
    np.testing.assert_allclose(B.eigenvalues[2:], own[2:6], rtol=1e-7)


def test_unreferenced_vertex_is_left_out():
    V, F = icosphere(2)
    V = np.vstack([V, [[5.0, 5.0, 5.0]]])
    B = compute_basis(V, F, 8)
    assert np.all(B.eigenvectors[-1] == 0) and B.mass[-1, -1] == 0
    assert orthonormality_error(B) < 1e-10
    S = smooth(V, F, basis=B, lowpass=4)
    assert np.array_equal(S[-1], V[-1])


def test_project_uses_mass_inner_product_and_full_basis_is_identity():
    V, F = icosphere(2)
    V = V * np.array([1.0, 0.5, 2.0])
    n = V.shape[0]
    B = compute_basis(V, F, n)  # all pairs: dense
    assert B.info["method"] == "dense"
    X = B.project(V)
    np.testing.assert_allclose(X, B.eigenvectors.T @ (B.mass.toarray() @ V), atol=1e-12)
    np.testing.assert_allclose(B.reconstruct(X), V, atol=1e-9)
    # Parseval in the M-norm
    np.testing.assert_allclose(B.energy_spectrum(V).sum(axis=0),
                               np.einsum("ij,ij->j", V, B.mass @ V), rtol=1e-10)
    np.testing.assert_allclose(smooth(V, F, basis=B, lowpass=n), V, atol=1e-9)


def test_save_load_and_cache(tmp_path, monkeypatch):
    V, F = icosphere(3)
    B = compute_basis(V, F, 10, cache=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1
    import spectral_relief.spectral.compute as spectral

    def boom(*a, **k):
        raise AssertionError("cache miss: eigenpairs called")

    monkeypatch.setattr(spectral, "eigenpairs", boom)
    C = compute_basis(V, F, 10, cache=tmp_path)
    assert np.array_equal(C.eigenvectors, B.eigenvectors)
    assert C.mesh_hash == B.mesh_hash
    p = B.save(tmp_path / "b.npz")
    D = SpectralBasis.load(p)
    assert np.array_equal(D.eigenvalues, B.eigenvalues) and D.laplacian_kind == "cotan"
    assert abs(D.mass - B.mass).max() == 0
    with pytest.raises(ValueError):
        D.eigenvectors[0, 0] = 1.0  # frozen, read-only
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ParameterError):
        SpectralBasis.load(tmp_path / "junk.npz")


def test_no_convergence_carries_partial():
    V, F = icosphere(4)
    with pytest.raises(SolverError) as ei:
        compute_basis(V, F, 40, method="block", maxiter=1)
    part = ei.value.partial
    assert isinstance(part, SpectralBasis) and part.k < 40


def test_bad_parameters():
    V, F = icosphere(1)
    with pytest.raises(ParameterError):
        compute_basis(V, F, 0)
    with pytest.raises(ParameterError):
        compute_basis(V, F, 5, sigma=0.1)
    with pytest.raises(ParameterError):
        compute_basis(V, F, 5, laplacian="robust")
    with pytest.raises(ParameterError):
        smooth(V, F, lowpass=3, heat=0.1)


@pytest.mark.meshes
@pytest.mark.slow
def test_bunny_k200_residuals_and_orthonormality():
    from spectral_relief.meshio.io import load

    m = load(shared_mesh("stanford-bunny.obj"))
    B = compute_basis(m.vertices, m.faces, 200)
    used = np.zeros(m.n_vertices, bool)
    used[m.faces.reshape(-1)] = True
    remap = np.cumsum(used) - 1
    L, _ = laplacian(m.vertices[used], remap[m.faces], kind="cotan")
    sub = SpectralBasis(B.eigenvalues, B.eigenvectors[used], B.mass[used][:, used], "cotan", B.mesh_hash)
    assert residuals(sub, L).max() < 1e-6
    assert orthonormality_error(B) < 1e-8


# -- filters ------------------------------------------------------------------


def test_transfer_functions():
    lam = np.array([0.0, 1.0, 2.0, 4.0, 8.0])
    assert np.array_equal(ideal_lowpass(lam, 2), [1, 1, 0, 0, 0])
    np.testing.assert_allclose(heat_kernel(lam, 0.5), np.exp(-0.5 * lam))
    g = butterworth(lam, low=1.0, high=4.0, order=3)
    assert g[0] == 0
    np.testing.assert_allclose(butterworth(lam, high=4.0)[3], 2 ** -0.5)
    np.testing.assert_allclose(butterworth(lam, low=2.0)[2], 2 ** -0.5)
    with pytest.raises(ParameterError):
        butterworth(lam, low=4.0, high=1.0)


def test_filter_scalar_signal_and_residual():
    V, F = icosphere(3)
    B = compute_basis(V, F, 30)
    s = V[:, 0] ** 3 + V[:, 1]
    out = apply_filter(B, s, heat_kernel(B.eigenvalues, 0.01))
    c = B.eigenvectors.T @ (B.mass @ s)
    np.testing.assert_allclose(out, B.eigenvectors @ (np.exp(-0.01 * B.eigenvalues) * c), atol=1e-12)
    same = apply_filter(B, s, np.ones(B.k), keep_residual=True)
    np.testing.assert_allclose(same, s, atol=1e-12)


def test_heat_shrinks_less_than_uniform_laplacian_smoothing():
    V0, F = icosphere(3)
    rng = np.random.default_rng(1)
    V = V0 * (1 + 0.02 * rng.standard_normal((V0.shape[0], 1)))

    def volume(X):
        return np.einsum("ij,ij->i", X[F[:, 0]], np.cross(X[F[:, 1]], X[F[:, 2]])).sum() / 6

    def roughness(X):  # radial noise relative to the mean radius
        r = np.linalg.norm(X, axis=1)
        return np.std(r) / r.mean()

    # 10 explicit iterations of uniform Laplacian smoothing, step 1/2
    Lu = uniform_laplacian(V, F)
    d = Lu.diagonal()[:, None]
    U = V.copy()
    for _ in range(10):
        U = U - 0.5 * (Lu @ U) / d
    target = roughness(U)
    assert target < 0.4 * roughness(V)
    # heat time with the same noise removal (roughness is monotone in t on [0, 0.03])
    B = compute_basis(V, F, V.shape[0])
    lo, hi = 0.0, 0.03
    for _ in range(50):
        t = 0.5 * (lo + hi)
        lo, hi = (t, hi) if roughness(smooth(V, F, basis=B, heat=t)) > target else (lo, t)
    H = smooth(V, F, basis=B, heat=hi)
    assert abs(roughness(H) - target) < 1e-6
    shrink_heat = 1 - volume(H) / volume(V)
    shrink_uniform = 1 - volume(U) / volume(V)
    assert 0 < shrink_heat < 0.5 * shrink_uniform


def test_block_method_from_a_start_basis():
    V, F = icosphere(3)
    V = V * np.array([1.0, 0.8, 1.2])
    ref = compute_basis(V, F, 12, method="arpack")
    noisy = SpectralBasis(ref.eigenvalues, ref.eigenvectors + 1e-3 * np.random.default_rng(0).standard_normal(
        ref.eigenvectors.shape), ref.mass, "cotan", ref.mesh_hash)
    B = compute_basis(V, F, 12, method="block", start=noisy)
    assert B.info["polish_iterations"] < 20
    np.testing.assert_allclose(B.eigenvalues, ref.eigenvalues, rtol=1e-9, atol=1e-10)


def test_many_components_block_method():
    # 12 separate spheres: a 12-dimensional null space, more than the block
    # solver's 8 vectors per block (it is seeded with the indicators)
    Vs, Fs = [], []
    for i in range(12):
        V, F = icosphere(2, radius=1.0 + 0.1 * i)
        Fs.append(F + 162 * i)
        Vs.append(V + [3.0 * i, 0, 0])
    V, F = np.vstack(Vs), np.vstack(Fs)
    ref = compute_basis(V, F, 30, method="dense")
    B = compute_basis(V, F, 30, method="block")
    assert np.count_nonzero(B.eigenvalues == 0) == 12
    np.testing.assert_allclose(B.eigenvalues, ref.eigenvalues, rtol=1e-8, atol=1e-10)


def test_cli_eigen_and_smooth(tmp_path, capsys):
    import json

    import spectral_relief as sr
    from spectral_relief.cli.main import main

    V, F = icosphere(3)
    sr.save(sr.Mesh(V * [1.0, 0.7, 1.2], F), tmp_path / "e.ply")
    assert main(["eigen", str(tmp_path / "e.ply"), "-k", "10", "-o", str(tmp_path / "b.npz"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["k"] == 10 and rep["max_residual"] < 1e-6 and len(rep["eigenvalues"]) == 10
    assert main(["smooth", str(tmp_path / "e.ply"), "-o", str(tmp_path / "s.ply"), "--lowpass", "4",
                 "--basis", str(tmp_path / "b.npz")]) == 0
    s = sr.load(tmp_path / "s.ply")
    assert s.n_vertices == V.shape[0]
    assert main(["smooth", str(tmp_path / "e.ply"), "-o", str(tmp_path / "t.ply")]) == 2  # no filter: bad usage


def test_arpack_basis_does_not_depend_on_backend():
    # CHOLMOD (when installed) and scipy's SuperLU factor L - sigma M for the
    # ARPACK path; the eigenvalues (ncv = 3k/2 + 1 here) must agree.
    from spectral_relief.operators.solve import available_backends

    V, F = icosphere(4)
    B_auto = compute_basis(V, F, 50, method="arpack")
    B_lu = compute_basis(V, F, 50, method="arpack", backend="superlu")
    assert B_auto.info["ncv"] == 76
    assert np.allclose(B_auto.eigenvalues, B_lu.eigenvalues, rtol=1e-9, atol=1e-9)
    _check_sphere(B_lu, 25)
    if "cholmod" in available_backends():
        assert B_auto.info["backend"] == "cholmod"
    assert B_lu.info["backend"] == "superlu"


def test_block_lanczos_two_thread_updates_and_semi_orthogonality(monkeypatch):
    # The split row products run above 100k vertices only; force them here
    # and check the result against ARPACK: eigenvalues, residuals and
    # M-orthonormality (guarded by a last Rayleigh-Ritz step).
    from spectral_relief.spectral import kernels as _blas, krylov as spectral_block

    monkeypatch.setattr(spectral_block, "SPLIT_ROWS", 0)
    monkeypatch.setattr(_blas, "SPLIT_ROWS", 0)
    V, F = icosphere(4)
    ref = compute_basis(V, F, 40, method="arpack")
    B = compute_basis(V, F, 40, method="block")
    assert B.info["krylov_dim"] > 40 and B.info["converged"]
    np.testing.assert_allclose(B.eigenvalues[1:], ref.eigenvalues[1:], rtol=1e-9)
    L, _ = laplacian(V, F)
    assert residuals(B, L).max() < 1e-8
    assert orthonormality_error(B) < 1e-10


def test_threaded_products_match_numpy(monkeypatch):
    # The row-split helpers of the block solver against plain products: several
    # row chunks per thread, a shifted product written into a given array, and
    # the basis buffer (an anonymous map above 64 MiB) behaving as an array.
    from spectral_relief.spectral import kernels as sb

    monkeypatch.setattr(sb, "SPLIT_ROWS", 0)
    monkeypatch.setattr(sb, "_SPMM_ROWS", 700)
    rng = np.random.default_rng(3)
    A = sp.random(5003, 5003, density=1e-3, random_state=4, format="csr")
    X = np.asfortranarray(rng.standard_normal((5003, 7)))
    blocks = sb.row_blocks(A)
    assert len(blocks) == 2 and len(blocks[0]) > 1
    np.testing.assert_allclose(sb.spmm_rows(blocks, X), A @ X, rtol=1e-13, atol=1e-13)
    shift = rng.standard_normal(7)
    out = np.empty((5003, 7))
    sb.spmm_rows(blocks, X, out=out, shift=shift)
    np.testing.assert_allclose(out, A @ X - X * shift, rtol=1e-13, atol=1e-13)
    S = rng.standard_normal((7, 3))
    out = np.empty((5003, 3))
    sb.t_mul(X, S, out)
    np.testing.assert_allclose(out, X @ S, rtol=1e-13, atol=1e-13)
    C = np.asfortranarray(rng.standard_normal((5003, 3)))
    np.testing.assert_allclose(sb.t_dot(X, C), X.T @ C, rtol=1e-12, atol=1e-12)
    W = C.copy()
    sb.t_sub(W, X, S)
    np.testing.assert_allclose(W, C - X @ S, rtol=1e-12, atol=1e-12)
    Q = sb.basis_buffer(100_000, 90)  # 72 MB
    assert Q.shape == (100_000, 90) and Q.flags.f_contiguous and Q.flags.writeable
    Q[:, 5:9] = 1.0
    assert Q[:, 5:9].sum() == 400_000.0


@pytest.mark.parametrize("use_ctypes", [True, False])
def test_gemm_every_layout_matches_numpy(monkeypatch, use_ctypes):
    # C = alpha A B + beta C through BLAS in place: column- and row-major
    # operands, transposed views and slices with a leading dimension; with the
    # ctypes path off, the numpy fallback.
    from spectral_relief.spectral import kernels as sb

    if use_ctypes and sb.dgemm() is None:
        pytest.skip("numpy's OpenBLAS symbol was not found; the numpy fallback is tested")
    if not use_ctypes:
        monkeypatch.setattr(sb, "dgemm", lambda: None)
    rng = np.random.default_rng(5)
    base = rng.standard_normal((40, 30))
    for order_a in "CF":
        for order_b in "CF":
            for order_c in "CF":
                A = np.array(base[:13, :7], order=order_a)
                B = np.array(rng.standard_normal((7, 5)), order=order_b)
                C0 = np.array(rng.standard_normal((13, 5)), order=order_c)
                for alpha, beta in [(1.0, 0.0), (-1.0, 1.0), (0.5, -2.0)]:
                    C = C0.copy(order="K")
                    sb.gemm(alpha, A, B, beta, C)
                    np.testing.assert_allclose(C, alpha * (A @ B) + beta * C0, rtol=1e-13, atol=1e-13)
    big = np.asfortranarray(rng.standard_normal((50, 20)))
    A, B = big[3:40, 2:9].T, big[5:42, 10:14]  # strided views: lda = 50
    C = np.zeros((7, 4), order="F")
    sb.gemm(1.0, A, B, 0.0, C)
    np.testing.assert_allclose(C, A @ B, rtol=1e-13, atol=1e-13)
    S = rng.standard_normal((7, 4))
    ref = big[:, :7] @ S
    sb.gemm(1.0, big[:, :7], S, 0.0, big[:, 15:19])  # a column block written in place
    np.testing.assert_allclose(big[:, 15:19], ref, rtol=1e-13, atol=1e-13)
    # An output overlapping an input is left to numpy (BLAS would read what
    # it has overwritten); mismatched shapes raise instead of writing past C.
    X = np.asfortranarray(rng.standard_normal((30, 5)))
    S3 = rng.standard_normal((3, 3))
    want = X[:, :3] @ S3
    sb.gemm(1.0, X[:, :3], S3, 0.0, X[:, 1:4])
    np.testing.assert_allclose(X[:, 1:4], want, rtol=1e-13, atol=1e-13)
    P = np.zeros((6, 4), order="F")
    with pytest.raises(ValueError):
        sb.gemm(1.0, np.ones((5, 2)), np.ones((2, 2)), 0.0, P[:3, :2])
    assert not P[3:].any()
