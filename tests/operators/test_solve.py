"""Tests of spectral_relief.operators.solve: backends, constrained reconstruction, checks."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import grid, icosphere, shared_mesh
from spectral_relief.errors import ParameterError, SolverError
from spectral_relief.operators.laplacian import laplacian
from spectral_relief.operators.solve import (ConstrainedSolver, Factor, available_backends,
                                             factorize)

BACKENDS = available_backends()


def _rel(X, V) -> float:
    return float(np.linalg.norm(X - V) / np.linalg.norm(V))


def _load(path):
    from spectral_relief.meshio.io import load

    return tuple(load(path))


def _one_per_component(L, rng, extra: int):
    from scipy.sparse.csgraph import connected_components

    count, labels = connected_components(L, directed=False)
    first = np.array([np.flatnonzero(labels == k)[0] for k in range(count)])
    more = rng.choice(L.shape[0], size=min(extra, L.shape[0]), replace=False)
    return np.unique(np.concatenate([first, more]))


# ---------------------------------------------------------------- factorize


def test_superlu_is_always_available():
    assert "superlu" in BACKENDS
    assert set(BACKENDS) <= {"cholmod", "superlu"}


@pytest.mark.parametrize("backend", BACKENDS)
def test_factorize_spd_matches_dense_solve(backend):
    V, F = icosphere(2)
    L, M = laplacian(V, F)
    A = L + 0.1 * M
    f = factorize(A, backend=backend)
    assert isinstance(f, Factor) and f.backend == backend and f.shape == A.shape
    rng = np.random.default_rng(0)
    B = rng.standard_normal((A.shape[0], 3))
    ref = np.linalg.solve(A.toarray(), B)
    X = f.solve(B)
    assert X.shape == B.shape and np.allclose(X, ref, rtol=1e-10, atol=1e-12)
    x = f(B[:, 0])
    assert x.shape == (A.shape[0],) and np.allclose(x, ref[:, 0], rtol=1e-10, atol=1e-12)
    with pytest.raises(ParameterError):
        f.solve(B[:-1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_factorize_shifted_indefinite_matrix(backend):
    # L - 0.5 M has one negative eigenvalue (0 - 0.5) and the rest positive:
    # what an eigensolver's shift-invert operator sees.
    V, F = icosphere(3)
    L, M = laplacian(V, F)
    A = (L - 0.5 * M).tocsc()
    f = factorize(A, backend=backend)
    if backend == "cholmod":
        assert f.method == "ldl"
    rng = np.random.default_rng(1)
    b = rng.standard_normal(A.shape[0])
    x = f.solve(b)
    assert np.linalg.norm(A @ x - b) < 1e-10 * np.linalg.norm(b) * np.linalg.norm(x)
    assert np.allclose(x, np.linalg.solve(A.toarray(), b), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_factorize_exactly_singular_raises(backend):
    A = sp.diags([1.0, 2.0, 0.0, 3.0]).tocsc()
    with pytest.raises(SolverError):
        factorize(A, backend=backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_refactor_new_shift_same_pattern(backend):
    V, F = icosphere(3)
    L, M = laplacian(V, F)
    f = factorize(L + 0.1 * M, backend=backend)
    b = np.random.default_rng(2).standard_normal(V.shape[0])
    for shift in (0.5, -0.5):  # PD, then indefinite
        A = (L + shift * M).tocsc()
        g = f.refactor(A)
        assert g.backend == backend
        assert np.allclose(g.solve(b), np.linalg.solve(A.toarray(), b), rtol=1e-8, atol=1e-10)
    assert np.allclose(f.solve(b), np.linalg.solve((L + 0.1 * M).toarray(), b), rtol=1e-8, atol=1e-10)
    with pytest.raises(ParameterError):
        f.refactor(sp.identity(4))


def test_factorize_rejects_bad_arguments():
    with pytest.raises(ParameterError):
        factorize(sp.identity(3), backend="umfpack")
    with pytest.raises(ParameterError):
        factorize(sp.csr_matrix((3, 4)))


def test_factorize_thread_limit_gives_same_answer():
    A = sp.diags([2.0, 3.0, 4.0]).tocsc()
    assert np.allclose(factorize(A, threads=1).solve(np.ones(3)), [0.5, 1 / 3, 0.25])


# ---------------------------------------------------------------- exact reconstruction


MESHES = {
    "sphere": lambda: icosphere(3),  # closed
    "grid": lambda: grid(20, 15),  # boundary
}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mode,weight", [("hard", 1.0), ("soft", 1.0), ("soft", 1e4)])
@pytest.mark.parametrize("kind", ["uniform", "cotan"])
@pytest.mark.parametrize("mesh", sorted(MESHES))
def test_constraints_at_original_positions_reconstruct_exactly(mesh, kind, mode, weight, backend):
    V, F = MESHES[mesh]()
    V = V + np.array([0.3, -2.0, 5.0])  # off the origin, so the relative error means something
    L, _ = laplacian(V, F, kind=kind)
    C = np.random.default_rng(3).choice(V.shape[0], 7, replace=False)
    s = ConstrainedSolver(L, C, mode=mode, weight=weight, backend=backend)
    X = s.solve(L @ V, V[C])
    assert X.shape == V.shape
    assert _rel(X, V) < 1e-9
    if mode == "hard":
        assert np.array_equal(X[C], V[C])


@pytest.mark.meshes
@pytest.mark.parametrize("name", ["stanford-bunny.obj", "alligator.obj", "teapot.obj"])
@pytest.mark.parametrize("mode,weight", [("hard", 1.0), ("soft", 1e3)])
def test_exact_reconstruction_on_scans(name, mode, weight):
    # Bunny: scan with holes; alligator: open surface; teapot: 19 parts.
    V, F = _load(shared_mesh(name))
    rng = np.random.default_rng(4)
    for kind in ("uniform", "cotan"):
        L, _ = laplacian(V, F, kind=kind)
        C = _one_per_component(L, rng, 64)
        for backend in BACKENDS:
            X = ConstrainedSolver(L, C, mode=mode, weight=weight, backend=backend).solve(L @ V, V[C])
            assert _rel(X, V) < 1e-9, (kind, backend)


# ---------------------------------------------------------------- against references


def test_hard_matches_dense_reference_and_reuses_the_factor():
    V, F = grid(8, 6)
    L, _ = laplacian(V, F, kind="cotan")
    n = V.shape[0]
    C = np.array([0, 13, 47])
    free = np.setdiff1d(np.arange(n), C)
    s = ConstrainedSolver(L, C)
    Ld = L.toarray()
    rng = np.random.default_rng(5)
    delta = rng.standard_normal((n, 3))
    for _ in range(3):  # new targets, same factor object
        T = rng.standard_normal((3, 3))
        X = s.solve(delta, T)
        ref = np.linalg.solve(Ld[np.ix_(free, free)], delta[free] - Ld[np.ix_(free, C)] @ T)
        assert np.allclose(X[free], ref, rtol=1e-10, atol=1e-10)
        assert np.array_equal(X[C], T)
    f = s.factor
    s.solve(delta[:, 0], T[:, 0])
    assert s.factor is f


def test_soft_matches_least_squares_reference():
    V, F = grid(7, 7)
    L, _ = laplacian(V, F, kind="uniform")
    n = V.shape[0]
    C = np.array([3, 20, 40])
    w = np.array([0.5, 2.0, 7.0])
    rng = np.random.default_rng(6)
    delta = rng.standard_normal((n, 2))
    T = rng.standard_normal((3, 2))
    X = ConstrainedSolver(L, C, mode="soft", weight=w).solve(delta, T)
    S = np.zeros((3, n))
    S[np.arange(3), C] = w
    A = np.vstack([L.toarray(), S])
    b = np.vstack([delta, w[:, None] * T])
    ref = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.allclose(X, ref, rtol=1e-9, atol=1e-9)


def test_soft_tends_to_constrained_least_squares_as_weight_grows():
    # As w -> inf the soft energy becomes min |L X - delta|^2 subject to X_C = T
    # (which is not the hard system unless delta is consistent).
    V, F = icosphere(2)
    L, _ = laplacian(V, F)
    n = V.shape[0]
    C = np.array([0, 5, 77])
    free = np.setdiff1d(np.arange(n), C)
    rng = np.random.default_rng(7)
    delta, T = rng.standard_normal((n, 3)), rng.standard_normal((3, 3))
    Ld = L.toarray()
    ref = np.empty((n, 3))
    ref[C] = T
    ref[free] = np.linalg.lstsq(Ld[:, free], delta - Ld[:, C] @ T, rcond=None)[0]
    errs = [np.abs(ConstrainedSolver(L, C, mode="soft", weight=w).solve(delta, T) - ref).max()
            for w in (1e1, 1e2, 1e3)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-4


# ---------------------------------------------------------------- components and pseudo-edges


def _two_grids():
    V1, F1 = grid(6, 6)
    V2, F2 = grid(4, 5)
    V2 = V2 + [3.0, 0.0, 1.0]
    return np.vstack([V1, V2]), np.vstack([F1, F2 + V1.shape[0]]), V1.shape[0]


def test_unconstrained_component_is_reported_with_its_size():
    V, F, n1 = _two_grids()
    L, _ = laplacian(V, F)
    with pytest.raises(ParameterError, match=r"1 of 2 connected components.*sizes in vertices: 20"):
        ConstrainedSolver(L, [0, 5])
    with pytest.raises(ParameterError, match="2 of 2"):
        ConstrainedSolver(L, [], mode="soft")


def test_pseudo_edges_join_components_and_keep_offsets():
    V, F, n1 = _two_grids()
    E = np.array([[n1 - 1, n1], [n1 - 6, n1 + 3]])
    for kind in ("uniform", "cotan"):
        L, _ = laplacian(V, F, kind=kind)
        for mode in ("hard", "soft"):
            s = ConstrainedSolver(L, [0, 7], mode=mode, pseudo_edges=E, pseudo_weight=0.1)
            X = s.solve(L @ V, V[[0, 7]], pseudo_offsets=V[E[:, 0]] - V[E[:, 1]])
            assert _rel(X, V) < 1e-9
            with pytest.raises(ParameterError, match="pseudo_offsets"):
                s.solve(L @ V, V[[0, 7]])
    with pytest.raises(ParameterError):
        ConstrainedSolver(L, [0], pseudo_edges=[[3, 3]])


def test_input_checks():
    V, F = grid(4, 4)
    L, _ = laplacian(V, F)
    with pytest.raises(ParameterError, match="repeat"):
        ConstrainedSolver(L, [1, 1])
    with pytest.raises(ParameterError, match="out of range"):
        ConstrainedSolver(L, [16])
    with pytest.raises(ParameterError):
        ConstrainedSolver(L, [1], mode="firm")
    with pytest.raises(ParameterError):
        ConstrainedSolver(L, [1], mode="soft", weight=0.0)
    with pytest.raises(ParameterError):
        ConstrainedSolver(L.toarray(), [1])
    s = ConstrainedSolver(L, np.arange(16) == 5)  # boolean mask
    assert s.constrained.tolist() == [5]
    with pytest.raises(ParameterError, match="targets"):
        s.solve(L @ V, V[:2])
    with pytest.raises(ParameterError, match="delta"):
        s.solve((L @ V)[:-1], V[[5]])


# ---------------------------------------------------------------- property test


@st.composite
def _problems(draw):
    nx = draw(st.integers(2, 7))
    ny = draw(st.integers(2, 7))
    parts = draw(st.integers(1, 3))
    Vs, Fs, off = [], [], 0
    for p in range(parts):
        V, F = grid(nx + p, ny)
        Vs.append(V + [2.0 * p, 0.0, 0.0])
        Fs.append(F + off)
        off += V.shape[0]
    V, F = np.vstack(Vs), np.vstack(Fs)
    sizes = [v.shape[0] for v in Vs]
    starts = np.cumsum([0] + sizes[:-1])
    # At least one constraint per component, then any others.
    C = [int(s + draw(st.integers(0, z - 1))) for s, z in zip(starts, sizes)]
    C += draw(st.lists(st.integers(0, V.shape[0] - 1), max_size=V.shape[0]))
    C = np.unique(C)
    kind = draw(st.sampled_from(["uniform", "cotan"]))
    seed = draw(st.integers(0, 2**32 - 1))
    backend = draw(st.sampled_from(BACKENDS))
    return V, F, C, kind, seed, backend


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_problems())
def test_random_hard_constraints_give_finite_exact_rows(problem):
    V, F, C, kind, seed, backend = problem
    L, _ = laplacian(V, F, kind=kind)
    rng = np.random.default_rng(seed)
    delta = rng.standard_normal((V.shape[0], 3))
    T = rng.uniform(-10, 10, size=(C.size, 3))
    s = ConstrainedSolver(L, C, backend=backend)
    X = s.solve(delta, T)
    assert np.all(np.isfinite(X))
    assert np.array_equal(X[C], T)
    free = np.setdiff1d(np.arange(V.shape[0]), C)
    if free.size:
        r = (L @ X - delta)[free]
        assert np.abs(r).max() < 1e-8 * (1 + np.abs(delta).max() + np.abs(T).max())
