"""Self-checks before writing (issue 17, case 3): a result that fails the
package's own checks is an error, not a file."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import icosphere
from spectral_relief import Mesh, RenderError, SolverError, save
from spectral_relief.cli.main import main
from spectral_relief.cli.selfcheck import check_eigenpairs, check_foreground, check_relief

POINT = b"v 0 0 0\nv 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\nf 1 3 4\n"  # four vertices at one point


def test_check_eigenpairs():
    check_eigenpairs(np.array([1e-12, 3e-9]), 1e-13)
    with pytest.raises(SolverError, match=r"not M-orthonormal \(error 0.5"):
        check_eigenpairs(np.array([1e-12]), 0.5)
    with pytest.raises(SolverError, match="residual 0.01 is above"):
        check_eigenpairs(np.array([1e-12, 1e-2]), 1e-13)
    with pytest.raises(SolverError, match="residual nan"):
        check_eigenpairs(np.array([np.nan]), 0.0)


def test_check_foreground():
    img = np.full((40, 50, 3), 255, np.uint8)
    with pytest.raises(RenderError, match="0 of 2000 pixels"):
        check_foreground(img)
    img[10:20, 10:20] = (30, 60, 90)
    assert check_foreground(img) == pytest.approx(100 / 2000)


def test_check_relief():
    V = np.array([[0, 0, 0.0], [1, 0, 0.5], [0, 1, 0.2]])
    check_relief(V, depth=0.5)
    check_relief(V, depth=None)
    with pytest.raises(SolverError, match=r"depth range \[0, 0.5\] is outside the budget \[0, 0.4\]"):
        check_relief(V, depth=0.4)
    with pytest.raises(SolverError, match="outside the budget"):
        check_relief(V - [0, 0, 0.1], depth=0.5)  # behind the plane
    with pytest.raises(SolverError, match="1 vertices of the result are NaN"):
        check_relief(np.vstack([V, [np.nan, 0, 0]]), depth=0.5)
    with pytest.raises(SolverError, match="no vertices"):
        check_relief(np.zeros((0, 3)), depth=0.5)


def test_eigen_on_collapsed_mesh_fails_and_writes_nothing(tmp_path, capsys):
    p = tmp_path / "point.obj"
    p.write_bytes(POINT)
    rc = main(["eigen", str(p), "-k", "2", "-o", str(tmp_path / "b.npz")])
    err = capsys.readouterr().err
    # refused before the solve since issue 25 (the self-check caught it after)
    assert rc == 1 and "degenerate mesh: all 4 vertices are at one point" in err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["point.obj"]


def test_render_of_collapsed_mesh_fails_and_writes_nothing(tmp_path, capsys):
    p = tmp_path / "point.obj"
    p.write_bytes(POINT)
    rc = main(["render", str(p), "-o", str(tmp_path / "r.png")])
    err = capsys.readouterr().err
    assert rc == 1 and "no foreground" in err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["point.obj"]


def test_good_results_pass_their_checks(tmp_path, capsys):
    V, F = icosphere(2)
    p = save(Mesh(V, F), tmp_path / "s.ply")
    assert main(["eigen", str(p), "-k", "4", "-o", str(tmp_path / "b.npz")]) == 0
    assert main(["relief", str(p), "-o", str(tmp_path / "r.ply"), "--k", "8", "--depth", "0.3"]) == 0
    assert (tmp_path / "b.npz").is_file() and (tmp_path / "r.ply").is_file()
