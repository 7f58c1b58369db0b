"""OBJ face indices are checked before pymeshlab reads the file (issue 17, case 1).

pymeshlab's OBJ reader reads out of bounds for a face naming a vertex the
file does not have: every command died with exit code 139.  These tests run
the commands in subprocesses, where a segmentation fault shows as the exit
status.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import REPO
from spectral_relief import MeshError, MeshFileError
from spectral_relief.meshio.io import load

TRI = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n"


@pytest.mark.parametrize("face, words", [
    (b"f 1 2 999999\n", "references vertex 999999 but the file has 3 vertices"),
    (b"f 1 2 4\n", "references vertex 4 but the file has 3 vertices"),
    (b"f 1 2 0\n", "vertex 0 (OBJ numbers vertices from 1)"),
    (b"f -3 -2 -4\n", "relative vertex -4, before the first vertex"),
    (b"f 1/1/1 2/2/2 9/9/9\n", "references vertex 9"),
    (b"f 1 2 3 # ok\nf 1 2 99 # not\n", "line 5"),
])
def test_out_of_range_obj_faces_raise_naming_the_line(tmp_path, face, words):
    p = tmp_path / "bad.obj"
    p.write_bytes(TRI + face)
    with pytest.raises(MeshError) as info:
        load(p)
    assert words in str(info.value) and "line" in str(info.value)


def test_forward_reference_is_an_error_not_a_silent_drop(tmp_path):
    p = tmp_path / "fwd.obj"
    p.write_bytes(b"v 0 0 0\nf 1 2 3\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(MeshError, match="defined only after this line"):
        load(p)


@pytest.mark.parametrize("face, words", [
    (b"f 1 2 x\n", "'x', which is not a vertex number"),
    (b"f 1 2\n", "a face with 2 corner(s)"),
    (b"f 1 2 99999999999999999999999\n", "not a vertex number"),
])
def test_malformed_obj_faces(tmp_path, face, words):
    p = tmp_path / "bad.obj"
    p.write_bytes(TRI + face)
    with pytest.raises(MeshFileError) as info:
        load(p)
    assert words in str(info.value)


def test_relative_indices_are_resolved(tmp_path):
    p = tmp_path / "rel.obj"
    p.write_bytes(TRI + b"v 1 1 0\nf -4 -3 -2\nv 2 2 2\nf -1 -2 -3\n")
    m = load(p)
    assert m.faces.tolist() == [[0, 1, 2], [4, 3, 2]]


@pytest.mark.parametrize("argv", [
    ["info"], ["relief", "-o", "{out}/r.ply"], ["render", "-o", "{out}/r.png"],
    ["basrelief", "-o", "{out}/b.png"], ["eigen", "-k", "2"],
])
@pytest.mark.parametrize("face", [b"f 1 2 999999\n", b"f 1 2 4\n"])
def test_every_command_fails_cleanly_on_bad_obj(tmp_path, argv, face):
    p = tmp_path / "bad.obj"
    p.write_bytes(TRI + face)
    args = [argv[0], str(p)] + [a.format(out=tmp_path) for a in argv[1:]]
    r = subprocess.run([sys.executable, "-m", "spectral_relief.cli.main", *args], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spectral-relief: error: "), r.stderr
    assert "references vertex" in lines[0]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.obj"]
