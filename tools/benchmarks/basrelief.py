"""Benchmark of the bas-relief Poisson solve (issue 5): multigrid-CG vs direct solvers.

The systems are the real ones of the pipeline: the mask and right-hand side of
the Stanford bunny's bas relief at 1024 and 2048 pixels, plus the worst case of
a full 2048 x 2048 image less one background pixel (4.2 M unknowns; the
all-pixels image itself is solved by DCT).  Solvers: the package's
multigrid-preconditioned CG (``poisson_solve``), CHOLMOD through
``spectral_relief.operators.solve.factorize`` (factor + solve), and scipy's plain
``spsolve`` (SuperLU, default COLAMD ordering) on the bunny systems; at 2048
it runs in a child process (about 3 minutes and 5.7 GiB here), skipped when
``SPECTRAL_RELIEF_BENCH_SPSOLVE_MAX`` is set below 2048.
"""

from __future__ import annotations

import gc
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

BUNNY = ROOT.parent / "shared" / "meshes" / "stanford-bunny.obj"


machine_line = None  # set by tools/bench: one description of the machine for every table


def _system(res: int):
    """Mask and right-hand side of the bunny's bas relief at ``res`` pixels."""
    from spectral_relief.basrelief import pipeline as br
    from spectral_relief.meshio.io import load
    from spectral_relief.geometry.depthmap import depth_map

    m = load(BUNNY)
    dm = depth_map(m.V, m.F, resolution=res)
    mask = dm.mask
    h = np.where(mask, -dm.depth, 0.0)
    gx, gy, vx, vy = br.edge_gradients(h, mask, pixel_size=dm.pixel_size)
    cx, cy = vx & (np.abs(gx) > 5.0), vy & (np.abs(gy) > 5.0)
    gx, gy = np.where(cx, 0, gx), np.where(cy, 0, gy)
    gx, gy = br._compress_field(gx, gy, vx & ~cx, vy & ~cy, 4.0)
    return mask, br._divergence_rhs(gx, gy)


def _timed(fn):
    gc.collect()
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def _mg(mask, b):
    from spectral_relief.basrelief.poisson import poisson_solve

    (h, info), wall, cpu = _timed(lambda: poisson_solve(mask, b, method="multigrid", tol=1e-10))
    return h, wall, cpu, f"{info['iterations']} it, res {info['residual']:.1e}"


def _cholmod(mask, b):
    from threadpoolctl import threadpool_limits

    from spectral_relief.basrelief.poisson import poisson_matrix
    from spectral_relief.operators.solve import factorize

    A = poisson_matrix(mask).tocsc()

    def run():
        with threadpool_limits(1):
            return np.asarray(factorize(A, backend="cholmod").solve(b[mask])).reshape(-1)

    x, wall, cpu = _timed(run)
    res = np.linalg.norm(A @ x - b[mask]) / np.linalg.norm(b[mask])
    h = np.zeros(mask.shape)
    h[mask] = x
    return h, wall, cpu, f"res {res:.1e}"


def _spsolve(mask, b):
    from scipy.sparse.linalg import spsolve

    from spectral_relief.basrelief.poisson import poisson_matrix

    A = poisson_matrix(mask).tocsc()
    x, wall, cpu = _timed(lambda: spsolve(A, b[mask]))
    res = np.linalg.norm(A @ x - b[mask]) / np.linalg.norm(b[mask])
    h = np.zeros(mask.shape)
    h[mask] = x
    return h, wall, cpu, f"res {res:.1e}"


def _spsolve_child(n: int) -> dict:
    """Plain spsolve on the bunny system of size n in a fresh process (own peak memory)."""
    out = subprocess.run([sys.executable, __file__, "--spsolve", str(n)], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _spsolve_main(n: int) -> None:
    mask, b = _system(n)
    ref = _mg(mask, b)[0]
    h, wall, cpu, note = _spsolve(mask, b)
    err = np.abs(h - ref).max() / np.abs(ref).max()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(json.dumps(dict(unknowns=int(mask.sum()), wall=wall, cpu=cpu,
                          note=f"{note}, vs ours {err:.1e}, peak RSS of its process {rss:.1f} GiB")))


def run(scratch: Path, quick: bool) -> str:
    from spectral_relief.basrelief.poisson import poisson_solve

    sizes = [256] if quick else [1024, 2048]
    # Warm up imports and first-use costs, so they are not charged to a solver.
    wm, wb = _system(64) if BUNNY.is_file() else (np.ones((64, 64), bool), np.zeros((64, 64)))
    wm[0, 0] = False
    poisson_solve(wm, np.random.default_rng(0).standard_normal(wm.shape))

    rows = []
    spsolve_max = int(os.environ.get("SPECTRAL_RELIEF_BENCH_SPSOLVE_MAX", 2048))
    load0 = os.getloadavg()[0]
    cases = []
    if BUNNY.is_file():
        for n in sizes:
            cases.append((f"bunny mask {n}", *_system(n)))
    n = sizes[-1]
    full = np.ones((n, n), bool)
    full[0, 0] = False
    cases.append((f"full image {n} minus 1 px", full,
                  np.random.default_rng(1).standard_normal((n, n))))
    for name, mask, b in cases:
        unknowns = int(mask.sum())
        ref, wall, cpu, note = _mg(mask, b)
        rows.append((name, unknowns, "multigrid-CG (ours)", wall, cpu, note))
        h, wall, cpu, note = _cholmod(mask, b)
        err = np.abs(h - ref).max() / np.abs(ref).max()
        rows.append((name, unknowns, "CHOLMOD (solve.factorize)", wall, cpu,
                     f"{note}, vs ours {err:.1e}"))
        del h
        if name.startswith("bunny") and "2048" not in name:
            h, wall, cpu, note = _spsolve(mask, b)
            err = np.abs(h - ref).max() / np.abs(ref).max()
            rows.append((name, unknowns, "scipy spsolve (plain)", wall, cpu,
                         f"{note}, vs ours {err:.1e}"))
            del h
        del ref
        gc.collect()
    if not quick and BUNNY.is_file() and spsolve_max >= 2048:
        cases.clear()
        del mask, b, full
        gc.collect()
        d = _spsolve_child(2048)
        rows.append(("bunny mask 2048", d["unknowns"], "scipy spsolve (plain)", d["wall"],
                     d["cpu"], d["note"]))
    load1 = os.getloadavg()[0]

    lines = [
        "## Bas relief: Poisson solve (issue 5)",
        "",
        f"Machine: {machine_line()}.",
        f"Measured while other sessions shared the machine (1-minute load average "
        f"{load0:.1f} at the start, {load1:.1f} at the end, on 2 cores), so wall times "
        "are inflated; CPU time is this process's own.",
        "",
        "System: 5-point Laplacian on the mask pixels, background held at 0, right-hand "
        "side = divergence of the compressed gradients of the bunny's depth map "
        "(alpha 4, silhouette 5); the full-image case has a random right-hand side. "
        "Times include building the hierarchy or the factorisation; relative residual "
        "target 1e-10 for CG. Plain `spsolve` (SuperLU, COLAMD) on the bunny systems; "
        "at 2048 in a child process, so that its peak memory is its own.",
        "",
        "| system | unknowns | solver | wall s | CPU s | notes |",
        "|---|---:|---|---:|---:|---|",
    ]
    for name, unknowns, solver, wall, cpu, note in rows:
        lines.append(f"| {name} | {unknowns:,} | {solver} | {wall:.2f} | {cpu:.2f} | {note} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    if "--spsolve" in sys.argv:
        _spsolve_main(int(sys.argv[sys.argv.index("--spsolve") + 1]))
    else:
        print(run(Path("scratch"), "--quick" in sys.argv))
