"""Benchmark of the reduced-form relief (issue 9).

1. Accuracy with the exact eigenbasis on the bunny and the horse: RMS
   difference of the reduced relief's depth from the full soft solve (same
   weight) for m = 100, 200, 300, next to the full hard solve's difference.
2. Proxy decimation on a ~0.5M-vertex Loop-subdivided bunny: vertex clustering,
   clustering then quadric, quadric only; time and the relief's RMS difference
   from the full soft solve, with the uniform (seed) and cotangent operators.
3. A 20-setting parameter sweep through a ReliefSession on the same mesh,
   next to one full solve.
4. End to end on a ~2M-vertex subdivided bunny: full pipeline and reduced
   pipeline with the lifted proxy basis, times and metrics side by side.

Environment: ``REDUCED_BENCH_SKIP`` (comma list of section numbers to skip).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _meshes  # noqa: E402


def _machine() -> str:
    bench = sys.modules.get("__main__")
    line = getattr(bench, "machine_line", None)
    return line() if line else ""


def _load_repaired(path):
    from spectral_relief.cleanup import repair
    from spectral_relief.io import load

    mesh, _ = repair(load(path))
    return mesh.vertices, mesh.faces


def _by_vertex(res, n):
    out = np.full(n, np.nan)
    ok = res.vertex_map >= 0
    out[ok] = res.surface.vertices[res.vertex_map[ok], 2]
    return out


def _rms(a, b, ref_range):
    ok = ~np.isnan(a) & ~np.isnan(b)
    return float(np.sqrt(np.mean((a[ok] - b[ok]) ** 2)) / ref_range)


def _load_avg() -> str:
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


def _accuracy_section(scratch: Path, quick: bool) -> str:
    from spectral_relief.reduced import ReliefSession, Subspace
    from spectral_relief.relief import ReliefParams, high_relief
    from spectral_relief.spectral import compute_basis

    names = ["stanford-bunny.obj"] + ([] if quick else ["horse.ply"])
    rows = []
    for name in names:
        V, F = _load_repaired(_meshes.shared(name))
        n = len(V)
        common = dict(perspective=False, weight=10.0)
        t0 = time.perf_counter()
        soft = high_relief(V, F, params=ReliefParams(constraints="soft", **common))
        t_soft = time.perf_counter() - t0
        t0 = time.perf_counter()
        hard = high_relief(V, F, params=ReliefParams(**common))
        t_hard = time.perf_counter() - t0
        a = _by_vertex(soft, n)
        rng = soft.metrics["output_depth_range"]
        t0 = time.perf_counter()
        B = compute_basis(V, F, 300, laplacian="uniform", cache=scratch / "reduced-basis-cache")
        t_basis = time.perf_counter() - t0
        t0 = time.perf_counter()
        session = ReliefSession(V, F, params=ReliefParams(solver="reduced", basis_size=300, **common),
                                space=Subspace.from_basis(B))
        t_sess = time.perf_counter() - t0
        errs, solve_t = [], []
        for m in (100, 200, 300):
            t0 = time.perf_counter()
            r = session.solve(basis_size=m)
            solve_t.append(time.perf_counter() - t0)
            errs.append(_rms(a, _by_vertex(r, n), rng))
        errs.append(_rms(a, _by_vertex(session.solve(basis_size=300, refine=0), n), rng))
        rows.append(f"| {name} | {n:,} | {t_soft:.2f} | {t_hard:.2f} | "
                    f"{_rms(a, _by_vertex(hard, n), rng) * 100:.1f}% | {t_basis:.1f} | {t_sess:.2f} | "
                    + " | ".join(f"{e * 100:.2f}%" for e in errs)
                    + f" | {1000 * np.mean(solve_t):.0f} |")
    return "\n".join([
        "### 1. Accuracy with the exact eigenbasis (uniform Laplacian, as the relief)",
        "",
        "Default relief parameters (k = 64, beta = 0.1, weight 10), no perspective, no depth budget. "
        "RMS of the depth difference over the vertices kept in both reliefs, as a share of the full "
        "soft relief's depth range. `basis` is `compute_basis(V, F, 300, laplacian=\"uniform\")` "
        "(block Lanczos; a cached basis loads in well under a second: a small time here means the "
        "cache answered). `session` is the set-up after the basis (Ritz rotation, Galerkin matrix); "
        "`solve` is one `ReliefSession.solve` including clip and metrics. The m columns use the "
        "default 2 refinement cycles (patch solves around the attenuation points, "
        "`ReliefParams.refine`); the last column is m = 300 without them (plain Galerkin).",
        "",
        "| mesh | vertices | full soft (s) | full hard (s) | hard vs soft | basis (s) | session (s) "
        "| m = 100 | m = 200 | m = 300 | m = 300, refine 0 | solve (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows, ""])


def _proxy_section(scratch: Path, quick: bool) -> str:
    from spectral_relief import relief as rl
    from spectral_relief.prolongation import build_proxy, lifted_subspace
    from spectral_relief.reduced import ReducedSystem, ritz
    from spectral_relief.laplacian import cotangent_laplacian, mass_matrix
    from spectral_relief.solve import ConstrainedSolver

    path = _meshes.subdivided("stanford-bunny.obj", 500_000, scratch)
    V, F = _meshes.load_arrays(path)
    rows = []
    methods = ["clustering"] if quick else ["clustering", "clustering+quadric", "quadric"]
    for lap in ("uniform", "cotan"):
        p = rl.ReliefParams(perspective=False, laplacian=lap).validate()
        scene = rl.prepare_scene(V, F, p)
        shift, Vs, Vin = rl.place_plane(scene, 0.0)
        cons, labels = rl.attenuation_constraints(Vs, scene, p)
        L = rl.relief_laplacian(Vs, scene.faces, lap)
        t0 = time.perf_counter()
        Xs = ConstrainedSolver(L, cons.vertices, mode="soft", weight=10.0).solve(L @ Vs, cons.targets(Vs))
        t_full = time.perf_counter() - t0
        rng = float(np.ptp(Xs[Xs[:, 2] >= 0, 2]))
        Lc = L if lap == "cotan" else cotangent_laplacian(Vs, scene.faces)
        Mm = mass_matrix(Vs, scene.faces)
        for method in methods:
            t0 = time.perf_counter()
            proxy = build_proxy(Vs, scene.faces, target_vertices=20000, method=method)
            t_proxy = time.perf_counter() - t0
            t0 = time.perf_counter()
            S = lifted_subspace(Vs, scene.faces, 300, L=L, proxy=proxy)
            S = ritz(S, Lc, Mm)
            Y = ReducedSystem(L, S).solve(Vs, cons.vertices, cons.depth, weight=10.0)
            t_red = time.perf_counter() - t0
            z = Vs[:, 2] + S.apply(Y)
            err = float(np.sqrt(np.mean((z - Xs[:, 2]) ** 2)) / rng)
            rows.append(f"| {lap} | {method} | {proxy.n_vertices:,} | {t_proxy:.1f} | "
                        f"{S.info['eigen_seconds']:.1f} | {t_red:.1f} | {t_full:.1f} | {err * 100:.1f}% |")
    return "\n".join([
        f"### 2. Proxy decimation, {len(V):,}-vertex Loop-subdivided bunny (m = 300, proxy target 20k)",
        "",
        "The raw reconstruction (stage 6, before clipping) against the full soft solve with the same "
        "constraints and weight 10. `lifted basis + solve` = prolongation (barycentric from the "
        "proxy's closest triangles, 4 Jacobi smoothing steps with the full operator), the coarse "
        "Galerkin eigenproblem, Ritz rotation, Galerkin matrix and the solve; `eigen` is the "
        "coarse eigensolve within it.",
        "",
        "| operator | proxy | proxy vertices | proxy (s) | eigen (s) | lifted basis + solve (s) "
        "| full soft solve (s) | RMS vs full soft |",
        "|---|---|---|---|---|---|---|---|",
        *rows, ""])


def _sweep_settings():
    ks = (64, 32)
    out = []
    for i in range(20):
        out.append(dict(k=ks[(i // 5) % 2], beta=(0.05, 0.1, 0.2, 0.3)[i % 4],
                        depth=(None, 0.05, 0.08, 0.12, 0.2)[i % 5],
                        spectral_compression=(0.0, 0.3, 0.6)[i % 3 - 1 if i % 7 else 0],
                        plane_offset=(0.0, 0.1, 0.2, 0.0)[(i // 3) % 4]))
    return out


def _sweep_section(scratch: Path, quick: bool) -> str:
    from spectral_relief.reduced import ReliefSession
    from spectral_relief.relief import ReliefParams, high_relief

    path = _meshes.subdivided("stanford-bunny.obj", 500_000, scratch)
    V, F = _meshes.load_arrays(path)
    rows = []
    for lap in ("uniform", "cotan"):
        base = dict(perspective=False, laplacian=lap)
        t0 = time.perf_counter()
        full = high_relief(V, F, params=ReliefParams(**base))
        t_full = time.perf_counter() - t0
        t0 = time.perf_counter()
        session = ReliefSession(V, F, params=ReliefParams(solver="reduced", basis_size=300, **base))
        t_setup = time.perf_counter() - t0
        settings = _sweep_settings()[: 5 if quick else 20]
        solve_ms = 1000 * session.solve(refine=0, **settings[1]).metrics["reduced"]["solve_seconds"]
        for refine, light in ((0, True), (0, False), (2, True), (2, False)):
            session._labels = {key: v for key, v in session._labels.items() if key[0] == 64}
            session._patches.clear()
            times = []
            t0 = time.perf_counter()
            for s in settings:
                t1 = time.perf_counter()
                session.solve(metrics=not light, refine=refine, **s)
                times.append(time.perf_counter() - t1)
            t_sweep = time.perf_counter() - t0
            rows.append(f"| {lap} | {refine} | {'no' if light else 'yes'} | {t_full:.1f} | {t_setup:.1f} | "
                        f"{len(settings)} | {t_sweep:.2f} | {1000 * np.median(times):.0f} | "
                        f"{1000 * max(times):.0f} | {solve_ms:.1f} | "
                        f"{'yes' if t_sweep < t_full else 'no'} |")
    return "\n".join([
        f"### 3. Parameter sweep through a ReliefSession, {len(V):,} vertices",
        "",
        "Settings vary k (64, the session's own, whose k-means ran at set-up, and 32, whose "
        "k-means runs once inside the sweep), beta, depth budget, spectral compression and plane "
        "offset. `metrics = no` is `solve(metrics=False)` (no residuals, normal deviation or depth "
        "order: the interactive mode of `tune --light`). `full solve` is one `high_relief` "
        "with the full solver (default hard constraints) from the same mesh arrays, end to end. "
        "`set-up` is the session's one-off cost (scene, proxy basis, Galerkin); `m x m solve` is the "
        "reduced solve itself inside one re-solve (the rest is k-means for a new k, the n x m "
        "products, depth budget, clip and metrics). `refine` is `ReliefParams.refine`: the patch "
        "factors are built once per constraint set (a new k) and reused for the other settings.",
        "",
        "| operator | refine | metrics | full solve (s) | session set-up (s) | settings | sweep total (s) "
        "| per setting, median (ms) | max (ms) | reduced solve (ms) | sweep < one full solve |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows, ""])


def _large_section(scratch: Path, quick: bool) -> str:
    from spectral_relief.relief import ReliefParams, high_relief

    path = _meshes.subdivided("stanford-bunny.obj", 2_000_000, scratch)
    V, F = _meshes.load_arrays(path)
    lap = os.environ.get("REDUCED_BENCH_LAPLACIAN", "cotan")
    base = dict(perspective=False, laplacian=lap, depth=None)
    rows = []
    keys = ["output_depth_range", "depth_ratio", "differential_residual", "visible_kept_fraction",
            "depth_order_preserved"]
    results = {}
    for label, params in (("full, soft", ReliefParams(constraints="soft", **base)),
                          ("full, hard", ReliefParams(**base)),
                          ("reduced, proxy", ReliefParams(solver="reduced", basis="proxy",
                                                          basis_size=300, **base)),
                          ("reduced, proxy, refine 2", ReliefParams(solver="reduced", basis="proxy",
                                                                    basis_size=300, refine=2, **base))):
        if quick and not label.startswith("reduced, proxy"):
            continue
        t0 = time.perf_counter()
        res = high_relief(V, F, params=params)
        t = time.perf_counter() - t0
        m = res.metrics
        results[label] = m
        vals = [m[k] for k in keys] + [m["normal_deviation"]["mean_deg"]]
        rows.append(f"| {label} | {t:.1f} | " + " | ".join(f"{v:.4g}" for v in vals)
                    + f" | {m['peak_memory_mib']:.0f} |")
    if "full, soft" in results and "reduced, proxy" in results:
        a, b = results["full, soft"], results["reduced, proxy"]
        rel = [abs(b[k] - a[k]) / abs(a[k]) for k in keys]
        rel.append(abs(b["normal_deviation"]["mean_deg"] - a["normal_deviation"]["mean_deg"])
                   / a["normal_deviation"]["mean_deg"])
        rows.append("| reduced vs full soft | | " + " | ".join(f"{100 * r:.1f}%" for r in rel) + " | |")
    return "\n".join([
        f"### 4. End to end, {len(V):,}-vertex Loop-subdivided bunny ({lap} Laplacian)",
        "",
        "`high_relief` from the mesh arrays (no perspective, no depth budget, weight 10), each run "
        "in the same process one after the other; peak memory is the process's high-water mark so "
        "far (it only grows). The reduced run includes building the proxy (vertex clustering to "
        "~20k vertices), the prolongation and the coarse eigenbasis (m = 300); with a proxy basis "
        "the default is no refinement cycles (the last run: 2). The comparison row is the default "
        "reduced run against the full soft one.",
        "",
        "| run | time (s) | depth range | depth ratio | differential residual | visible kept "
        "| depth order kept | normal dev. mean (deg) | peak memory (MiB) |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows, ""])


def run(scratch: Path, quick: bool) -> str:
    skip = set(os.environ.get("REDUCED_BENCH_SKIP", "").split(","))
    parts = ["## Reduced-form relief (issue 9)", "",
             f"Machine: {_machine()}.",
             f"1-minute load average {_load_avg()} at the start (above 1: other work shared the "
             f"2 cores, and wall times are inflated).", ""]
    for num, fn in (("1", _accuracy_section), ("2", _proxy_section), ("3", _sweep_section),
                    ("4", _large_section)):
        if num in skip:
            parts.append(f"### {num}. (skipped in this run)\n")
            continue
        t0 = time.perf_counter()
        parts.append(fn(scratch, quick))
        parts.append(f"(section {num}: {time.perf_counter() - t0:.0f} s; load average now {_load_avg()})\n")
    return "\n".join(parts)
