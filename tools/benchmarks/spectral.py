"""Benchmark of the spectral module: eigenbasis timings, smoothing, compression.

1. ``compute_basis`` for k = 50 and 200 on the bunny (36k vertices) and on
   Loop-subdivided bunnies (~144k, ~575k), next to a plain
   ``scipy.sparse.linalg.eigsh(L, k, M, sigma=sigma)`` (scipy's own SuperLU
   shift-invert) on the same matrices in the same run.
2. Heat-kernel and low-pass smoothing vs pymeshlab's Taubin smoothing and
   plain uniform Laplacian smoothing on a noisy horse: time, volume change,
   Hausdorff distance to the input, RMS distance to the clean mesh.
3. Karni-Gotsman rate-distortion table on the horse.

Environment: ``SPECTRAL_BENCH_PEER_BUDGET`` (seconds, default 900): a plain
eigsh run is skipped when the same k on the next smaller mesh took more than
budget / 4.5 (it would not finish within the budget; about 4x more vertices).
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


def _used(V, F):
    u = np.unique(F)
    return V[u], np.searchsorted(u, F)


def _eigen_section(scratch: Path, quick: bool) -> str:
    from scipy.sparse.linalg import eigsh
    from threadpoolctl import threadpool_limits

    from spectral_relief.laplacian import laplacian
    from spectral_relief.spectral import _default_sigma, compute_basis

    budget = float(os.environ.get("SPECTRAL_BENCH_PEER_BUDGET", "900"))
    meshes = [("stanford-bunny.obj", _meshes.shared("stanford-bunny.obj"))]
    if not quick:
        meshes += [("bunny, Loop x1", _meshes.subdivided("stanford-bunny.obj", 130_000, scratch)),
                   ("bunny, Loop x2", _meshes.subdivided("stanford-bunny.obj", 500_000, scratch))]
    ks = [50] if quick else [50, 200]
    rows = []
    last_peer = {}
    for label, path in meshes:
        V, F = _meshes.load_arrays(path)
        Vu, Fu = _used(V, F)
        L, M = laplacian(Vu, Fu, kind="cotan")
        sigma = _default_sigma(M)
        n = Vu.shape[0]
        for k in ks:
            t = time.perf_counter()
            B = compute_basis(V, F, k)
            ours = time.perf_counter() - t
            info = B.info
            peer = None
            agree = None
            prev = last_peer.get(k)
            if prev is None or prev * 4.5 <= budget:
                # Same thread limit as ours (1), so the comparison is about the
                # algorithm, not about BLAS pools fighting on 2 shared cores.
                with threadpool_limits(limits=1):
                    t = time.perf_counter()
                    lam = eigsh(L, k=k, M=M, sigma=sigma, which="LM", tol=1e-10,
                                v0=np.random.default_rng(0).standard_normal(n),
                                return_eigenvectors=False)
                    peer = time.perf_counter() - t
                lam = np.sort(lam)
                last_peer[k] = peer
                ref = B.eigenvalues
                agree = float(np.max(np.abs(lam[1:] - ref[1:]) / ref[1:]))
            else:
                last_peer[k] = float("inf")
            rows.append((label, n, k, info.get("method"), info.get("backend"), ours,
                         info.get("laplacian_seconds", 0.0), info.get("factor_seconds", 0.0),
                         info.get("krylov_dim", info.get("ncv")), peer, agree))
            print(f"  eigen {label} n={n} k={k}: ours {ours:.1f} s ({info.get('method')}), "
                  f"peer {peer if peer is None else round(peer, 1)} s", file=sys.stderr, flush=True)
            del B
    out = ["### Eigenbasis: `compute_basis` vs plain `eigsh`\n",
           "Ours: `compute_basis(V, F, k)` with the defaults (cotangent Laplacian, Voronoi "
           "mass, method `auto`: ARPACK + CHOLMOD for k < 100, block Lanczos + CHOLMOD for "
           "k >= 100; one BLAS thread), total time including the Laplacian build. Peer: "
           "`scipy.sparse.linalg.eigsh(L, k, M, sigma=sigma, tol=1e-10)` on the same L, M and "
           "sigma (scipy factors L - sigma M with its default SuperLU), also with one BLAS "
           "thread. Eigenvalue agreement: max relative difference over the non-zero "
           "eigenvalues. Measured while other sessions shared the machine, so times vary by "
           "tens of percent between runs.\n",
           "| mesh | vertices | k | ours: method | backend | ours (s) | of which Laplacian | factor | "
           "Krylov dim / ncv | plain eigsh (s) | speed-up | eigenvalues agree |",
           "|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for (label, n, k, meth, be, ours, tl, tf, dim, peer, agree) in rows:
        ps = f"{peer:.1f}" if peer is not None else "not run"
        sp_ = f"{peer / ours:.1f}x" if peer is not None else "-"
        ag = f"{agree:.1e}" if agree is not None else "-"
        out.append(f"| {label} | {n:,} | {k} | {meth} | {be} | {ours:.1f} | {tl:.1f} | {tf:.1f} | "
                   f"{dim} | {ps} | {sp_} | {ag} |")
    skipped = [r for r in rows if r[9] is None]
    if skipped:
        out.append("\n'not run': the plain eigsh run was skipped because the same k on the "
                   f"~4x smaller mesh already took more than {budget / 4.5:.0f} s "
                   f"(budget {budget:.0f} s, `SPECTRAL_BENCH_PEER_BUDGET`).")
    return "\n".join(out) + "\n"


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

    from spectral_relief.laplacian import uniform_laplacian
    from spectral_relief.spectral import compute_basis
    from spectral_relief.spectral_filters import smooth
    from spectral_relief.topology import boundary_edge_count

    V0, F = _meshes.load_arrays(_meshes.shared("horse.ply"))
    V0, F = _used(V0, F)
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
    from spectral_relief import compression as C

    V, F = _meshes.load_arrays(_meshes.shared("horse.ply"))
    n = V.shape[0]
    t = time.perf_counter()
    bases = C.patch_bases(n, F, patch_size=1000)
    t_bases = time.perf_counter() - t
    ks = [n // 50, n // 20, n // 10] if quick else [n // 100, n // 50, n // 20, n // 10, n // 5]
    bits_list = [8] if quick else [6, 8, 10, 12]
    rows = []
    out_path = scratch / "horse-bench.srz"
    for k in ks:
        for bits in bits_list:
            t = time.perf_counter()
            r = C.compress(V, F, out_path, k=k, bits=bits, bases=bases)
            rows.append((k, bits, r["bits_per_vertex"], 8.0 * r["bytes"] / n, r["rms_error"] * 100,
                         r["kg_error"], time.perf_counter() - t))
    # exactness of one full decode (it recomputes the patch bases)
    r = C.compress(V, F, out_path, k=n // 10, bits=8, bases=bases)
    t = time.perf_counter()
    V2, F2 = C.decompress(out_path)
    t_dec = time.perf_counter() - t
    exact = bool(np.array_equal(V2, r["reconstruction"]) and np.array_equal(F2, F))
    out = ["### Compression: Karni-Gotsman rate-distortion on the horse\n",
           f"Horse, {n:,} vertices, {F.shape[0]:,} faces, {bases.n_patches} patches of ~1000 "
           f"vertices (partition and patch bases from the connectivity: {t_bases:.1f} s, shared "
           "by all rows). k: coefficients per coordinate over all patches; bits per quantised "
           "coefficient. Geometry bpv: header + DC + scales + codes (zlib) in bits per vertex; "
           "file bpv adds the embedded connectivity (zlib of int32 faces). RMS: vertex distance / "
           "bounding-box diagonal. KG: Karni-Gotsman error (|V - V'| + |GL(V) - GL(V')|) / (2n). "
           f"A full decode (k = n/10, 8 bits, patch bases recomputed) took {t_dec:.1f} s and "
           f"{'equals' if exact else 'DIFFERS FROM'} the encoder's quantised reconstruction "
           "bit for bit.\n",
           "| k | k / n | bits | geometry bpv | file bpv | RMS (% diag) | KG error | encode (s) |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for k, bits, bpv, fbpv, rms, kg, dt in rows:
        out.append(f"| {k} | {k / n:.3f} | {bits} | {bpv:.3f} | {fbpv:.2f} | {rms:.3f} | {kg:.3g} | {dt:.2f} |")
    return "\n".join(out) + "\n"


def run(scratch: Path, quick: bool) -> str:
    """Markdown section of the spectral benchmark (see the module docstring)."""
    t0 = time.perf_counter()
    parts = ["## Spectral basis, smoothing, compression\n",
             f"Machine: {machine_line()}. Written by `tools/bench spectral` "
             "(tools/benchmarks/spectral.py).\n"]
    parts.append(_eigen_section(scratch, quick))
    parts.append(_smoothing_section(quick))
    parts.append(_compression_section(scratch, quick))
    parts.append(f"Whole benchmark: {time.perf_counter() - t0:.0f} s.\n")
    return "\n".join(parts)
