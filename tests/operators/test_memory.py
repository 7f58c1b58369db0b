"""Memory guard (issue 17): estimate before allocating, fail with a clear message."""

from __future__ import annotations


import numpy as np
import pytest

from conftest import grid, icosphere
from spectral_relief import Mesh, save
from spectral_relief.cli.main import main
from spectral_relief.errors import MemoryLimitError
from spectral_relief.operators.memory import (LIMIT_ENV, available_memory, estimate_compress,
                                              estimate_eigen, estimate_relief, require)


def test_estimates_grow_with_the_problem():
    assert estimate_eigen(10_000, k=50) < estimate_eigen(100_000, k=50) < estimate_eigen(100_000, k=200)
    assert estimate_eigen(1000, k=10) == 4 * 8 * 1000 ** 2  # dense
    assert estimate_relief(10_000) < estimate_relief(100_000)
    assert estimate_relief(100_000, solver="spectral", basis_size=100) < \
        estimate_relief(100_000, solver="spectral", basis_size=300)
    from spectral_relief.operators.memory import _OWN_BASIS_MAX_N
    from spectral_relief.relief.spectral_solver import EXACT_BASIS_MAX_N

    assert _OWN_BASIS_MAX_N == EXACT_BASIS_MAX_N  # the spectral basis rule, in both layers
    assert estimate_relief(100_000, solver="spectral", own_basis=True) > \
        estimate_relief(100_000, solver="spectral")
    # above every calibration peak (memory.estimate_relief's table), by at most 20 %
    for n, solver, measured in ((35_947, "exact", 246e6), (556_051, "exact", 1815e6),
                                (35_947, "spectral", 591e6), (556_051, "spectral", 1046e6)):
        assert measured <= estimate_relief(n, solver=solver) <= 1.2 * measured
    # the bunny's partition: one patch of 35,912 vertices -> far beyond 24 GiB
    bunny = np.r_[35912, np.ones(35, int)]
    assert estimate_compress(bunny, k=100) > 24 * 2**30
    assert estimate_compress(np.full(36, 1000), k=100) < 2**30


def test_require_uses_the_process_limit(monkeypatch):
    monkeypatch.setenv(LIMIT_ENV, str(2**40))
    avail, source = available_memory()
    assert avail > 0 and "machine" in source
    monkeypatch.setenv(LIMIT_ENV, "1")  # below what this process holds already
    assert available_memory() == (0, "left under the worker memory limit")
    with pytest.raises(MemoryLimitError, match=r"x: needs about 1\.0 GiB .* worker memory limit; y"):
        require(2**30, what="x", hint="y")


def test_compress_too_large_fails_before_allocating(tmp_path, capsys, monkeypatch):
    V, F = grid(64, 64)  # one patch of 4096 vertices (the largest --patch-size): about 0.8 GiB
    p = save(Mesh(V, F), tmp_path / "g.ply")
    monkeypatch.setenv(LIMIT_ENV, str(2**28))
    out = tmp_path / "g.srz"
    rc = main(["compress", str(p), "-k", "20", "--patch-size", "4096", "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert "needs about" in err[0] and "largest patch has 4096 vertices" in err[0]
    assert not out.exists()


def _batch_with_one_too_large_mesh(tmp_path, big, step: str, memory: str):
    """Run a one-worker batch on a too large mesh and a small one; return the
    summary and the two records."""
    from spectral_relief.batch import load_job, read_manifest, run_batch

    (tmp_path / "in").mkdir()
    save(Mesh(*big), tmp_path / "in" / "big.ply")
    save(Mesh(*icosphere(2)), tmp_path / "in" / "small.ply")
    (tmp_path / "job.toml").write_text(
        '[input]\npaths = ["in/"]\n\n[output]\nfolder = "out/"\n\n'
        f'[[step]]\n{step}\n\n[cluster]\nworkers = 1\nmemory = "{memory}"\n')
    summary = run_batch(load_job(tmp_path / "job.toml"), progress=False)
    records = read_manifest(tmp_path / "out" / "manifest.jsonl")
    big_rec = next(r for k, r in records.items() if "big" in k)
    small_rec = next(r for k, r in records.items() if "small" in k)
    return summary, big_rec, small_rec


@pytest.mark.parametrize("big, step, memory, message", [
    # 4,096 vertices in one patch: about 0.75 GiB
    (grid(64, 64), 'run = "compress"\nk = 20\npatch_size = 4096', "0.6GiB", "needs about"),
    # 360,000 vertices: exact about 1.3 GiB (over the limit), spectral about
    # 0.94 GiB, more than the limit leaves beside the worker's own resident size
    (grid(600, 600), 'run = "relief"\nmethod = "seed"\nk = 8', "1GiB",
     "relief of 360000 vertices (solver spectral): needs about"),
], ids=["compress", "relief"])
def test_batch_records_a_too_large_mesh_as_failed_and_goes_on(tmp_path, big, step, memory,
                                                              message):
    summary, big, small = _batch_with_one_too_large_mesh(tmp_path, big, step, memory)
    assert big["status"] == "failed" and big["error_type"] == "MemoryLimitError", big["error"]
    assert message in big["error"]
    assert "worker memory limit" in big["error"] and "\n" not in big["error"]
    assert small["status"] == "ok", small.get("error")
    assert summary.failed == 1


def _limit_above_rss(extra: int) -> str:
    import psutil

    return str(int(psutil.Process().memory_info().rss) + extra)


def test_relief_too_large_fails_before_allocating(tmp_path, capsys, monkeypatch):
    V, F = grid(64, 64)  # 4,096 vertices: the exact solver's estimate is about 142 MiB
    p = save(Mesh(V, F), tmp_path / "g.ply")
    out = tmp_path / "g.stl"
    monkeypatch.setenv(LIMIT_ENV, _limit_above_rss(32 * 2**20))
    rc = main(["relief", str(p), "-o", str(out), "--method", "seed", "--solver", "exact"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1, err
    assert "relief of 4096 vertices (solver exact): needs about 142 MiB" in err[0]
    assert "worker memory limit; decimate the mesh" in err[0]
    assert not out.exists()


def test_relief_auto_falls_back_to_spectral_then_fails(monkeypatch):
    from spectral_relief.cli.relief import memory_guard
    from spectral_relief.relief import ReliefParams
    from spectral_relief.relief.solver_choice import relief_solver_for

    n = 100_000  # exact about 0.45 GiB, spectral about 0.77 GiB
    monkeypatch.setenv(LIMIT_ENV, _limit_above_rss(2**29))
    seed = ReliefParams(method="seed")
    assert relief_solver_for(n, seed)[0] == "spectral"  # exact over 70 % of 0.5 GiB
    with pytest.raises(MemoryLimitError, match=r"\(solver spectral\): needs about 0\.\d GiB"):
        memory_guard("m", n, seed)
    monkeypatch.setenv(LIMIT_ENV, _limit_above_rss(2**30))
    assert relief_solver_for(n, seed)[0] == "exact"
    memory_guard("m", n, seed)  # fits: no error


def test_relief_envelope_is_guarded_by_its_hidden_rebuild(monkeypatch):
    from spectral_relief.cli.relief import memory_guard
    from spectral_relief.relief import ReliefParams

    n = 100_000  # a direct factor: about 0.45 GiB
    monkeypatch.setenv(LIMIT_ENV, _limit_above_rss(2**28))
    with pytest.raises(MemoryLimitError, match=r"\(method envelope\)"):
        memory_guard("m", n, ReliefParams())
    monkeypatch.setenv(LIMIT_ENV, _limit_above_rss(2**30))
    memory_guard("m", n, ReliefParams())




def test_the_envelope_estimate_admits_what_ran_and_stays_above_it():
    # Peak RSS measured: 3.4 GiB at 2,223,321 vertices, 13.8 GiB at 8,891,509 (the
    # default relief of two subdivided bunnies, docs/benchmarks); the guard must
    # admit both on this project's 24 GiB machine and not promise less than ran.
    for n, peak in ((2_223_321, 3.4 * 2**30), (8_891_509, 14_457_592 * 1024)):
        est = estimate_relief(n, solver="envelope")
        assert peak < est < 21 * 2**30
