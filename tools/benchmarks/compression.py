"""Rate-distortion of the .srz coder against Draco, and its cost on every shared mesh.

1. On the horse, the bunny, homer and a ~0.5M-vertex Loop-subdivided bunny
   (made in the scratch folder): whole-file bits per vertex against the RMS
   surface error, for our coder over a grid of (k, bits) and for Draco
   (DracoPy, compression level 10) over its position quantisation bits, in the
   same run, measured the same way; a plot (docs/images/compression-rd.png).
2. ``compress`` and ``decompress`` (the CLI, each in its own process) on every
   mesh in the shared folder: wall time and peak RSS.

Error: points = the vertices plus area-uniform random samples (two per
vertex) of one surface; the distance of each to the nearest point of the
other surface (exact point-to-triangle, open3d's RaycastingScene); both
directions pooled; RMS over the bounding-box diagonal of the input.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _meshes  # noqa: E402

machine_line = None  # set by tools/bench
ROOT = Path(__file__).resolve().parents[2]
PLOT = ROOT / "docs" / "images" / "compression-rd.png"
BAND = (0.1, 1.0)  # % of the diagonal where the issue asks for <= 0.6x Draco


def _samples(V, F, count, rng):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    t = rng.choice(F.shape[0], size=count, p=area / area.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return np.vstack([V, a[t] + u[:, None] * (b[t] - a[t]) + v[:, None] * (c[t] - a[t])])


def surface_rms(V1, F1, V2, F2) -> float:
    """Two-way RMS point-to-surface distance in % of V1's diagonal (see module docstring)."""
    import open3d as o3d

    rng = np.random.default_rng(0)
    sq, cnt = 0.0, 0
    for (Va, Fa), (Vb, Fb) in (((V1, F1), (V2, F2)), ((V2, F2), (V1, F1))):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(Vb, np.float32)),
                            o3d.core.Tensor(np.asarray(Fb, np.uint32)))
        P = _samples(np.asarray(Va, float), np.asarray(Fa, np.int64), 2 * len(Va), rng)
        d = scene.compute_distance(o3d.core.Tensor(P.astype(np.float32))).numpy().astype(np.float64)
        sq, cnt = sq + float(np.sum(d ** 2)), cnt + d.size
    diag = float(np.linalg.norm(np.ptp(V1, axis=0)))
    return 100.0 * np.sqrt(sq / cnt) / diag


def _draco_points(V, F, qs):
    import DracoPy

    rows = []
    for q in qs:
        t = time.perf_counter()
        blob = DracoPy.encode(V, F, quantization_bits=q, compression_level=10)
        te = time.perf_counter() - t
        t = time.perf_counter()
        d = DracoPy.decode(blob)
        td = time.perf_counter() - t
        Vd, Fd = np.asarray(d.points, float), np.asarray(d.faces, np.int64)
        rows.append(dict(coder="Draco", setting=f"q{q}", bpv=8 * len(blob) / len(V),
                         err=surface_rms(V, F, Vd, Fd), enc=te, dec=td))
    return rows


def _our_points(V, F, grid, scratch):
    from spectral_relief import compression as C

    rows = []
    path = scratch / "bench.srz"
    n = len(V)
    for frac, bits in grid:
        k = max(1, int(round(frac * n)))
        t = time.perf_counter()
        rep = C.compress(V, F, path, k=k, bits=bits)
        te = time.perf_counter() - t
        t = time.perf_counter()
        d = C.decode_srz(path)
        td = time.perf_counter() - t
        exact = bool(np.array_equal(d.vertices, rep["reconstruction"]))
        rows.append(dict(coder="ours", setting=f"k={k} ({frac:g} n), bits {bits}", bpv=rep["bits_per_vertex"],
                         err=surface_rms(V, F, d.vertices, d.faces), enc=te, dec=td, exact=exact,
                         conn=8 * rep["connectivity_bytes"] / n, patches=rep["n_patches"]))
    return rows


def _front(rows):
    """Pareto front (error ascending, bpv descending) as arrays."""
    pts = sorted((r["err"], r["bpv"]) for r in rows)
    out = []
    for e, b in pts:
        if not out or b < out[-1][1]:
            out.append((e, b))
    return np.array(out)


def _bpv_at(front, e):
    """bpv of a front at error e (linear in log error); None outside its range."""
    if front.size == 0 or e < front[0, 0] or e > front[-1, 0]:
        return None
    return float(np.interp(np.log(e), np.log(front[:, 0]), front[:, 1]))


def _ratio(ours, draco):
    es = np.geomspace(*BAND, 25)
    r = [(e, _bpv_at(ours, e), _bpv_at(draco, e)) for e in es]
    r = [(e, a / b) for e, a, b in r if a is not None and b is not None]
    covered = (min(e for e, _ in r), max(e for e, _ in r)) if r else None
    return (max(x for _, x in r) if r else None), covered


def _cli_cost(mesh: Path, scratch: Path):
    """Wall time and peak RSS of `compress` then `decompress`, each in its own process.

    Peak RSS by ``/usr/bin/time -f %M`` (a small parent): the rusage of a
    child that Python spawns itself would count this process's own pages,
    because the child borrows them until it execs (vfork).
    """
    from spectral_relief.meshio.io import load

    n = load(mesh).n_vertices
    srz = scratch / (mesh.stem + ".srz")
    out = []
    for args in (["compress", str(mesh), "-o", str(srz), "-k", str(max(1, n // 10)), "--bits", "12", "--json"],
                 ["decompress", str(srz), "-o", str(scratch / (mesh.stem + "-back.ply")), "--json"]):
        with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
            t = time.perf_counter()
            p = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", rss.name, sys.executable, "-m",
                                "spectral_relief.cli.main", *args], capture_output=True, cwd=ROOT, text=True)
            wall = time.perf_counter() - t
            peak = int(rss.read().split()[-1]) / 2 ** 20  # KiB -> GiB
        if p.returncode != 0:
            out.append(dict(ok=False, wall=wall, rss=peak, msg=p.stderr.strip()[-200:]))
            break
        out.append(dict(ok=True, wall=wall, rss=peak, rep=json.loads(p.stdout)))
    return n, out


def cost_section(meshes: list, scratch: Path) -> str:
    """The `compress`-on-every-mesh table (markdown)."""
    cost = []
    for mesh in meshes:
        n, res = _cli_cost(mesh, scratch)
        c = res[0]
        if not c["ok"]:
            cost.append(f"| {mesh.name} | {n:,} | failed: {c['msg']} | {c['wall']:.2f} | {c['rss']:.2f} | - | - |")
            continue
        rep = c["rep"]
        dcol = (f"{res[1]['wall']:.2f} | {res[1]['rss']:.2f}" if len(res) > 1 and res[1]["ok"]
                else "failed | -")
        cost.append(f"| {mesh.name} | {n:,} | {rep['bits_per_vertex']:.2f} bpv, {100 * rep['rms_error']:.3f}% "
                    f"({rep['decoded_vertices']:,} decoded v, {rep['n_patches']} patches) | {c['wall']:.2f} | "
                    f"{c['rss']:.2f} | {dcol} |")
    return "\n".join([
        "### `compress` on every shared mesh\n",
        "`python -m spectral_relief.cli.main compress MESH -o X.srz -k n/10 --bits 12`, then "
        "`decompress X.srz -o back.ply`, each in its own process: wall time of the whole command "
        "(Python start, imports, loading and saving the mesh included) and the peak resident "
        "memory of that process (`/usr/bin/time -f %M`). Error: RMS vertex distance over the "
        "diagonal (each decoded vertex against the input vertex it came from).\n",
        "| mesh | vertices | result | compress wall (s) | compress peak (GiB) | decompress wall (s) | "
        "decompress peak (GiB) |",
        "|---|---:|---|---:|---:|---:|---:|", *cost, ""])


def ratio_section(results: dict) -> str:
    """Ratios of our bpv to Draco's at fixed errors (markdown)."""
    lines = []
    marks = (0.1, 0.2, 0.3, 0.5, 1.0)
    for name, rows in results.items():
        ours = _front([r for r in rows if r["coder"] == "ours"])
        dr = _front([r for r in rows if r["coder"] == "Draco"])
        ratio, cov = _ratio(ours, dr)
        cells = []
        for e in marks:
            a, b = _bpv_at(ours, e), _bpv_at(dr, e)
            cells.append("-" if a is None or b is None else f"{a:.2f} / {b:.2f} = {a / b:.2f}")
        es = np.geomspace(*BAND, 200)
        ok = [e for e in es if (_bpv_at(ours, e) is not None and _bpv_at(dr, e) is not None
                                and _bpv_at(ours, e) <= 0.6 * _bpv_at(dr, e))]
        ok_s = f"{min(ok):.2f}-{max(ok):.2f}%" if ok else "nowhere"
        cov_s = f"{cov[0]:.2f}-{cov[1]:.2f}%" if cov else "no overlap"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {'-' if ratio is None else f'{ratio:.2f}'} | "
                     f"{cov_s} | {ok_s} |")
    return "\n".join([
        "### Ratio to Draco\n",
        "Our bits per vertex / Draco's at equal error (each coder's Pareto front, linear "
        f"interpolation in log error; '-' where a front does not reach). The issue's target is "
        f"<= 0.6 over {BAND[0]}-{BAND[1]}% of the diagonal.\n",
        "| mesh | " + " | ".join(f"at {e:g}%" for e in marks) + " | max over the band | band covered "
        "by both | where <= 0.6 |",
        "|---|" + "---:|" * len(marks) + "---:|---|---|", *lines, ""])


def _plot(results):
    try:
        import matplotlib
    except ImportError:
        return "matplotlib is not installed (pip install matplotlib): no plot"
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.8))
    for ax, (name, rows) in zip(np.atleast_1d(axes), results.items()):
        for coder, style in (("ours", "o-"), ("Draco", "s--")):
            pts = [r for r in rows if r["coder"] == coder]
            f = _front(pts)
            ax.plot([r["err"] for r in pts], [r["bpv"] for r in pts], style[0], alpha=0.35,
                    color="C0" if coder == "ours" else "C1")
            ax.plot(f[:, 0], f[:, 1], style, color="C0" if coder == "ours" else "C1",
                    label=".srz (ours)" if coder == "ours" else "Draco cl10")
        ax.axvspan(*BAND, color="0.92", zorder=0)
        ax.set_xscale("log")
        ax.set_xlabel("RMS surface error (% of diagonal)")
        ax.set_title(name, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("whole file, bits per vertex")
    np.atleast_1d(axes)[0].legend()
    fig.tight_layout()
    PLOT.parent.mkdir(parents=True, exist_ok=True)
    tmp = PLOT.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, PLOT)
    return f"Plot: `docs/images/compression-rd.png`."


def run(scratch: Path, quick: bool) -> str:
    """Markdown section of the compression benchmark (see the module docstring)."""
    from spectral_relief.compression import faces_hash  # noqa: F401  (the checkout's package)

    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    grid = [(0.005, 8), (0.01, 9), (0.02, 10), (0.04, 10), (0.06, 11), (0.1, 11), (0.15, 12)]
    big_grid = [(0.001, 8), (0.002, 9), (0.005, 10), (0.01, 10), (0.02, 11)]
    qs = [3, 4, 5, 6, 7, 8, 9, 10]
    meshes = {"horse (48,485 v)": _meshes.shared("horse.ply"),
              "bunny (34,834 v used)": _meshes.shared("stanford-bunny.obj"),
              "homer (6,002 v)": _meshes.shared("homer.obj")}
    if not quick:
        meshes["bunny Loop x2 (~0.56M v)"] = _meshes.subdivided("stanford-bunny.obj", 500_000, scratch)
    else:
        grid, qs = grid[::3], qs[::3]
    results, rows_md = {}, []
    for name, path in meshes.items():
        V, F = _meshes.used_part(*_meshes.load_arrays(path))
        big = len(V) > 200_000
        rows = _draco_points(V, F, qs) + _our_points(V, F, big_grid if big else grid, scratch)
        results[f"{name}"] = rows
        print(f"bench compression: {name} done at {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    for name, rows in results.items():
        for r in rows:
            extra = (f"{r['conn']:.2f} | {r['patches']} | {'yes' if r['exact'] else 'NO'}"
                     if r["coder"] == "ours" else "- | - | -")
            rows_md.append(f"| {name} | {r['coder']} | {r['setting']} | {r['bpv']:.3f} | {r['err']:.4f} | "
                           f"{r['enc']:.2f} | {r['dec']:.3f} | {extra} |")
    (scratch / "compression-points.json").write_text(json.dumps(results))
    plot_line = _plot(results)
    cost_meshes = [m for m in sorted(_meshes.SHARED_MESHES.glob("*.*"))
                   if m.suffix.lower() in (".obj", ".ply", ".off", ".stl")]
    if not quick:
        cost_meshes.append(meshes["bunny Loop x2 (~0.56M v)"])
    cost = cost_section(cost_meshes, scratch)
    load1 = os.getloadavg()[0]
    out = ["## Compression: .srz against Draco (issue 18)\n",
           f"Machine: {machine_line()}. Written by `tools/bench compression` "
           f"(tools/benchmarks/compression.py). The machine was shared with other developers' "
           f"sessions (1-minute load average {load0:.1f} at the start, {load1:.1f} at the end, on 2 "
           "cores): wall times are inflated and noisy.\n",
           "Both coders on the same meshes in the same run (the unreferenced vertices of the bunny "
           "dropped first, for both). **bpv**: whole file (ours: header, Draco connectivity, "
           "coefficients; Draco: its .drc), bits over the vertex count. **Error**: RMS distance, "
           "both ways, from every vertex and two area-uniform samples per vertex of one surface "
           "to the nearest point of the other (exact point-to-triangle distance, open3d "
           "RaycastingScene), over the bounding-box diagonal, in %. Ours: `compress -k K --bits B` "
           "(patches of at most 300 vertices); Draco: DracoPy 2.2, compression level 10, position "
           "bits q. Encode and decode: call time in this process (ours: including Draco's "
           "connectivity coding and the patch eigenproblems, which the decoder solves again); "
           "exact: the decoded vertices equal the encoder's quantised reconstruction bit for bit.\n",
           ratio_section(results),
           plot_line + "\n",
           "### All points\n",
           "| mesh | coder | setting | bpv | error (% diag) | encode (s) | decode (s) | connectivity bpv | "
           "patches | exact |",
           "|---|---|---|---:|---:|---:|---:|---:|---:|---|", *rows_md, "",
           cost,
           f"Whole benchmark: {time.perf_counter() - t0:.0f} s.\n"]
    return "\n".join(out)
