"""Benchmark of the high-relief engine end to end (issue 10 of the tracker's round: one engine).

Run with ``tools/bench relief`` (``--quick``: the 0.5M mesh only, no spectral rows).

1. The command a user runs, ``spectral-relief relief MESH -o out.stl --width 120
   --depth 8 --base 2``, in a fresh process (start to exit: load, repair, save
   included), with soft (the default) and hard constraints, on Loop-subdivided
   bunnies of ~0.56M and ~2.2M vertices; wall time and the child's peak RSS.
   Against it, the floor in the same run: one CHOLMOD factorisation of the
   grounded uniform Laplacian of the same mesh plus a 3-column solve.
2. A session at 2.2M: the first solve, re-solves after a change of beta,
   depth, plane offset or weight (their reconstruction stage, and one n x r
   product for scale), and a new k against a fresh solve.
3. The spectral solver after the whole pipeline: the solid's height grid
   against the exact soft solve's (same options), RMS over the depth range,
   on the bunny, the horse and (proxy basis) the 2.2M mesh.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import _meshes

machine_line = None  # set by tools/bench when it loads this module

ROOT = Path(__file__).resolve().parents[2]
COMMON = ["--width", "120", "--depth", "8", "--base", "2"]


def _command(mesh: Path, out: Path, extra: list[str]) -> tuple[float, float, dict]:
    """Wall seconds, peak RSS (GiB) and the JSON report of one relief command."""
    import tempfile

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryFile("w+") as fo, tempfile.TemporaryFile("w+") as fe:
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-m", "spectral_relief.cli.main", "relief", str(mesh),
                              "-o", str(out), *COMMON, *extra, "--json"], stdout=fo, stderr=fe,
                             env=env)
        _, status, usage = os.wait4(p.pid, 0)  # this child's own peak RSS
        wall = time.perf_counter() - t0
        fo.seek(0)
        fe.seek(0)
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"relief failed: {fe.read().strip()}")
        return wall, usage.ru_maxrss / 2**20, json.loads(fo.read())


def _floor(mesh: Path) -> float:
    """Seconds of one factorisation of the grounded uniform Laplacian and a 3-column solve."""
    from spectral_relief.meshio.io import load
    from spectral_relief.operators.laplacian import uniform_laplacian
    from spectral_relief.relief.exact_solver import ExactSolver

    V, F = _meshes.used_part(*load(mesh))
    L = uniform_laplacian(V, F)
    t0 = time.perf_counter()
    ex = ExactSolver(L)
    B = np.asfortranarray(np.random.default_rng(0).standard_normal((L.shape[0], 3)))
    ex.factor.solve(B)
    return time.perf_counter() - t0


def _table_commands(meshes: list[Path], scratch: Path) -> list[str]:
    out = ["### 1. The command, start to exit", "",
           "`spectral-relief relief MESH -o out.stl --width 120 --depth 8 --base 2` in a fresh "
           "process (load, repair, visibility, solve, depth budget, solid, metrics, save). The "
           "floor is one CHOLMOD factorisation of the grounded uniform Laplacian plus a 3-column "
           "solve, in this process, same run.", "",
           "| mesh | vertices | floor (s) | soft (s) | soft / floor | soft peak GiB | hard (s) | "
           "hard / floor | hard peak GiB | soft / hard | solver |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for mesh in meshes:
        fl = _floor(mesh)
        ts, ms, rs = _command(mesh, scratch / "bench-soft.stl", [])
        th, mh, rh = _command(mesh, scratch / "bench-hard.stl", ["--constraints", "hard"])
        out.append(f"| {mesh.name} | {rs['vertices_in']:,} | {fl:.1f} | {ts:.1f} | {ts / fl:.2f} | "
                   f"{ms:.2f} | {th:.1f} | {th / fl:.2f} | {mh:.2f} | {ts / th:.2f} | "
                   f"{rs['solver']} |")
        stages = ", ".join(f"{k} {v:.1f}" for k, v in rs["timings"].items() if v >= 0.05)
        out.append(f"| | | | stages of the soft run (s): {stages} | | | | | | | |")
    return out


def _table_session(mesh: Path) -> list[str]:
    from spectral_relief.meshops.repairing import repair
    from spectral_relief.meshio.io import load
    from spectral_relief.relief import ReliefParams, ReliefSession

    V, F = repair(load(mesh))[0]
    p = ReliefParams(width=120, depth=8, base=2)
    t0 = time.perf_counter()
    s = ReliefSession(V, F, params=p)
    first = s.solve(metrics=False)
    t_first = time.perf_counter() - t0
    rows = []
    for change in (dict(beta=0.2), dict(depth=6.0), dict(plane_offset=0.05), dict(weight=2.0)):
        t0 = time.perf_counter()
        r = s.solve(metrics=False, **change)
        rows.append((change, r.metrics["timings"]["reconstruction"], time.perf_counter() - t0))
    G = np.asfortranarray(np.random.default_rng(0).standard_normal((s.scene.sub.size, 64)))
    c = np.ones(64)
    t0 = time.perf_counter()
    G @ c
    t_prod = time.perf_counter() - t0
    t0 = time.perf_counter()
    rk = s.solve(metrics=False, k=80)
    t_newk = rk.metrics["timings"]["reconstruction"]
    fresh = ReliefSession(V, F, params=replace_k(p, 80), resolve=False)
    r2 = fresh.solve(metrics=False)
    t_fresh = fresh.timings["solver_setup"] + r2.metrics["timings"]["reconstruction"]
    out = ["", f"### 2. A session at {len(V):,} vertices (soft, exact solver)", "",
           f"First solve (scene, factorisation, Green's functions and the second block kept for "
           f"re-solves, clip, solid, light metrics): {t_first:.1f} s. One n x r product "
           f"(n = {s.scene.sub.size:,}, r = 64): {1000 * t_prod:.0f} ms.", "",
           "| change | reconstruction (ms) | whole re-solve, clip and solid included (s) |",
           "|---|---:|---:|"]
    for change, t_rec, t_all in rows:
        out.append(f"| {change} | {1000 * t_rec:.0f} | {t_all:.2f} |")
    out += ["", f"A new k (64 -> 80, {first.metrics['attenuation_points']} -> "
            f"{rk.metrics['attenuation_points']} points): reconstruction {t_newk:.1f} s, against "
            f"{t_fresh:.1f} s for a fresh exact solve of k = 80 (factorisation + Green's "
            f"functions): {t_newk / t_fresh:.2f} of it."]
    return out


def replace_k(p, k):
    from dataclasses import replace

    return replace(p, k=k)


def _grid_rms(a, b) -> float:
    from spectral_relief.geometry.solid import front_height_grid

    ha, ma, _, _ = front_height_grid(a.surface.vertices, a.surface.faces, 512)
    hb, mb, _, _ = front_height_grid(b.surface.vertices, b.surface.faces, 512)
    H, W = min(ha.shape[0], hb.shape[0]), min(ha.shape[1], hb.shape[1])
    ha, hb, m = ha[:H, :W], hb[:H, :W], (ma[:H, :W] | mb[:H, :W])
    rng = float(ha[m].max() - ha[m].min())
    return float(np.sqrt(np.mean((ha[m] - hb[m]) ** 2)) / rng)


def _table_spectral(meshes: list[tuple[str, Path]]) -> list[str]:
    from spectral_relief.meshops.repairing import repair
    from spectral_relief.meshio.io import load
    from spectral_relief.relief import ReliefParams, ReliefSession, high_relief

    out = ["", "### 3. The spectral solver after the whole pipeline", "",
           "`--width 120 --depth 8 --base 2`, soft constraints, spectral solver (m = 300, its "
           "default refinement) against the exact solver: RMS difference of the two solids' "
           "top height grids (512 points on the long side) over the depth range.", "",
           "| mesh | vertices | basis | spectral (s) | exact (s) | RMS of grid difference |",
           "|---|---:|---|---:|---:|---:|"]
    for label, mesh in meshes:
        V, F = repair(load(mesh))[0]
        common = dict(width=120, depth=8, base=2)
        t0 = time.perf_counter()
        ex = high_relief(V, F, params=ReliefParams(solver="exact", **common))
        t_ex = time.perf_counter() - t0
        t0 = time.perf_counter()
        sp_ = ReliefSession(V, F, params=ReliefParams(solver="spectral", **common),
                            resolve=False).solve()
        t_sp = time.perf_counter() - t0
        out.append(f"| {label} | {len(V):,} | {sp_.metrics['reduced']['basis']} | {t_sp:.1f} | "
                   f"{t_ex:.1f} | {100 * _grid_rms(sp_, ex):.2f} % |")
    return out


def run(scratch, quick: bool) -> str:
    m05 = _meshes.subdivided("stanford-bunny.obj", 500_000, scratch)
    meshes = [m05] if quick else [m05, _meshes.subdivided("stanford-bunny.obj", 2_000_000, scratch)]
    out = ["## High relief end to end (`tools/bench relief`)", "",
           f"Machine: {machine_line()}. Load average at the start: {os.getloadavg()[0]:.1f} "
           "(other work may share the two cores).", ""]
    out += _table_commands(meshes, Path(scratch))
    if not quick:
        out += _table_session(meshes[-1])
        out += _table_spectral([("stanford-bunny.obj", _meshes.shared("stanford-bunny.obj")),
                                ("horse.ply", _meshes.shared("horse.ply")),
                                (meshes[-1].name, meshes[-1])])
    out.append("")
    out.append(f"Load average at the end: {os.getloadavg()[0]:.1f}.")
    return "\n".join(out) + "\n"
