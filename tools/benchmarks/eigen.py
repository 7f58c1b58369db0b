"""Benchmark of the eigenbasis: ``compute_basis`` against a plain ``eigsh``.

``compute_basis`` for k = 50 and 200 on the bunny (36k vertices) and on
Loop-subdivided bunnies (~139k, ~556k), next to a plain
``scipy.sparse.linalg.eigsh(L, k, M, sigma=sigma)`` (scipy's own SuperLU
shift-invert) on the same matrices in the same run.

Environment: ``SPECTRAL_BENCH_PEER_BUDGET`` (seconds, default 900): a plain
eigsh run is skipped when the same k on the next smaller mesh took more than
budget / 4.5 (it would not finish within the budget; about 4x more vertices).
``SPECTRAL_BENCH_REPEATS`` (default 3): runs of each k = 50 row (medians).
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


def _eigen_section(scratch: Path, quick: bool) -> str:
    from scipy.sparse.linalg import eigsh
    from threadpoolctl import threadpool_limits

    from spectral_relief.operators.laplacian import laplacian
    from spectral_relief.spectral.eigensolve import default_sigma as _default_sigma
    from spectral_relief.spectral.compute import compute_basis

    budget = float(os.environ.get("SPECTRAL_BENCH_PEER_BUDGET", "900"))
    repeats = 1 if quick else int(os.environ.get("SPECTRAL_BENCH_REPEATS", "3"))
    meshes = [("stanford-bunny.obj", _meshes.shared("stanford-bunny.obj"))]
    if not quick:
        meshes += [("bunny, Loop x1", _meshes.subdivided("stanford-bunny.obj", 130_000, scratch)),
                   ("bunny, Loop x2", _meshes.subdivided("stanford-bunny.obj", 500_000, scratch))]
    ks = [50] if quick else [50, 200]
    rows = []
    last_peer = {}
    for label, path in meshes:
        V, F = _meshes.load_arrays(path)
        Vu, Fu = _meshes.used_part(V, F)
        L, M = laplacian(Vu, Fu, kind="cotan")
        sigma = _default_sigma(M)
        n = Vu.shape[0]
        for k in ks:
            # k = 50 runs `repeats` times each, alternating ours and the peer,
            # and reports medians: single runs moved by 10-30% on this machine.
            reps = repeats if k == 50 else 1
            runs_ours, runs_peer = [], []
            prev = last_peer.get(k)
            with_peer = prev is None or prev * 4.5 <= budget
            for _ in range(reps):
                t = time.perf_counter()
                B = compute_basis(V, F, k)
                runs_ours.append(time.perf_counter() - t)
                if not with_peer:
                    continue
                # A plain call: the libraries' own thread defaults (every core).
                # Ours factors on every core and splits its dense products over
                # two threads, so the peer is not held to one (it was until
                # 2026-12-15: 65.8 s with one thread, 58.0 s without a limit,
                # 556k vertices, k = 50, in hand runs).
                with threadpool_limits(limits=None):
                    t = time.perf_counter()
                    lam = eigsh(L, k=k, M=M, sigma=sigma, which="LM", tol=1e-10,
                                v0=np.random.default_rng(0).standard_normal(n),
                                return_eigenvectors=False)
                    runs_peer.append(time.perf_counter() - t)
            ours = float(np.median(runs_ours))
            info = B.info
            peer = None
            agree = None
            if with_peer:
                peer = float(np.median(runs_peer))
                lam = np.sort(lam)
                last_peer[k] = peer
                ref = B.eigenvalues
                agree = float(np.max(np.abs(lam[1:] - ref[1:]) / ref[1:]))
            else:
                last_peer[k] = float("inf")
            rows.append((label, n, k, info.get("method"), info.get("backend"), ours,
                         info.get("laplacian_seconds", 0.0), info.get("factor_seconds", 0.0),
                         info.get("krylov_dim", info.get("ncv")), peer, agree,
                         runs_ours, runs_peer))
            print(f"  eigen {label} n={n} k={k}: ours {ours:.1f} s ({info.get('method')}), "
                  f"peer {peer if peer is None else round(peer, 1)} s", file=sys.stderr, flush=True)
            del B
    out = [
           "Ours: `compute_basis(V, F, k)` with the defaults (cotangent Laplacian, Voronoi "
           "mass, method `auto`: ARPACK + CHOLMOD for k < 100 below 100k vertices; otherwise "
           "block shift-invert Lanczos (6 right-hand sides per CHOLMOD solve for k < 100, 8 "
           "from k = 100, BLAS-3 "
           "re-orthogonalisation, residuals estimated from the Lanczos relation and "
           "checked explicitly at the end, relative residual 1e-8); the factorisation on "
           "every core, then one BLAS thread per call, with "
           "the memory-bound dense products and the sparse products of the block method "
           "split by rows over two threads), "
           "total time including the Laplacian build. Peer: a plain "
           "`scipy.sparse.linalg.eigsh(L, k, M, sigma=sigma, tol=1e-10)` on the same L, M and "
           "sigma (scipy factors L - sigma M with its default SuperLU), with the libraries' "
           "default threads (every core). Eigenvalue agreement: max relative difference over the non-zero "
           f"eigenvalues. Times on this machine vary by 10-30% between runs, so k = 50 runs {repeats} "
           "times each (ours and the peer alternating): the median, and in brackets the range; the "
           "speed-up is the ratio of the medians; the Laplacian and factor columns are the last run's.\n",
           "| mesh | vertices | k | ours: method | backend | ours (s) | of which Laplacian | factor | "
           "Krylov dim / ncv | plain eigsh (s) | speed-up | eigenvalues agree |",
           "|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    def spread(runs):
        return "" if len(runs) < 2 else f" ({min(runs):.1f}-{max(runs):.1f})"

    for (label, n, k, meth, be, ours, tl, tf, dim, peer, agree, r_ours, r_peer) in rows:
        ps = f"{peer:.1f}{spread(r_peer)}" if peer is not None else "not run"
        sp_ = f"{peer / ours:.2f}x" if peer is not None else "-"
        ag = f"{agree:.1e}" if agree is not None else "-"
        out.append(f"| {label} | {n:,} | {k} | {meth} | {be} | {ours:.1f}{spread(r_ours)} | {tl:.1f} | "
                   f"{tf:.1f} | {dim} | {ps} | {sp_} | {ag} |")
    skipped = [r for r in rows if r[9] is None]
    if skipped:
        out.append("\n'not run': the plain eigsh run was skipped because the same k on the "
                   f"~4x smaller mesh already took more than {budget / 4.5:.0f} s "
                   f"(budget {budget:.0f} s, `SPECTRAL_BENCH_PEER_BUDGET`).")
    return "\n".join(out) + "\n"


def run(scratch: Path, quick: bool) -> str:
    """Markdown section of the eigenbasis benchmark (see the module docstring)."""
    t0 = time.perf_counter()
    parts = ["## Eigenbasis: `compute_basis` vs plain `eigsh`\n",
             f"Machine: {machine_line()}. Written by `tools/bench eigen` "
             "(tools/benchmarks/eigen.py).\n",
             _eigen_section(scratch, quick),
             f"Whole benchmark: {time.perf_counter() - t0:.0f} s.\n"]
    return "\n".join(parts)
