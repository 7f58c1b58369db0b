import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from spectral_relief import Mesh, __version__, save
from spectral_relief.cli.main import main
from conftest import REPO, icosphere
from conftest import BAD


@pytest.fixture
def sphere_file(tmp_path):
    V, F = icosphere(2)
    return save(Mesh(V, F), tmp_path / "s.ply")


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "info" in out and "clean" in out
    for cmd in ("info", "clean"):
        assert main([cmd, "--help"]) == 0
        assert "Usage" in capsys.readouterr().out


def test_info_json(sphere_file, capsys):
    assert main(["info", str(sphere_file), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["vertices"] == 162 and data["faces"] == 320 and data["genus"] == 0


def test_clean_writes_output(sphere_file, tmp_path, capsys):
    out = tmp_path / "out.obj"
    assert main(["clean", str(sphere_file), "-o", str(out), "--decimate", "100", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert out.is_file() and data["faces"] <= 100


@pytest.mark.parametrize("fname", sorted(BAD))
def test_bad_input_one_line_exit_1(tmp_path, capsys, fname):
    data, msg = BAD[fname]
    p = tmp_path / fname
    p.write_bytes(data)
    out = tmp_path / "o.ply"
    assert main(["clean", str(p), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and "Traceback" not in err[0]
    assert err[0].startswith("spectral-relief: error: ")
    assert not out.exists()


def test_usage_errors_exit_2(sphere_file, capsys):
    assert main(["clean", str(sphere_file)]) == 2  # missing -o
    assert main(["clean", str(sphere_file), "-o", "x.ply", "--ratio", "3"]) == 2
    assert main(["frobnicate"]) == 2


def test_conflicting_options_exit_2(sphere_file, tmp_path, capsys):
    # bad parameters exit 2 like bad usage (README, "Exit codes")
    rc = main(["clean", str(sphere_file), "-o", str(tmp_path / "x.ply"), "--decimate", "10", "--ratio", "0.5"])
    assert rc == 2 and "not both" in capsys.readouterr().err


def test_console_script_no_traceback_unless_debug(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_bytes(BAD["nan.obj"][0])
    exe = [sys.executable, "-m", "spectral_relief.cli.main"]
    r = subprocess.run(exe + ["info", str(p)], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 1 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(exe + ["--debug", "info", str(p)], capture_output=True, text=True, cwd=REPO)
    assert r.returncode != 0 and "Traceback" in r.stderr


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=600), ext=st.sampled_from(["obj", "ply", "stl", "off"]),
       prefix=st.sampled_from([b"", b"v 0 0 0\nv 1 0 0\n", b"OFF\n3 1 0\n", b"solid x\n",
                               b"ply\nformat ascii 1.0\nelement vertex 3\n"]))
def test_random_bytes_never_traceback_never_partial_output(tmp_path_factory, data, ext, prefix):
    d = tmp_path_factory.mktemp("fuzz")
    p = d / f"in.{ext}"
    p.write_bytes(prefix + data)
    out = d / "out" / "o.ply"
    out.parent.mkdir()
    import contextlib, io as _io
    err = _io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(_io.StringIO()):
        rc = main(["clean", str(p), "-o", str(out)])
    text = err.getvalue()
    assert "Traceback" not in text and "internal error" not in text
    if rc == 0:
        assert out.is_file()
    else:
        assert rc == 1 and text.startswith("spectral-relief: ")
        assert os.listdir(out.parent) == []


def test_import_is_light():
    code = ("import sys, spectral_relief, spectral_relief.operators.laplacian, spectral_relief.operators.solve, "
            "spectral_relief.relief, spectral_relief.cli.main; "
            "heavy = [m for m in ('pymeshlab', 'open3d', 'sklearn', 'dask') if m in sys.modules]; "
            "print(heavy); sys.exit(1 if heavy else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stdout + r.stderr
