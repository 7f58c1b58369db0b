"""Benchmark of the high-relief pipeline end to end (issue 4).

Run with ``tools/bench relief`` (``--quick``: the horse only).  Times every
stage of :func:`spectral_relief.relief.high_relief` (k = 64, depth budget 10 %
of the depth extent, printable solid at 512 grid points) on the horse (48k
vertices) and on Loop-subdivided bunnies of ~0.57M and ~2.3M vertices made by
``_meshes.subdivided`` in the scratch folder.  As the peer, the horse's
reconstruction system (the same matrix and right-hand sides) is also solved by
scipy's plain ``spsolve`` with its default options in the same run.
"""

from __future__ import annotations

import os
import time

import numpy as np

import _meshes

machine_line = None  # set by tools/bench when it loads this module

SIZES = [("horse.ply", 0), ("stanford-bunny.obj", 500_000), ("stanford-bunny.obj", 2_000_000)]


def _peer_spsolve(V, F, res):
    """Plain scipy spsolve on the relief's hard-constrained system."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    from spectral_relief.laplacian import uniform_laplacian

    L = uniform_laplacian(V, F).tocsr()
    n = L.shape[0]
    C = np.unique(res.constrained)
    free = np.setdiff1d(np.arange(n), C)
    A = L[free][:, free].tocsc()
    B = -(L[free][:, C] @ V[C]) + (L @ V)[free]
    t0 = time.perf_counter()
    spsolve(A, B)
    return time.perf_counter() - t0


def run(scratch, quick: bool) -> str:
    import spectral_relief as sr
    from spectral_relief.cleanup import repair
    from spectral_relief.relief import ReliefParams, high_relief, relief_frame

    rows = []
    peer = None
    sizes = SIZES[:1] if quick else SIZES
    for name, target in sizes:
        path = _meshes.shared(name) if target == 0 else _meshes.subdivided(name, target, scratch)
        mesh = sr.load(path)
        if target == 0:
            mesh, _ = repair(mesh)
        V, F = mesh
        z = (V @ relief_frame("front").T)[:, 2]
        depth = 0.1 * float(np.ptp(z))
        params = ReliefParams(k=64, depth=depth, base=0.5 * depth, solid_resolution=512)
        t0 = time.perf_counter()
        res = high_relief(V, F, params=params)
        total = time.perf_counter() - t0
        rows.append((path.name, V.shape[0], total, res.metrics))
        if target == 0:
            peer = (path.name, V.shape[0], _peer_spsolve(V, F, res), res.metrics["timings"]["reconstruction"])
        del mesh, V, F, res

    stages = ["frame_perspective", "visibility", "attenuation", "reconstruction", "depth_budget",
              "clip", "solid", "metrics"]
    out = ["## High relief end to end (`tools/bench relief`)", "",
           f"Machine: {machine_line()}. Load average at the end: "
           f"{os.getloadavg()[0]:.1f} (other sessions may share the two cores).", "",
           "k = 64, depth budget 10 % of the depth extent, hard constraints, uniform Laplacian, "
           "forced perspective, printable solid (512 grid points). Seconds per stage.", "",
           "| mesh | vertices | " + " | ".join(stages) + " | total | peak MiB | backend |",
           "|---|---:|" + "---:|" * len(stages) + "---:|---:|---|"]
    for name, n, total, m in rows:
        t = m["timings"]
        out.append(f"| {name} | {n:,} | " + " | ".join(f"{t.get(s, 0.0):.2f}" for s in stages)
                   + f" | {total:.1f} | {m['peak_memory_mib']:.0f} | {m['backend']} |")
    if peer:
        out += ["", f"Peer on {peer[0]} ({peer[1]:,} vertices): the reconstruction system solved "
                f"by scipy's plain `spsolve` (default COLAMD SuperLU) took {peer[2]:.2f} s; the "
                f"pipeline's prefactored solve (factor + 3 right-hand sides) took {peer[3]:.2f} s."]
    return "\n".join(out) + "\n"
