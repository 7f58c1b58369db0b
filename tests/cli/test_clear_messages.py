"""Clear messages and short output (issue 25): degenerate meshes, truncated
PLY files, relief's summary, tune's --no-metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import icosphere
from spectral_relief import Mesh, save
from spectral_relief.cli.main import EXIT_FAILED, main
from spectral_relief.meshops.description import degeneracy

POINT = (np.ones((4, 3)), np.array([[0, 1, 2], [1, 3, 2]]))
LINE = (np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.]]), np.array([[0, 1, 2], [1, 2, 3]]))


def test_degeneracy_names_the_case():
    assert degeneracy(*POINT) == "all 4 vertices are at one point"
    assert degeneracy(*LINE) == "all 2 faces have zero area"
    assert degeneracy(*icosphere(1)) is None
    V, F = icosphere(1)
    assert degeneracy(V, F[:0]) == "it has no faces"


def _write_ascii_ply(path, V, F):
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(F)}\nproperty list uchar int vertex_indices\n"
            "end_header\n")
    body = "".join(f"{x} {y} {z}\n" for x, y, z in V) + "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    path.write_text(head + body)  # written by hand: a writer could drop the degenerate faces


@pytest.mark.parametrize("case, words", [(POINT, "all 4 vertices are at one point"),
                                         (LINE, "all 2 faces have zero area")])
def test_degenerate_mesh_is_reported_and_refused(case, words, tmp_path, capsys):
    src = tmp_path / "d.ply"
    _write_ascii_ply(src, *case)
    assert main(["info", str(src), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["degenerate"] == words
    for cmd in (["eigen", str(src), "-k", "5"], ["relief", str(src), "-o", str(tmp_path / "r.ply")],
                ["basrelief", str(src), "-o", str(tmp_path / "b.png")]):
        rc = main(cmd)
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == EXIT_FAILED and len(err) == 1, (cmd, err)
        assert "degenerate mesh" in err[0] and words in err[0], err


@pytest.mark.parametrize("binary", [True, False])
def test_truncated_ply_says_what_was_promised_and_where_it_ends(binary, tmp_path, capsys):
    V, F = icosphere(3)  # 642 vertices, 1280 faces
    full = save(Mesh(V, F), tmp_path / "full.ply", binary=binary)
    data = full.read_bytes()
    cut = tmp_path / "cut.ply"
    cut.write_bytes(data[:int(0.6 * len(data))])
    assert main(["info", str(cut)]) == EXIT_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "truncated PLY" in err[0] and "642 vertex, 1,280 face" in err[0], err
    if binary:  # 642 vertices of 3 floats or doubles, then 13-byte triangles
        vsize = 24 if b"property double x" in data else 12
        at = (int(0.6 * len(data)) - data.index(b"end_header\n") - 11 - 642 * vsize) // 13 + 1
        assert f"ends after {int(0.6 * len(data)) - data.index(b'end_header') - 11:,} bytes, " \
               f"in face {at:,} of 1,280" in err[0], err
    else:  # one element a line
        lines = data[:int(0.6 * len(data))].split(b"end_header\n")[1].count(b"\n") + 1
        assert f"ends after {lines:,} lines, in vertex {lines + 1:,} of 642" in err[0], err


def test_relief_prints_a_short_summary_unless_verbose(tmp_path, capsys):
    V, F = icosphere(2)
    src = save(Mesh(V * [1.0, 0.8, 0.5], F), tmp_path / "blob.ply")
    assert main(["relief", str(src), "-o", str(tmp_path / "r.stl"), "--k", "8", "--width", "50",
                 "--depth", "5", "--base", "2"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert 5 <= len(out) <= 12, out
    assert out[0].endswith("r.stl") and "mm" in out[1] and out[2].startswith("view:")
    assert any(line.startswith("solver:") for line in out)
    assert main(["relief", str(src), "-o", str(tmp_path / "r.stl"), "--k", "8", "--verbose"]) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) > 30


def test_width_is_the_plate_in_both_reliefs(tmp_path):
    # basrelief --width 100 --base 2 made a 104.3 mm plate (outline + margin)
    import spectral_relief as sr

    V, F = icosphere(3)
    src = save(Mesh(V * [1.0, 0.6, 0.4], F), tmp_path / "blob.ply")
    for cmd in ("basrelief", "relief"):
        out = tmp_path / f"{cmd}.stl"
        assert main([cmd, str(src), "-o", str(out), "--width", "100", "--base", "2"]) == 0
        ext = np.ptp(sr.load(out).vertices, axis=0)
        assert max(ext[0], ext[1]) == pytest.approx(100.0, rel=1e-6), (cmd, ext)
