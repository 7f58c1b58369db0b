"""The eigenbasis cannot miss an eigenvalue silently (issue 25).

Meshes with high multiplicities (icospheres: the 2l + 1 copies of l(l + 1);
a cube's surface; a flat torus, whose graph Laplacian has 4- and 8-fold
eigenvalues), every method ``compute_basis`` offers, one and two BLAS
threads, and solvers made to miss a pair on purpose.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from conftest import icosphere
from spectral_relief.errors import SolverError
from spectral_relief.operators.backends import available_backends, inertia
from spectral_relief.operators.laplacian import laplacian
from spectral_relief.spectral import completeness, eigensolve
from spectral_relief.spectral.compute import compute_basis


def _sphere_exact(count):
    ls = np.repeat(np.arange(12), 2 * np.arange(12) + 1)[:count]
    return ls, ls * (ls + 1.0)


def _assert_sphere(lam, count, rel=0.01):
    ls, exact = _sphere_exact(count)
    assert abs(lam[0]) < 1e-10
    np.testing.assert_array_less(np.abs(lam[1:] - exact[1:]) / exact[1:], rel)
    for level in range(1, ls.max() + 1):  # right multiplicity: no copy missing
        assert np.count_nonzero(np.abs(lam - level * (level + 1)) < level + 0.5) == 2 * level + 1


def cube(n: int = 8):
    """Surface of the cube [-1, 1]^3, each face an n x n grid of squares, split in two."""
    t = np.linspace(-1.0, 1.0, n + 1)
    a, b = np.meshgrid(t, t, indexing="ij")
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(),
                  idx[:-1, 1:].ravel()], 1)
    quads = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    Vs, Fs = [], []
    for axis in range(3):
        for side in (-1.0, 1.0):
            P = np.zeros((a.size, 3))
            P[:, axis] = side
            P[:, (axis + 1) % 3], P[:, (axis + 2) % 3] = a.ravel(), b.ravel()
            f = quads if side > 0 else quads[:, ::-1]
            Fs.append(f + sum(v.shape[0] for v in Vs))
            Vs.append(P)
    V, F = np.vstack(Vs), np.vstack(Fs)
    uniq, inv = np.unique(np.round(V, 9), axis=0, return_inverse=True)  # weld the edges
    return uniq, inv.reshape(-1)[F]


def flat_torus(n: int = 24):
    """An n x n periodic grid (a ring torus in 3D); its graph Laplacian is the flat torus's."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    u, v = 2 * np.pi * i.ravel() / n, 2 * np.pi * j.ravel() / n
    V = np.stack([(2 + np.cos(v)) * np.cos(u), (2 + np.cos(v)) * np.sin(u), np.sin(v)], 1)
    at = lambda di, dj: (((i + di) % n) * n + (j + dj) % n).ravel()  # noqa: E731
    F = np.concatenate([np.stack([at(0, 0), at(1, 0), at(1, 1)], 1),
                        np.stack([at(0, 0), at(1, 1), at(0, 1)], 1)])
    return V, F


def _torus_exact(n, count):
    c = 2 - 2 * np.cos(2 * np.pi * np.arange(n) / n)
    # graph Laplacian of the triangulated grid: edges along i, j and the diagonal
    p, q = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    diag = 2 - 2 * np.cos(2 * np.pi * (p + q) / n)
    return np.sort((c[p] + c[q] + diag).ravel())[:count]


def test_inertia_counts_eigenvalues_below_a_shift():
    V, F = icosphere(3)
    L, M = laplacian(V, F)
    lam = la.eigh(L.toarray(), M.toarray(), eigvals_only=True)
    for backend in available_backends():
        for s in (1.0, 7.0, 25.0, 31.0):
            assert inertia(L - s * M, backend=backend) == np.count_nonzero(lam < s)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("method", ["auto", "arpack", "block", "dense"])
@pytest.mark.parametrize("level", [3, 4, 5])
def test_icosphere_clusters_complete(level, method, threads):
    if method == "dense" and level > 3:
        pytest.skip("dense is for small meshes")
    if method == "auto" and level == 5:
        pytest.skip("auto is arpack here")
    V, F = icosphere(level)
    k = {3: 16, 4: 25, 5: 36}[level]  # the levels l each sphere resolves to 1%
    B = compute_basis(V, F, k, method=method, threads=threads)
    _assert_sphere(B.eigenvalues, k, rel=0.02 if level == 3 else 0.01)
    check = B.info["completeness"]
    assert check["check"] == "inertia" and check["below"] >= k


@pytest.mark.slow
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("method", ["arpack", "block"])
def test_icosphere_40k_all_eleven_copies(method, threads):
    # The case of issue 25: one thread, ARPACK, k = 36 lost a copy of 29.98.
    V, F = icosphere(6)
    B = compute_basis(V, F, 36, method=method, threads=threads)
    _assert_sphere(B.eigenvalues, 36, rel=0.005)
    assert B.info["completeness"]["below"] == 36


@pytest.mark.parametrize("method", ["arpack", "block", "dense"])
def test_cube_matches_dense(method):
    V, F = cube(8)  # 386 vertices: octahedral symmetry, 2- and 3-fold eigenvalues
    ref = compute_basis(V, F, 40, method="dense").eigenvalues
    for k in (20, 40):  # cut through clusters or not
        B = compute_basis(V, F, k, method=method)
        np.testing.assert_allclose(B.eigenvalues, ref[:k], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("method", ["arpack", "block", "dense"])
def test_flat_torus_multiplicities(method, threads):
    n = 24  # 576 vertices; eigenvalues of multiplicity 6 and 12 (hexagonal symmetry)
    V, F = flat_torus(n)
    exact = _torus_exact(n, 60)
    for k in (31, 37, 60):
        B = compute_basis(V, F, k, laplacian="uniform", method=method, threads=threads)
        np.testing.assert_allclose(B.eigenvalues, exact[:k], rtol=1e-8, atol=1e-9)


def _dropping(solver, drop):
    """Wrap an eigensolver so that it loses pair ``drop`` and returns one more at the top."""
    def wrapped(L, M, k, *args, **kw):
        lam, phi = solver(L, M, k + 1, *args, **kw)
        keep = np.delete(np.arange(k + 1), drop)
        return lam[keep], phi[:, keep]
    return wrapped


@pytest.mark.parametrize("method", ["arpack", "block"])
def test_a_missed_copy_is_found_and_repaired(monkeypatch, method):
    V, F = icosphere(4)
    k = 25
    ref = compute_basis(V, F, k).eigenvalues
    name = "_arpack" if method == "arpack" else "_block"
    monkeypatch.setattr(eigensolve, name, _dropping(getattr(eigensolve, name), 20))  # a copy of l = 4
    B = compute_basis(V, F, k, method=method)
    check = B.info["completeness"]
    # ARPACK asked for 26 pairs here misses copies of l = 4 on its own as well
    assert check["missed"] >= 1 and check["rounds"] >= 1
    np.testing.assert_allclose(B.eigenvalues, ref, rtol=1e-9, atol=1e-10)
    _assert_sphere(B.eigenvalues, k)
    L, _ = laplacian(V, F)
    R = L @ B.eigenvectors - (B.mass @ B.eigenvectors) * B.eigenvalues
    assert np.abs(R).max() < 1e-6
    G = B.eigenvectors.T @ (B.mass @ B.eigenvectors)
    assert np.abs(G - np.eye(k)).max() < 1e-8


def test_a_miss_the_repair_cannot_mend_is_an_error(monkeypatch):
    V, F = icosphere(4)
    monkeypatch.setattr(eigensolve, "_arpack", _dropping(eigensolve._arpack, 20))
    monkeypatch.setattr(completeness, "_deflated",
                        lambda L, M, phi, want, *a, **kw: (np.full(want, 1e9), np.zeros((phi.shape[0], want))))
    with pytest.raises(SolverError, match="missing"):
        compute_basis(V, F, 25, method="arpack")


def test_a_truncated_krylov_basis_is_caught():
    # A basis of at most 8 * maxiter = 16 vectors cannot hold 25 pairs: the
    # solver must either converge (after its polish) or say so, never return
    # a basis with a copy missing.
    V, F = icosphere(4)
    try:
        B = compute_basis(V, F, 25, method="block", maxiter=2)
    except SolverError:
        return
    _assert_sphere(B.eigenvalues, 25)


def test_probe_finds_a_miss_without_the_count(monkeypatch):
    V, F = icosphere(4)
    monkeypatch.setattr(completeness, "INERTIA_MAX_N", 100)  # as on a large mesh
    monkeypatch.setattr(eigensolve, "_arpack", _dropping(eigensolve._arpack, 20))
    B = compute_basis(V, F, 25, method="arpack")
    assert B.info["completeness"]["check"] == "probe"
    assert B.info["completeness"]["missed"] >= 1
    _assert_sphere(B.eigenvalues, 25)


def test_superlu_inertia_agrees():
    A = sp.diags([3.0, -1.0, 2.0, -4.0, 5.0]).tocsc()
    assert inertia(A, backend="superlu") == 2
