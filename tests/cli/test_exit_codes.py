"""One exit-code rule (README, "Exit codes"; issue 17, cases 4 and 5).

0 done; 1 failed on the data; 2 bad usage or bad parameters (click's usage
errors and every ParameterError, output paths included); 130 interrupted.
Output paths are checked before the mesh is loaded.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import REPO, icosphere
from spectral_relief import Mesh, save
from spectral_relief.cli.main import EXIT_FAILED, EXIT_OK, EXIT_USAGE, main


@pytest.fixture
def sphere(tmp_path):
    V, F = icosphere(1)
    return str(save(Mesh(V, F), tmp_path / "s.ply"))


def _run(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def test_ok_is_0(sphere, capsys):
    assert _run(capsys, ["info", sphere])[0] == EXIT_OK == 0


def test_failed_on_the_data_is_1(tmp_path, capsys):
    bad = tmp_path / "bad.obj"
    bad.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    rc, err = _run(capsys, ["info", str(bad)])
    assert rc == EXIT_FAILED == 1 and len(err) == 1 and "NaN" in err[0]


@pytest.mark.parametrize("extra", [
    ["--width", "abc"],             # click: not a number
    ["--depth", "-1"],              # ParameterError from ReliefParams
    ["--k", "0"],
    ["--perspective-strength", "2"],
    ["--no-such-option"],
])
def test_bad_usage_and_bad_parameters_are_2(sphere, tmp_path, capsys, extra):
    rc, err = _run(capsys, ["relief", sphere, "-o", str(tmp_path / "r.ply"), *extra])
    assert rc == EXIT_USAGE == 2
    assert len(err) == 1 and err[0].startswith("spectral-relief: error: ")
    assert not (tmp_path / "r.ply").exists()


@pytest.mark.parametrize("argv", [
    ["info"], ["eigen", "-k", "0"], ["frobnicate"], ["clean", "{mesh}"],  # -o missing
])
def test_usage_errors_of_other_commands_are_2(sphere, capsys, argv):
    rc, err = _run(capsys, [a.format(mesh=sphere) for a in argv])
    assert rc == 2 and len(err) == 1 and "--help" in err[0]


@pytest.mark.parametrize("argv, words", [
    (["relief", "{bad}", "-o", "{tmp}/missing/r.ply"], "does not exist"),
    (["relief", "{bad}", "-o", "{tmp}/r.xyz"], "unknown output format"),
    (["relief", "{bad}", "-o", "{tmp}/r.ply", "--render", "{tmp}/missing/r.png"], "--render"),
    (["render", "{bad}", "-o", "{tmp}/missing/r.png"], "does not exist"),
    (["render", "{bad}", "-o", "{tmp}/r.jpg"], "unknown output format"),
    (["eigen", "{bad}", "-k", "2", "-o", "{tmp}/missing/b.npz"], "does not exist"),
    (["basrelief", "{bad}", "-o", "{tmp}/missing/b.png"], "does not exist"),
    (["clean", "{bad}", "-o", "{tmp}/missing/c.ply"], "does not exist"),
    (["smooth", "{bad}", "-o", "{tmp}/missing/c.ply", "--lowpass", "5"], "does not exist"),
    (["compress", "{bad}", "-k", "8", "-o", "{tmp}/missing/c.srz"], "does not exist"),
    (["compress", "{bad}", "-k", "8", "-o", "{tmp}/c.zip"], "unknown output format"),
])
def test_output_paths_checked_before_the_mesh_is_loaded(tmp_path, capsys, argv, words):
    # the input is broken: an error about it would mean the mesh was read first
    bad = tmp_path / "bad.obj"
    bad.write_bytes(b"v 0 0 0\nf 1 2 3\n")
    rc, err = _run(capsys, [a.format(bad=bad, tmp=tmp_path) for a in argv])
    assert rc == 2, err
    assert len(err) == 1 and words in err[0] and "bad.obj" not in err[0], err


def test_output_folder_not_writable_is_2(sphere, tmp_path, capsys):
    import os

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere")
        rc, err = _run(capsys, ["clean", sphere, "-o", str(ro / "c.ply")])
        assert rc == 2 and "not writable" in err[0]
    finally:
        ro.chmod(0o700)


def test_batch_job_with_unusable_output_folder_is_2(tmp_path, capsys):
    (tmp_path / "in").mkdir()
    (tmp_path / "afile").write_text("x")
    job = tmp_path / "job.toml"
    job.write_text('[input]\npaths = ["in/"]\n\n[output]\nfolder = "afile/out"\n\n'
                   '[[step]]\nrun = "info"\n')
    rc, err = _run(capsys, ["batch", str(job), "--check"])
    assert rc == 2 and "is not a folder" in err[0] and "job.toml:5" in err[0]


def test_console_script_exit_codes_match_the_rule(sphere, tmp_path):
    exe = [sys.executable, "-m", "spectral_relief.cli.main"]
    r = subprocess.run(exe + ["relief", sphere, "-o", str(tmp_path / "r.ply"), "--depth", "-1"],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
