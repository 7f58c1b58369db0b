"""File fuzzer over the mesh readers (issue 17): no crash on any input.

Mutants of valid OBJ, PLY (ascii, binary), STL (ascii, binary) and OFF files
go through ``info`` and ``relief`` in driver subprocesses
(``fuzz`` in ``tools/fuzzer.py``); a crash (signal, exit status >= 128) or
a hang is a failure, and so is a traceback, an output written on failure, an
exit 0 on a mesh that does not validate, or an exit 0 on a mutant that must be
rejected.  Replay: ``python3 tools/fuzz --count N --seed S --keep DIR``, then run the named file.
"""

from __future__ import annotations

import sys
import numpy as np
import pytest

from conftest import REPO

sys.path.insert(0, str(REPO / "tools"))
from fuzzer import FORMATS, OPERATORS, fuzz, mutants, seed_files  # noqa: E402
from spectral_relief.meshio.io import load

SEED = 17


def test_mutants_are_reproducible_and_cover_every_format_and_operator():
    a, b = mutants(400, seed=SEED), mutants(400, seed=SEED)
    assert [m.data for m in a] == [m.data for m in b]
    assert a[7].data == mutants(8, seed=SEED)[7].data  # mutant i depends on (seed, i) only
    names = " ".join(m.name for m in a)
    for fmt in FORMATS:
        assert f"-{fmt}-" in names
    for op in OPERATORS:
        assert op in names
    assert 0.1 < np.mean([m.must_fail for m in a]) < 0.6


def test_seed_files_are_valid_meshes(tmp_path):
    for fmt, (ext, data) in seed_files().items():
        p = tmp_path / f"{fmt}.{ext}"
        p.write_bytes(data)
        m = load(p)
        assert (m.n_vertices, m.n_faces) == (6, 8), fmt


def _report(result) -> str:
    return (f"seed {result.seed}, {result.count} mutants: crashes {result.crashes[:5]}, "
            f"problems {result.problems[:5]}, accepted though invalid "
            f"{result.accepted_must_fail[:5]}")


def test_fuzz_few_hundred_no_crash():
    r = fuzz(240, seed=SEED)
    assert r.ok, _report(r)
    assert sum(r.exit_codes["info"].values()) == 240
    assert r.exit_codes["info"].get("1", 0) > 100  # most mutants are rejected, cleanly


@pytest.mark.slow
def test_fuzz_five_thousand_no_crash():
    r = fuzz(5000, seed=SEED)
    assert r.ok, _report(r)
    assert sum(r.exit_codes["info"].values()) == 5000


# mutants that crashed (segfault) or hung pymeshlab before their pre-checks: (seed, index)
KNOWN_CRASHERS = [(2, 149), (2, 163), (2, 198), (17, 676), (17, 3519), (17, 4298), (1, 41)]


def test_known_crashers_are_rejected_cleanly(tmp_path):
    from fuzzer import _run_driver

    files = []
    for seed, i in KNOWN_CRASHERS:
        m = mutants(i + 1, seed=seed)[i]
        name = f"s{seed}-{m.name}.{m.ext}"
        (tmp_path / name).write_bytes(m.data)
        files.append(name)
    status, results, _, err = _run_driver(tmp_path, files, ["info"], timeout=60)
    assert status == 0, err[-2000:]
    assert sorted(results) == sorted(files)
    assert all(r["rc"]["info"] == 1 for r in results.values()), results
