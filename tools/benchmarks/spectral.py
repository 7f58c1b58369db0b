"""Benchmark of the spectral applications: smoothing (compression: tools/bench compression).

(The eigenbasis timings are ``tools/bench eigen``, tools/benchmarks/eigen.py.)

1. Heat-kernel and low-pass smoothing vs pymeshlab's Taubin smoothing and
   plain uniform Laplacian smoothing on a noisy horse: time, volume change,
   Hausdorff distance to the input, RMS distance to the clean mesh.
2. Karni-Gotsman rate-distortion table on the horse.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _meshes  # noqa: E402


machine_line = None  # set by tools/bench: one description of the machine for every table


def _volume(V, F):
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)


def _hausdorff(V1, F1, V2, F2) -> float:
    """Symmetric Hausdorff distance (pymeshlab, vertex + face samples)."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V1, F1))
    ms.add_mesh(pymeshlab.Mesh(V2, F2))
    d = []
    for a, b in ((0, 1), (1, 0)):
        r = ms.apply_filter("get_hausdorff_distance", sampledmesh=a, targetmesh=b, sampleface=True,
                            samplenum=max(V1.shape[0], 20000))
        d.append(r["max"])
    return float(max(d))


def _smoothing_section(quick: bool) -> str:
    import pymeshlab
    import scipy.sparse as sp

    from spectral_relief.operators.laplacian import uniform_laplacian
    from spectral_relief.spectral.compute import compute_basis
    from spectral_relief.spectral.filters import smooth
    from spectral_relief.meshops.topology import boundary_edge_count

    V0, F = _meshes.load_arrays(_meshes.shared("horse.ply"))
    V0, F = _meshes.used_part(V0, F)
    diag = float(np.linalg.norm(np.ptp(V0, axis=0)))
    rng = np.random.default_rng(7)
    V = V0 + rng.standard_normal(V0.shape) * (0.002 * diag)  # isotropic noise, 0.2% of diagonal
    vol_in = _volume(V, F)
    k = 100 if quick else 500
    t = time.perf_counter()
    B = compute_basis(V, F, k)
    t_basis = time.perf_counter() - t
    rows = []

    def record(name, fn):
        t = time.perf_counter()
        W = fn()
        dt = time.perf_counter() - t
        rows.append((name, dt, 100 * (_volume(W, F) / vol_in - 1),
                     _hausdorff(W, F, V, F) / diag * 100,
                     float(np.sqrt(np.mean(np.sum((W - V0) ** 2, axis=1)))) / diag * 100))

    for steps in (10, 50):
        def taubin(steps=steps):
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(V, F))
            ms.apply_filter("apply_coord_taubin_smoothing", lambda_=0.5, mu=-0.53, stepsmoothnum=steps)
            return np.asarray(ms.current_mesh().vertex_matrix(), dtype=np.float64)
        record(f"Taubin (pymeshlab, lambda 0.5, mu -0.53), {steps} steps", taubin)

    def uniform10():
        Lu = uniform_laplacian(V, F)
        d = Lu.diagonal()[:, None]
        W = V.copy()
        for _ in range(10):
            W = W - 0.5 * (Lu @ W) / d
        return W
    record("uniform Laplacian, 10 steps of 1/2", uniform10)
    lam1 = float(B.eigenvalues[1])
    for tt in (0.5 / B.eigenvalues[-1], 2.0 / B.eigenvalues[-1]):
        record(f"heat, t = {tt:.3g} (k = {k} basis)", lambda tt=tt: smooth(V, F, basis=B, heat=tt))
    record(f"ideal low-pass, m = {k}", lambda: smooth(V, F, basis=B, lowpass=k))
    out = ["### Smoothing: spectral filters vs Taubin\n",
           f"Horse ({V.shape[0]:,} vertices, {boundary_edge_count(F)} boundary edges) with isotropic "
           "Gaussian noise of 0.2% of the bounding-box diagonal added to every vertex. The spectral "
           f"filters use one cotangent basis of k = {k} pairs of the noisy mesh, computed once in "
           f"{t_basis:.1f} s (not included in their filter times); frequencies above the basis are "
           "dropped. Volume change is relative to the noisy input; Hausdorff distance (pymeshlab, "
           "symmetric, vertex and face samples) to the noisy input and RMS vertex distance to the "
           f"clean horse are in % of the diagonal (noisy input vs clean: RMS "
           f"{float(np.sqrt(np.mean(np.sum((V - V0) ** 2, axis=1)))) / diag * 100:.3f}%). First "
           f"non-zero eigenvalue {lam1:.4g}, last {B.eigenvalues[-1]:.4g}.\n",
           "| method | time (s) | volume change (%) | Hausdorff to input (% diag) | RMS to clean (% diag) |",
           "|---|---:|---:|---:|---:|"]
    for name, dt, dv, hd, rms in rows:
        out.append(f"| {name} | {dt:.3f} | {dv:+.3f} | {hd:.3f} | {rms:.3f} |")
    return "\n".join(out) + "\n"


def _compression_section(scratch: Path, quick: bool) -> str:
    # The rate-distortion benchmark of the .srz coder, against Draco, is its own
    # benchmark since issue 18: tools/bench compression.
    return ("### Compression\n\nMoved to `tools/bench compression` (docs/benchmarks/compression.md): "
            "the .srz coder against Draco on several meshes.\n")


def run(scratch: Path, quick: bool) -> str:
    """Markdown section of the spectral benchmark (see the module docstring)."""
    t0 = time.perf_counter()
    parts = ["## Spectral smoothing and compression\n",
             f"Machine: {machine_line()}. Written by `tools/bench spectral` "
             "(tools/benchmarks/spectral.py).\n"]
    parts.append(_smoothing_section(quick))
    parts.append(_compression_section(scratch, quick))
    parts.append(f"Whole benchmark: {time.perf_counter() - t0:.0f} s.\n")
    return "\n".join(parts)
