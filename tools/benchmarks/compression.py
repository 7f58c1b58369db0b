"""Rate-distortion and speed of the .srz coder against Draco, and its cost on every shared mesh.

1. On the horse, the bunny, homer, a ~0.56M-vertex Loop-subdivided bunny and
   a ~2.2M-vertex midpoint-subdivided bunny (both made in the scratch
   folder): whole-file bits per vertex against the RMS surface error, for our
   coder over a grid of (k, bits, patch size) and for Draco (DracoPy,
   compression level 10) over its position quantisation bits, in the same
   run, measured the same way; a plot with a time panel
   (docs/images/compression-rd.png).
2. Speed (issue 27): for our points in 0.1-1% error, the ``compress`` and
   ``decompress`` commands' wall time less the bare start-up of
   ``decompress --help`` (measured just before), beside Draco in-process at
   its setting of nearest error, timed right after: interleaved, same load.
3. ``compress`` and ``decompress`` (the CLI, each in its own process) on every
   mesh in the shared folder: wall time and peak RSS.

Error: points = the vertices plus area-uniform random samples (two per
vertex) of one surface; the distance of each to the nearest point of the
other surface (exact point-to-triangle, open3d's RaycastingScene); both
directions pooled; RMS over the bounding-box diagonal of the input.
"""

from __future__ import annotations

import json
import os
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
BAND = (0.1, 1.0)  # % of the diagonal: the useful error range of issue 27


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
                         err=surface_rms(V, F, Vd, Fd), enc=te, dec=td, load=os.getloadavg()[0]))
    return rows


def _our_points(V, F, grid, scratch):
    from spectral_relief import compression as C

    rows = []
    path = scratch / "bench.srz"
    n = len(V)
    for frac, bits, ps in grid:
        k = max(1, int(round(frac * n)))
        t = time.perf_counter()
        rep = C.compress(V, F, path, k=k, bits=bits, patch_size=ps)
        te = time.perf_counter() - t
        t = time.perf_counter()
        d = C.decode_srz(path)
        td = time.perf_counter() - t
        exact = bool(np.array_equal(d.vertices, rep["reconstruction"]))
        rows.append(dict(coder="ours", setting=f"k={k} ({frac:g} n), bits {bits}, patch {ps}",
                         args=["-k", str(k), "--bits", str(bits), "--patch-size", str(ps)],
                         bpv=rep["bits_per_vertex"], err=surface_rms(V, F, d.vertices, d.faces), enc=te,
                         dec=td, exact=exact, conn=8 * rep["connectivity_bytes"] / n, patches=rep["n_patches"],
                         load=os.getloadavg()[0]))
    return rows


def midpoint_subdivided(name: str, iterations: int, scratch: Path) -> Path:
    """A shared mesh, its unreferenced vertices dropped, midpoint-subdivided (cached, binary PLY)."""
    import pymeshlab

    out = Path(scratch) / f"{Path(name).stem}-mid{iterations}.ply"
    if out.is_file():
        return out
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(_meshes.shared(name)))
    ms.apply_filter("meshing_remove_unreferenced_vertices")
    ms.apply_filter("meshing_surface_subdivision_midpoint", iterations=iterations,
                    threshold=pymeshlab.PercentageValue(0.0))
    tmp = out.with_name(out.stem + f".{os.getpid()}.tmp.ply")
    ms.save_current_mesh(str(tmp), binary=True, save_vertex_normal=False, save_vertex_color=False,
                         save_face_color=False)
    os.replace(tmp, out)
    return out


def _cli(args, cwd=ROOT):
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "spectral_relief.cli.main", *args], capture_output=True,
                       cwd=cwd, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{args[0]} failed: {p.stderr.strip()[-300:]}")
    return time.perf_counter() - t


def _speed(V, F, rows, mesh_file: Path, scratch: Path, qs):
    """Commands' time (less start-up) for our front's points in the band, Draco beside each."""
    import DracoPy

    ours = sorted((r for r in rows if r["coder"] == "ours" and BAND[0] <= r["err"] <= BAND[1]),
                  key=lambda r: r["err"])
    front = {tuple(x) for x in _front(ours)} if ours else set()
    draco = [r for r in rows if r["coder"] == "Draco"]
    out = []
    for r in ours:
        if (r["err"], r["bpv"]) not in front:
            continue
        srz, back = scratch / "speed.srz", scratch / "speed-back.ply"
        start = _cli(["decompress", "--help"])
        enc = _cli(["compress", str(mesh_file), "-o", str(srz), *r["args"]]) - start
        dec = _cli(["decompress", str(srz), "-o", str(back)]) - start
        whole = dec + start
        d = min(draco, key=lambda x: abs(np.log(x["err"] / r["err"])))
        q = int(d["setting"][1:])
        t = time.perf_counter()
        blob = DracoPy.encode(V, F, quantization_bits=q, compression_level=10)
        de = time.perf_counter() - t
        t = time.perf_counter()
        DracoPy.decode(blob)
        dd = time.perf_counter() - t
        out.append(dict(setting=r["setting"], err=r["err"], bpv=r["bpv"], enc=enc, dec=dec, whole=whole,
                        start=start, q=q, derr=d["err"], dbpv=d["bpv"], denc=de, ddec=dd,
                        load=os.getloadavg()[0]))
    return out


def speed_section(speeds: dict) -> str:
    """The issue-27 speed table (markdown)."""
    lines = []
    for name, rows in speeds.items():
        for s in rows:
            lines.append(f"| {name} | {s['setting']} | {s['err']:.3f} / {s['bpv']:.2f} | {s['enc']:.2f} / "
                         f"{s['dec']:.2f} ({s['whole']:.2f}) | q{s['q']}: {s['derr']:.3f} / {s['dbpv']:.2f} | "
                         f"{s['denc']:.2f} / {s['ddec']:.2f} | {s['enc'] / s['denc']:.1f} / "
                         f"{s['dec'] / s['ddec']:.1f} | {s['load']:.1f} |")
    return "\n".join([
        "### Speed beside Draco (issue 27)\n",
        "Ours: the `compress` and `decompress` commands' wall time (reading the mesh or the file, "
        "coding, writing) less the bare start-up of `decompress --help` (in brackets: the whole "
        "`decompress` wall time, start-up included), for every point of our front between "
        f"{BAND[0]} and {BAND[1]}% error. Draco: DracoPy in this process at the setting of nearest "
        "error, timed right after ours (interleaved, same load). Targets: decode <= 2x Draco, "
        "encode <= 3x at scan sizes; the horse's whole `decompress` <= 1 s.\n",
        "| mesh | ours: setting | error % / bpv | encode / decode s (decompress wall) | Draco: error % / "
        "bpv | Draco encode / decode s | ratio encode / decode | load |",
        "|---|---|---|---:|---|---:|---:|---:|", *lines, ""])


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


def _band_max(ours, draco, lo, hi):
    """Largest ratio of our bpv to Draco's at equal error over [lo, hi], and the part covered."""
    r = [(e, _bpv_at(ours, e), _bpv_at(draco, e)) for e in np.geomspace(lo, hi, 40)]
    r = [(e, a / b) for e, a, b in r if a is not None and b is not None]
    if not r:
        return None, None
    return max(x for _, x in r), (min(e for e, _ in r), max(e for e, _ in r))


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


def valence_section(meshes: list) -> str:
    """Draco's connectivity bits beside the valence entropy, on every mesh (markdown).

    The order-0 entropy of the vertex valences is what a Touma-Gotsman coder
    spends on a closed manifold mesh before its split codes and before any
    context modelling (which takes it lower): a first measure of where such
    a coder would pay.  Draco's bits: its whole blob with 1-bit positions,
    as ``.srz`` embeds it.
    """
    import DracoPy

    from spectral_relief.compression.connectivity import LEVEL
    from spectral_relief.meshops.topology import edge_face_counts

    lines = []
    for path in meshes:
        V, F = _meshes.used_part(*_meshes.load_arrays(path))
        n = len(V)
        blob = DracoPy.encode(V, F, quantization_bits=1, compression_level=LEVEL)
        E, count = edge_face_counts(F)
        p = np.bincount(np.bincount(E.ravel(), minlength=n)) / n
        p = p[p > 0]
        H = float(-(p * np.log2(p)).sum())
        lines.append(f"| {Path(path).name} | {n:,} | {8 * len(blob) / n:.2f} | {H:.2f} | "
                     f"{H / (8 * len(blob) / n):.2f} | {int((count != 2).sum()):,} |")
    return "\n".join([
        "### Connectivity: Draco's bits and the valence entropy\n",
        "Draco: the Edgebreaker blob with 1-bit positions that `.srz` embeds (compression level "
        "7, Draco's standard Edgebreaker; bits per vertex). "
        "Valence entropy: order-0 entropy of the vertex valences, bits per vertex: what a "
        "valence-driven (Touma-Gotsman) coder spends on a closed manifold mesh before split "
        "codes and context modelling. No such coder is in `.srz` yet.\n",
        "| mesh | vertices | Draco bpv | valence entropy bpv | ratio | boundary or non-manifold edges |",
        "|---|---:|---:|---:|---:|---:|", *lines, ""])


TARGETS = ((0.1, 0.4, 0.6), (0.4, 1.0, 0.8))  # issue 27: (from %, to %, largest ratio)


def ratio_section(results: dict) -> str:
    """Ratios of our bpv to Draco's at fixed errors, and the issue's bands (markdown)."""
    lines = []
    marks = (0.1, 0.2, 0.3, 0.5, 1.0)
    for name, rows in results.items():
        ours = _front([r for r in rows if r["coder"] == "ours"])
        dr = _front([r for r in rows if r["coder"] == "Draco"])
        cells = []
        for e in marks:
            a, b = _bpv_at(ours, e), _bpv_at(dr, e)
            cells.append("-" if a is None or b is None else f"{a:.2f} / {b:.2f} = {a / b:.2f}")
        for lo, hi, target in TARGETS:
            worst, cov = _band_max(ours, dr, lo, hi)
            if worst is None:
                cells.append("no overlap")
            else:
                ok = "yes" if worst <= target else "no"
                cells.append(f"{worst:.2f} ({ok}; {cov[0]:.2f}-{cov[1]:.2f}%)")
        conn = [r["conn"] for r in rows if r["coder"] == "ours"]
        cells.append(f"{conn[0]:.2f}" if conn else "-")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join([
        "### Size against Draco at equal error\n",
        "Our bits per vertex / Draco's at equal error (each coder's Pareto front over all its "
        "settings, linear interpolation in log error; '-' where a front does not reach). Issue 27's "
        "targets: <= 0.6 over 0.1-0.4% of the diagonal and <= 0.8 over 0.4-1%; a band cell gives "
        "the largest ratio in it, whether it meets the target, and the part of the band both "
        "fronts cover. Connectivity: the embedded Draco Edgebreaker blob (1-bit positions), bits "
        "per vertex.\n",
        "| mesh | " + " | ".join(f"at {e:g}%" for e in marks) + " | max 0.1-0.4% (<= 0.6) | "
        "max 0.4-1% (<= 0.8) | connectivity bpv |",
        "|---|" + "---:|" * len(marks) + "---|---|---:|", *lines, ""])


def _plot(results, speeds):
    try:
        import matplotlib
    except ImportError:
        return "matplotlib is not installed (pip install matplotlib): no plot"
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = len(results)
    fig, axes = plt.subplots(2, cols, figsize=(3.9 * cols, 7.0), squeeze=False)
    for j, (name, rows) in enumerate(results.items()):
        ax, at = axes[0, j], axes[1, j]
        for coder, style, color in (("ours", "o-", "C0"), ("Draco", "s--", "C1")):
            pts = [r for r in rows if r["coder"] == coder]
            f = _front(pts)
            label = ".srz (ours)" if coder == "ours" else "Draco cl10"
            ax.plot([r["err"] for r in pts], [r["bpv"] for r in pts], style[0], alpha=0.3, color=color)
            ax.plot(f[:, 0], f[:, 1], style, color=color, label=label)
            if coder == "Draco":
                at.plot([r["err"] for r in pts], [r["dec"] for r in pts], "s--", color=color,
                        label="Draco decode")
                at.plot([r["err"] for r in pts], [r["enc"] for r in pts], "^:", color=color,
                        label="Draco encode")
        sp = speeds.get(name, [])
        if sp:
            at.plot([s["err"] for s in sp], [s["dec"] for s in sp], "o-", color="C0",
                    label="ours: decompress")
            at.plot([s["err"] for s in sp], [s["enc"] for s in sp], "^:", color="C0",
                    label="ours: compress")
        for a in (ax, at):
            a.axvspan(*BAND, color="0.92", zorder=0)
            a.set_xscale("log")
            a.grid(True, which="both", alpha=0.3)
        at.set_yscale("log")
        at.set_xlabel("RMS surface error (% of diagonal)")
        ax.set_title(name, fontsize=10)
    axes[0, 0].set_ylabel("whole file, bits per vertex")
    axes[1, 0].set_ylabel("seconds (ours: command less start-up)")
    axes[0, 0].legend()
    axes[1, 0].legend(fontsize=7)
    fig.tight_layout()
    PLOT.parent.mkdir(parents=True, exist_ok=True)
    tmp = PLOT.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    os.replace(tmp, PLOT)
    return "Plot: `docs/images/compression-rd.png` (top: size against error; bottom: time against error)."


# Eigenbasis points (patches of 300 and 1000) and points where every patch
# keeps only its DC term (small patches: no eigensolve, the fast decode);
# k / n < 3 / patch size keeps a patch of the mean size (patch / 2) at one
# coefficient.
SMALL_GRID = [(0.005, 8, 300), (0.01, 9, 300), (0.02, 10, 300), (0.04, 10, 300), (0.06, 11, 300),
              (0.1, 11, 300), (0.15, 12, 300), (0.01, 9, 1000), (0.02, 10, 1000), (0.04, 11, 1000),
              (0.08, 11, 1000), (0.005, 8, 256), (0.01, 9, 128), (0.02, 9, 64), (0.04, 10, 32)]
# Homer (6k vertices) has few patches of 300: bigger ones code it better and stay cheap.
HOMER_GRID = SMALL_GRID + [(0.02, 10, 2000), (0.04, 11, 2000), (0.08, 12, 2000)]
# Scan sizes: DC-only points, the patch size setting the error.
BIG_GRID = [(0.0003, 7, 4096), (0.0005, 7, 2000), (0.0005, 8, 1000), (0.001, 8, 300),
            (0.005, 10, 300), (0.005, 10, 150), (0.01, 10, 64)]
HUGE_GRID = [(0.0003, 7, 4096), (0.0005, 8, 2000), (0.0005, 8, 1000), (0.001, 9, 300),
             (0.005, 10, 150)]


def run(scratch: Path, quick: bool) -> str:
    """Markdown section of the compression benchmark (see the module docstring)."""
    from spectral_relief.compression import faces_hash  # noqa: F401  (the checkout's package)
    from spectral_relief.mesh import Mesh
    from spectral_relief.meshio.io import save

    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    qs = [3, 4, 5, 6, 7, 8, 9, 10]
    meshes = {"horse (48,485 v)": (_meshes.shared("horse.ply"), SMALL_GRID, qs),
              "bunny (34,834 v used)": (_meshes.shared("stanford-bunny.obj"), SMALL_GRID, qs),
              "homer (6,002 v)": (_meshes.shared("homer.obj"), HOMER_GRID, qs)}
    if not quick:
        meshes["bunny Loop x2 (~0.56M v)"] = (_meshes.subdivided("stanford-bunny.obj", 500_000, scratch),
                                              BIG_GRID, qs)
        meshes["bunny midpoint x3 (~2.2M v)"] = (midpoint_subdivided("stanford-bunny.obj", 3, scratch),
                                                 HUGE_GRID, qs[1:6])
    else:
        meshes = {k: (p, g[::3], q[::3]) for k, (p, g, q) in meshes.items()}
    results, speeds, rows_md = {}, {}, []
    for name, (path, grid, mqs) in meshes.items():
        V, F = _meshes.used_part(*_meshes.load_arrays(path))
        used = scratch / f"used-{Path(path).stem}.ply"  # what the commands read: the same arrays
        save(Mesh(V, F), used)
        rows = _draco_points(V, F, mqs) + _our_points(V, F, grid, scratch)
        results[name] = rows
        speeds[name] = _speed(V, F, rows, used, scratch, mqs)
        print(f"bench compression: {name} done at {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    for name, rows in results.items():
        for r in rows:
            extra = (f"{r['conn']:.2f} | {r['patches']} | {'yes' if r['exact'] else 'NO'}"
                     if r["coder"] == "ours" else "- | - | -")
            rows_md.append(f"| {name} | {r['coder']} | {r['setting']} | {r['bpv']:.3f} | {r['err']:.4f} | "
                           f"{r['enc']:.2f} | {r['dec']:.3f} | {extra} | {r['load']:.1f} |")
    (scratch / "compression-points.json").write_text(json.dumps({"points": results, "speed": speeds}))
    plot_line = _plot(results, speeds)
    cost_meshes = [m for m in sorted(_meshes.SHARED_MESHES.glob("*.*"))
                   if m.suffix.lower() in (".obj", ".ply", ".off", ".stl")]
    if not quick:
        cost_meshes.append(meshes["bunny Loop x2 (~0.56M v)"][0])
    cost = cost_section(cost_meshes, scratch)
    valence = valence_section(cost_meshes)
    load1 = os.getloadavg()[0]
    out = ["## Compression: .srz against Draco (issues 18, 27)\n",
           f"Machine: {machine_line()}. Written by `tools/bench compression` "
           f"(tools/benchmarks/compression.py). The machine was shared with other developers' "
           f"sessions (1-minute load average {load0:.1f} at the start, {load1:.1f} at the end, on 2 "
           "cores): wall times are inflated and noisy, ours and Draco's alike.\n",
           "Both coders on the same meshes in the same run (the unreferenced vertices of the bunny "
           "dropped first, for both). **bpv**: whole file (ours: header, Draco connectivity, "
           "coefficients; Draco: its .drc), bits over the vertex count. **Error**: RMS distance, "
           "both ways, from every vertex and two area-uniform samples per vertex of one surface "
           "to the nearest point of the other (exact point-to-triangle distance, open3d "
           "RaycastingScene), over the bounding-box diagonal, in %. Ours: `compress -k K --bits B "
           "--patch-size S` (.srz format 4; its connectivity is a Draco level-7 blob); Draco: "
           "DracoPy, compression level 10 (its smallest files), position bits q. Encode and "
           "decode in the table of all points: call time in this process (ours: Draco's "
           "connectivity coding, the partition and the patch eigenproblems included); exact: the "
           "decoded vertices equal the encoder's quantised reconstruction bit for bit.\n",
           ratio_section(results),
           speed_section(speeds),
           "Where the time goes: docs/benchmarks/compression_profile.md (`tools/bench compression_profile`).\n",
           plot_line + "\n",
           "### All points\n",
           "| mesh | coder | setting | bpv | error (% diag) | encode (s) | decode (s) | connectivity bpv | "
           "patches | exact | load |",
           "|---|---|---|---:|---:|---:|---:|---:|---:|---|---:|", *rows_md, "",
           cost,
           valence,
           f"Whole benchmark: {time.perf_counter() - t0:.0f} s.\n"]
    return "\n".join(out)
