"""Batch worker processes end cleanly: no glibc heap message, exit status 0.

Regression test of issue 17's heap corruption (docs/architecture.md, "Native
libraries in threads"): pymeshlab imported in a Dask task thread made every
worker abort at exit with ``malloc_consolidate(): unaligned fastbin chunk
detected``.  The batch runs in a subprocess whose driver records the exit
status of every worker process its nannies started.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import grid, icosphere
from spectral_relief import Mesh, save

REPO = Path(__file__).resolve().parents[2]

# glibc's and the kernel's words for a broken heap or a crash
GLIBC_WORDS = ("malloc", "free():", "corrupted", "double free", "fastbin", "Aborted",
               "Segmentation fault", "core dumped", "stack smashing")

DRIVER = textwrap.dedent("""\
    import json, sys
    import distributed.nanny as nanny
    codes = []
    _orig = nanny.WorkerProcess.mark_stopped
    def mark_stopped(self):
        if self.process is not None and self.status != nanny.Status.stopped:
            codes.append(self.process.exitcode)
        return _orig(self)
    nanny.WorkerProcess.mark_stopped = mark_stopped
    if __name__ == "__main__":
        from spectral_relief.cli.main import main
        rc = main(["batch", sys.argv[1], "--restart", "--no-progress"])
        with open(sys.argv[2], "w") as fh:
            json.dump({"rc": rc, "codes": codes}, fh)
        sys.exit(rc)
    """)

JOB = textwrap.dedent("""\
    [input]
    paths = ["in/"]

    [output]
    folder = "out/"
    format = "ply"

    [[step]]
    run = "clean"

    [[step]]
    run = "relief"
    k = 8
    depth = 0.1

    [cluster]
    workers = 2
    {extra}
    """)


def _inputs(folder: Path, n: int) -> None:
    folder.mkdir(parents=True)
    for i in range(n):
        if i % 2:
            V, F = icosphere(2, radius=1.0 + 0.1 * i)
        else:
            V, F = grid(8 + i, 8)
            V = V.copy()
            V[:, 2] = 0.1 * np.sin(3 * V[:, 0])
        save(Mesh(V, F), folder / f"m{i:02d}.{'ply' if i % 3 else 'obj'}")


def _run_batch(tmp_path: Path, n: int, extra: str = "") -> tuple[dict, str]:
    _inputs(tmp_path / "in", n)
    (tmp_path / "job.toml").write_text(JOB.format(extra=extra))
    (tmp_path / "driver.py").write_text(DRIVER)
    proc = subprocess.run([sys.executable, "driver.py", "job.toml", "codes.json"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600,
                          env={**__import__("os").environ, "PYTHONPATH": str(REPO)})
    result = json.loads((tmp_path / "codes.json").read_text())
    return result, proc.stderr


def _assert_clean(result: dict, stderr: str, n: int, tmp_path: Path) -> None:
    bad = [ln for ln in stderr.splitlines() if any(w in ln for w in GLIBC_WORDS)]
    assert not bad, f"native error messages from the workers: {bad}"
    assert result["rc"] == 0, stderr[-2000:]
    assert len(result["codes"]) >= 2, result
    assert all(c == 0 for c in result["codes"]), f"worker exit statuses {result['codes']}"
    records = [json.loads(ln) for ln in (tmp_path / "out" / "manifest.jsonl").read_text().splitlines()]
    assert len(records) == n and all(r["status"] == "ok" for r in records)


def test_two_workers_exit_cleanly(tmp_path):
    result, stderr = _run_batch(tmp_path, 4)
    _assert_clean(result, stderr, 4, tmp_path)


@pytest.mark.slow
def test_twenty_inputs_two_workers_recycled_exit_cleanly(tmp_path):
    # recycling after 3 inputs: workers are replaced during the batch too
    result, stderr = _run_batch(tmp_path, 20, extra="tasks_per_worker = 3")
    _assert_clean(result, stderr, 20, tmp_path)
    assert len(result["codes"]) >= 6  # the recycled processes were counted
