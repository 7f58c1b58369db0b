"""Batch throughput: meshes per minute with 1 and 2 Dask workers on one mesh set.

The set: the meshes of ``../shared/meshes`` (all of them when present) plus
generated icospheres up to 24 inputs (``--quick``: 6 small generated meshes).
The pipeline is ``clean`` then ``info`` (PLY outputs).  Each configuration
runs the same job from scratch (``resume=False``) on a LocalCluster started
beforehand, so the rate excludes the cluster start, which is timed on its own.
A serial run of the same work in one process, without Dask, is the baseline.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _meshes import SHARED_MESHES  # noqa: E402

N_SET = 24


def _make_set(folder: Path, quick: bool) -> list[str]:
    import numpy as np
    from conftest import icosphere

    from spectral_relief import Mesh, save

    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    names = []
    shared = [] if quick else sorted(p for p in SHARED_MESHES.glob("*")
                                     if p.suffix.lower() in {".obj", ".ply", ".stl", ".off"})
    for p in shared:
        shutil.copy(p, folder / p.name)
        names.append(p.name)
    n_gen = (6 if quick else N_SET) - len(names)
    for i in range(max(0, n_gen)):
        V, F = icosphere(2 + i % 3 if quick else 4 + i % 2, radius=1.0 + i)
        save(Mesh(V + np.array([i, 0.0, 0.0]), F), folder / f"sphere{i:02d}.ply")
        names.append(f"sphere{i:02d}.ply (icosphere, {len(F)} faces)")
    return names


def machine_line() -> str:
    """The runner's machine description (tools/bench is a script, loaded by path)."""
    import importlib.machinery
    import importlib.util

    loader = importlib.machinery.SourceFileLoader("_bench_runner", str(ROOT / "tools" / "bench"))
    spec = importlib.util.spec_from_loader("_bench_runner", loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod.machine_line()


def run(scratch: Path, quick: bool) -> str:
    from distributed import Client

    from spectral_relief.batch import load_job, read_manifest, run_batch
    from spectral_relief.batch.inputs import discover, output_names
    from spectral_relief.batch.cluster import local_cluster
    from spectral_relief.batch.runner import _task
    from spectral_relief.batch.worker import process_input

    load_before = os.getloadavg()[0]
    base = scratch / "batch-bench"
    names = _make_set(base / "in", quick)
    job_path = base / "job.toml"
    job_path.write_text('[input]\npaths = ["in/"]\n[output]\nfolder = "out"\nformat = "ply"\n'
                        '[[step]]\nrun = "clean"\n[[step]]\nrun = "info"\n')
    job = load_job(job_path)
    inputs = discover(job)
    n = len(inputs)
    faces = 0
    rows = []

    # serial baseline: the same worker function in this process, no Dask
    shutil.rmtree(job.output_folder, ignore_errors=True)
    job.output_folder.mkdir(parents=True)
    t0 = time.perf_counter()
    busy = 0.0
    for inp in inputs:
        rec = process_input(_task(job, inp, output_names(job, inp)))
        assert rec["status"] == "ok", rec
        faces += rec["steps"][0]["metrics"]["faces"]
        busy += rec["timings"]["total"]
    serial = time.perf_counter() - t0
    rows.append(("serial, in-process (no Dask)", "-", serial, busy, n / serial * 60))

    for workers in (1, 2):
        t0 = time.perf_counter()
        cluster = local_cluster(workers, memory=4 * 2**30)
        client = Client(cluster)
        client.wait_for_workers(workers)
        start = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            summary = run_batch(job, scheduler=cluster.scheduler_address, resume=False,
                                progress=False, report=True)
            wall = time.perf_counter() - t0
        finally:
            client.close()
            cluster.close()
        assert summary.ok == n, summary
        busy = sum(r["timings"]["total"] for r in read_manifest(summary.manifest).values())
        rows.append((f"LocalCluster, {workers} worker{'s' if workers > 1 else ''}",
                     f"{start:.1f}", wall, busy, n / wall * 60))

    lines = [
        "## Batch throughput",
        "",
        f"Measured by `tools/bench batch` on {machine_line()}, while other sessions "
        f"shared the machine (load average {load_before:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end, on 2 cores: timings are noisy and the "
        "2-worker row cannot show a clean speed-up).",
        "",
        f"Set: {n} meshes, {faces:,} faces after cleaning in all: "
        + ", ".join(names) + ". Pipeline: `clean` then `info`, PLY outputs; each run "
        "from scratch (no resume). Rates exclude the cluster start, which is in its own column; "
        "each worker's first input also pays for importing pymeshlab. *Task time* is the sum "
        "over inputs of the time spent inside the worker function (steps, hashing, renames); "
        "wall minus task time / workers is the scheduling and transfer overhead.",
        "",
        "| configuration | cluster start (s) | wall (s) | task time (s) | meshes / minute |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, start, wall, busy, rate in rows:
        lines.append(f"| {label} | {start} | {wall:.1f} | {busy:.1f} | {rate:.0f} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(run(Path(os.environ.get("SPECTRAL_RELIEF_SCRATCH", ROOT / "scratch")), "--quick" in sys.argv))
