"""The relief solvers: exact (one grounded factorisation) against direct."""

import numpy as np
import pytest

import spectral_relief as sr
from spectral_relief import ParameterError
from spectral_relief.operators.laplacian import cotangent_laplacian, uniform_laplacian
from spectral_relief.relief import ReliefParams, ReliefSession, high_relief
from spectral_relief.relief.attenuation import Attenuation
from spectral_relief.relief.constraints import Constraints, PseudoEdges
from spectral_relief.relief.parts import nearest_component_pairs
from spectral_relief.relief.exact_solver import ExactSolver
from spectral_relief.relief.solvers import DirectSolver
from spectral_relief.meshops.topology import vertex_components
from conftest import grid, icosphere, shared_mesh, shared_mesh_paths


def _constraints(C, depth):
    empty = np.zeros(0)
    return Constraints(Attenuation(*(empty,) * 8), np.asarray(C), np.asarray(depth, float),
                       np.zeros(0, np.int64))


def _problem(V, F, count=24, seed=0):
    """Random constrained vertices (one at least per component) and pseudo-edges."""
    rng = np.random.default_rng(seed)
    nc, comp = vertex_components(len(V), F)
    used = np.unique(F)
    firsts = [int(used[comp[used] == c][0]) for c in np.unique(comp[used])]
    C = np.unique(np.r_[rng.choice(used, min(count, used.size), replace=False), firsts])
    z = V @ np.array([0.3, 0.5, 0.8])  # oblique: flat meshes (alligator) get depth too
    z -= z.min()
    cons = _constraints(C, 0.3 * z[C] + 0.01 * rng.standard_normal(C.size) * np.ptp(z))
    pseudo = None
    if len(firsts) > 1:
        pairs = nearest_component_pairs(V, comp)
        off = V[pairs[:, 0]] - V[pairs[:, 1]]
        off[:, 2] *= 0.5
        pseudo = PseudoEdges(pairs, off, 0.7, "nearest")
    return cons, pseudo


def _rel_diff(X1, X2):
    return float(np.abs(X1 - X2).max() / np.ptp(X2[:, 2]))


def two_parts():
    Vg, Fg = grid(16, 16, size=3.0)
    Vg[:, 2] = 0.2 * np.sin(2 * Vg[:, 0])
    Vs, Fs = icosphere(2, radius=0.6)
    Vs += [1.5, 1.5, 1.0]
    return np.vstack([Vg, Vs]), np.vstack([Fg, Fs + len(Vg)])


@pytest.mark.parametrize("op", [uniform_laplacian, cotangent_laplacian])
@pytest.mark.parametrize("mode", ["hard", "soft"])
@pytest.mark.parametrize("with_pseudo", [False, True])
def test_exact_equals_direct_on_two_parts(op, mode, with_pseudo):
    V, F = two_parts()
    L = op(V, F)
    cons, pseudo = _problem(V, F)
    pseudo = pseudo if with_pseudo else None
    X1, info = ExactSolver(L).solve(V, cons, pseudo, mode=mode, weight=10.0)
    X2, _ = DirectSolver(L).solve(V, cons, pseudo, mode=mode, weight=10.0)
    assert _rel_diff(X1, X2) < 1e-8
    assert info["solver"] == "exact"
    # Only depth moves: x and y are the scene's exactly.
    np.testing.assert_array_equal(X1[:, :2], V[:, :2])
    if mode == "hard":
        np.testing.assert_allclose(X1[cons.vertices, 2], cons.depth, atol=1e-12 * np.ptp(V))


def test_nothing_constrained_to_move_gives_the_scene_back():
    V, F = two_parts()
    L = uniform_laplacian(V, F)
    cons, pseudo = _problem(V, F)
    cons = _constraints(cons.vertices, V[cons.vertices, 2])
    pseudo = PseudoEdges(pseudo.pairs, V[pseudo.pairs[:, 0]] - V[pseudo.pairs[:, 1]], 1.0, "nearest")
    for mode in ("hard", "soft"):
        X, _ = ExactSolver(L).solve(V, cons, pseudo, mode=mode, weight=3.0)
        assert _rel_diff(X, V) < 1e-10


def test_green_columns_are_cached_per_vertex():
    V, F = two_parts()
    ex = ExactSolver(uniform_laplacian(V, F), resolve=True)
    cons, _ = _problem(V, F, count=20)
    ex.solve(V, cons, None, mode="soft", weight=10.0)
    first = ex.solves
    # New target values on the same vertices: no new Green's function; soft
    # constraints cost one single-column solve, the single relief's
    # arithmetic (so that tune equals relief bit for bit, issue 25).
    cons2 = _constraints(cons.vertices, cons.depth * 0.5)
    _, info = ex.solve(V, cons2, None, mode="soft", weight=5.0)
    assert ex.solves == first + 1 and info["new_columns"] == 1
    # A set sharing half its vertices: all its Green's functions again, in one
    # block as a single solve computes them (CHOLMOD rounds a column differently
    # beside other columns; a tune line after a change of k equals relief so).
    C3 = np.unique(np.r_[cons.vertices[:10], cons.vertices[-2:],
                         np.setdiff1d(np.arange(40, 50), cons.vertices)])
    X3, info = ex.solve(V, _constraints(C3, V[C3, 2] * 0.2), None, mode="hard", weight=1.0)
    assert info["new_columns"] == C3.size
    fresh = ExactSolver(uniform_laplacian(V, F), resolve=True)
    Xf, _ = fresh.solve(V, _constraints(C3, V[C3, 2] * 0.2), None, mode="hard", weight=1.0)
    assert np.array_equal(X3, Xf)


def test_a_component_without_constraint_is_an_error():
    V, F = two_parts()
    cons = _constraints([0, 5], [0.0, 0.0])  # both on the ground sheet
    with pytest.raises(ParameterError, match="no constrained vertex"):
        ExactSolver(uniform_laplacian(V, F)).solve(V, cons, None, mode="soft", weight=1.0)


@pytest.mark.parametrize("constraints", ["hard", "soft"])
@pytest.mark.parametrize("connect", ["none", "order"])
def test_pipeline_exact_equals_direct(constraints, connect):
    V, F = two_parts()
    common = dict(k=12, constraints=constraints, connect=connect, depth=0.5, view="front")
    a = high_relief(V, F, params=ReliefParams(method="seed", solver="exact", **common))
    b = high_relief(V, F, params=ReliefParams(method="seed", solver="direct", **common))
    assert a.metrics["solver"] == "exact" and b.metrics["solver"] == "direct"
    assert _rel_diff(a.surface.vertices, b.surface.vertices) < 1e-8


def test_auto_picks_exact_and_says_so():
    V, F = two_parts()
    s = ReliefSession(V, F, params=ReliefParams(method="seed", k=8, view="front"))
    assert s.solver.name == "exact" and s.solver_choice.startswith("auto: exact")
    assert s.solve().metrics["solver_choice"] == s.solver_choice


def test_session_resolve_equals_one_shot():
    V, F = two_parts()
    s = ReliefSession(V, F, params=ReliefParams(method="seed", k=8, view="front"))
    for change in (dict(beta=0.3), dict(depth=0.4, plane_offset=0.1), dict(weight=3.0), dict(k=12)):
        r = s.solve(**change)
        one = high_relief(V, F, params=ReliefParams(method="seed", **{"k": 8, "view": "front", **change}))
        assert _rel_diff(r.surface.vertices, one.surface.vertices) < 1e-9


@pytest.mark.meshes
@pytest.mark.parametrize("name", [p.name for p in shared_mesh_paths()])
def test_exact_equals_direct_on_shared_meshes(name):
    from spectral_relief.meshops.repairing import repair

    V, F = repair(sr.load(shared_mesh(name)))[0]
    cons, pseudo = _problem(V, F, count=32)
    L = uniform_laplacian(V, F)
    ex, di = ExactSolver(L), DirectSolver(L)
    for mode in ("hard", "soft"):
        for ps in ((None, pseudo) if pseudo is not None else (None,)):
            X1, _ = ex.solve(V, cons, ps, mode=mode, weight=10.0)
            X2, _ = di.solve(V, cons, ps, mode=mode, weight=10.0)
            assert _rel_diff(X1, X2) < 1e-8, (mode, ps is not None)


def test_column_blocks_give_the_one_block_solution(monkeypatch):
    """Large right-hand sides are solved in column blocks (memory): the same
    Green's functions, reconstruction and second block to round-off."""
    V, F = two_parts()
    L = uniform_laplacian(V, F)
    cons, _ = _problem(V, F, count=20)
    one = ExactSolver(L, resolve=True)
    X1, _ = one.solve(V, cons, None, mode="soft", weight=10.0)
    monkeypatch.setattr(ExactSolver, "BLOCK_BYTES", 3 * 8 * L.shape[0])  # 3 columns a block
    blocks = ExactSolver(L, resolve=True)
    X2, _ = blocks.solve(V, cons, None, mode="soft", weight=10.0)
    U = np.sort(cons.vertices)
    np.testing.assert_allclose(blocks.green(U), one.green(U), rtol=0, atol=1e-12)
    np.testing.assert_allclose(X2, X1, rtol=0, atol=1e-10)


def test_exact_and_direct_answer_the_solver_interface():
    # The defaults of a solver on the full operator: no options, the budget's own
    # split, no thread limit; the session calls them without asking which runs.
    from contextlib import nullcontext

    from spectral_relief.relief.solvers import ReliefSolver

    V, F = two_parts()
    L = uniform_laplacian(V, F)
    p = ReliefParams(method="seed", basis_size=50, spectral_compression=0.0)
    for s in (ExactSolver(L), DirectSolver(L)):
        assert ReliefSolver in type(s).__mro__
        assert s.solve_options(p) == {} and s.budget_extras(p) == {}
        assert s.budget_split(p, 1.0) == (None, 1.0)
        assert isinstance(s.solve_context(), nullcontext)
        s.release_columns()
    ex = ExactSolver(L)
    cons, _ = _problem(V, F)
    ex.solve(V, cons, None, mode="soft", weight=1.0)
    assert ex._green
    ex.release_columns()
    assert not ex._green


def test_no_branch_on_a_solver_name_outside_the_solvers():
    import re
    from pathlib import Path

    pkg = Path(sr.__file__).parent
    solvers = {"solvers.py", "exact_solver.py", "spectral_solver.py"}
    pattern = re.compile(r"\.name\s*[!=]=|name\s*[!=]=\s*['\"]spectral['\"]")
    hits = [f"{p.relative_to(pkg)}:{i}" for p in pkg.rglob("*.py") if p.name not in solvers
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, hits
