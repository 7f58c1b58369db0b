"""Benchmark of the operators and the constrained solver (issue 3).

Run with ``tools/bench operators`` (``--quick``: the bunny only).  Times, on the
Stanford bunny and on Loop-subdivided copies of ~0.5M and ~2M vertices (made by
``_meshes.subdivided`` in the scratch folder):

* building the uniform Laplacian, the cotangent Laplacian, the Voronoi mass
  matrix, and cotangent L + mass together (``laplacian(V, F)``), next to
  libigl's ``cotmatrix`` and ``massmatrix`` timed in the same run as the peer;
* factor + solve of the hard-constrained reconstruction (64 random constrained
  vertices, 3 right-hand sides x, y, z) per backend, CHOLMOD also with its BLAS
  limited to one thread.

Each build is warmed up once (fresh memory is slow to touch on this machine,
DESIGN.md 11) and timed as the best of a few repeats; factorisations run once.
The machine's load average is printed with the table: other sessions may share
the two cores, which inflates wall-clock times.
"""

from __future__ import annotations

import datetime as _dt
import gc
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

import _meshes

# Issue 3's targets on this machine, seconds.
TARGET_BUILD_2M = 2.5
TARGET_FACTOR_05M = {"cholmod": 4.0, "superlu": 30.0}
# SuperLU at ~2M vertices needs several GB and minutes; run it only when asked.
SUPERLU_MAX_VERTICES = int(os.environ.get("SPECTRAL_RELIEF_BENCH_SUPERLU_MAX", 1_000_000))


machine_line = None  # set by tools/bench: one description of the machine for every table


def _best(fn, repeats: int):
    """(best wall seconds, best CPU seconds, last result) over ``repeats`` calls after one warm-up."""
    out = fn()
    walls, cpus = [], []
    for _ in range(repeats):
        del out
        gc.collect()
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus), out


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.3f}" if x < 10 else f"{x:.1f}"


def _verdict(wall: float, cpu: float, limit: float) -> str:
    if wall < limit:
        return "met"
    if cpu < limit:
        return "met in CPU time, not in wall time (the machine was shared)"
    return "NOT met"


def run(scratch: Path, quick: bool) -> str:
    from spectral_relief.operators.laplacian import (cotangent_laplacian, laplacian, mass_matrix,
                                                     uniform_laplacian)
    from spectral_relief.operators.solve import ConstrainedSolver, available_backends

    try:
        import igl
    except ImportError:
        igl = None

    sizes = [("bunny", 0)] if quick else [("bunny", 0), ("~0.5M", 500_000), ("~2M", 2_000_000)]
    load0 = os.getloadavg()
    build_rows, solve_rows, checks = [], [], []
    for label, target in sizes:
        path = _meshes.subdivided("stanford-bunny.obj", target, scratch)
        V, F = _meshes.load_arrays(path)
        n, m = V.shape[0], F.shape[0]
        name = f"{path.name} ({n:,} vertices, {m:,} faces)"
        reps = 3 if n < 1_000_000 else 2

        def row(op, fn, peer=False):
            wall, cpu, out = _best(fn, reps)
            build_rows.append((name, op, wall, cpu, "libigl" if peer else "ours"))
            return wall, out

        row("uniform L", lambda: uniform_laplacian(V, F))
        row("cotangent L", lambda: cotangent_laplacian(V, F))
        row("Voronoi mass", lambda: mass_matrix(V, F))
        wall_lm, (L, M) = row("cotangent L + Voronoi mass", lambda: laplacian(V, F))
        if igl is not None:
            w1, _ = row("igl.cotmatrix", lambda: igl.cotmatrix(V, F), peer=True)
            w2, _ = row("igl.massmatrix (Voronoi)", lambda: igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI),
                        peer=True)
            build_rows.append((name, "igl cotmatrix + massmatrix (sum)", w1 + w2, None, "libigl"))
        if target >= 2_000_000:
            cpu_lm = [r[3] for r in build_rows if r[0] == name and r[1] == "cotangent L + Voronoi mass"][0]
            checks.append(f"cotangent L + mass at {n:,} vertices: wall {wall_lm:.2f} s, CPU {cpu_lm:.2f} s "
                          f"(target < {TARGET_BUILD_2M} s: {_verdict(wall_lm, cpu_lm, TARGET_BUILD_2M)})")

        rng = np.random.default_rng(0)
        C = rng.choice(n, 64, replace=False)
        delta = L @ V
        configs = [(b, None) for b in available_backends()]
        if "cholmod" in available_backends():
            configs.insert(1, ("cholmod", 1))
        for backend, threads in configs:
            if backend == "superlu" and n > SUPERLU_MAX_VERTICES:
                solve_rows.append((name, backend, "default", None, None, None, None, None,
                                   f"skipped (n > {SUPERLU_MAX_VERTICES:,}; set "
                                   "SPECTRAL_RELIEF_BENCH_SUPERLU_MAX to run it)"))
                continue
            gc.collect()
            c0, t0 = time.process_time(), time.perf_counter()
            s = ConstrainedSolver(L, C, backend=backend, threads=threads)
            t1 = time.perf_counter()
            X = s.solve(delta, V[C])
            t2, c2 = time.perf_counter(), time.process_time()
            err = float(np.linalg.norm(X - V) / np.linalg.norm(V))
            solve_rows.append((name, backend, "1" if threads else "default", t1 - t0, t2 - t1, t2 - t0,
                               c2 - c0, err, s.factor.method))
            if 400_000 < n < 1_000_000:
                lim = TARGET_FACTOR_05M[backend]
                checks.append(f"factor + solve at {n:,} vertices, {backend} (BLAS threads "
                              f"{threads or 'default'}): wall {t2 - t0:.2f} s, CPU {c2 - c0:.2f} s "
                              f"(target < {lim:.0f} s: {_verdict(t2 - t0, c2 - c0, lim)})")
            del s, X
        del L, M, V, F, delta
        gc.collect()
    load1 = os.getloadavg()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20

    out = ["## Operators and constrained solve", "",
           f"Machine: {machine_line()}.",
           f"Load average (1 min) at start {load0[0]:.1f}, at end {load1[0]:.1f}: other sessions shared "
           "the machine while this ran, so wall-clock times are upper bounds; CPU seconds (this process, all its threads) are given too; with one BLAS thread they are close to what an unshared machine would take.",
           f"Peak memory of the run: {peak:.1f} GiB. Meshes: Loop subdivisions of the Stanford bunny "
           "(unreferenced vertices removed) made by `tools/benchmarks/_meshes.py`.", "",
           "### Building the operators", "",
           "Best of 3 (2 at ~2M) after a warm-up. libigl's `cotmatrix` is our L's negative.", "",
           "| mesh | operator | by | wall s | CPU s |", "|---|---|---|---:|---:|"]
    for name, op, wall, cpu, who in build_rows:
        out.append(f"| {name} | {op} | {who} | {_fmt(wall)} | {_fmt(cpu)} |")
    out += ["", "### Factor + solve, 64 hard constraints, 3 right-hand sides", "",
            "Cotangent L; `factor` is `ConstrainedSolver(...)` (component check, block split, "
            "factorisation), `solve` is one `solve(delta, targets)` for x, y, z; `error` is "
            "`|X - V| / |V|` with the constraints at their original positions. One run each.", "",
            "| mesh | backend | BLAS threads | factor s | solve s | total s | total CPU s | error | method |",
            "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for name, backend, thr, tf, ts, tt, ct, err, method in solve_rows:
        e = "-" if err is None else f"{err:.1e}"
        out.append(f"| {name} | {backend} | {thr} | {_fmt(tf)} | {_fmt(ts)} | {_fmt(tt)} | {_fmt(ct)} | {e} "
                   f"| {method} |")
    if checks:
        out += ["", "### Targets (issue 3)", ""] + [f"- {c}" for c in checks]
    return "\n".join(out) + "\n"
