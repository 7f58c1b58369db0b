#!/usr/bin/env python3
"""Quality of the high relief on every shared mesh, before and after: docs/quality.md.

Usage: tools/quality.py [--before PATH] [--out docs/quality.md] [MESH ...]

"Before" runs the package in the checkout at PATH (an earlier commit, e.g. a
``git worktree`` of the previous main) with its own defaults; "after" runs this
checkout with its defaults.  Both run ``relief MESH --width 120 --depth 8
--base 2`` seen from the front (the view of the issue's figures) through the
Python API in a fresh process, and every figure is then computed here, by the
same code, from what each version wrote (the relief surface, the printable
solid, the vertex map and the attenuation points):

- normal deviation: mean angle between input and relief vertex normals over
  the visible kept vertices (degrees);
- depth order kept: share of mesh edges whose depth order is unchanged;
- still visible: share of the input's visible vertices that a ray from the
  viewer still reaches on the relief; and the same share off the contour
  (vertices whose faces face both ways are seen edge-on);
- roughness gain: roughness of the relief's front envelope over roughness of
  the input's depth map, both on the grid the solid is built from (the
  pipeline's own figure, ``relief.quality.height_grid_figures``; RMS of map minus its Gaussian blur at 1 %
  of the width, over the depth range);
- dimple: worst attenuation point's sink against its input neighbourhood
  (depth minus the mean of its 2-ring, over the median edge length);
- needles: grid points of the solid more than 2 % of the depth above all 8
  neighbours.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MESHES = Path(os.environ.get("SPECTRAL_RELIEF_MESHES", ROOT.parent / "shared" / "meshes"))
sys.path.insert(0, str(ROOT))

DRIVER = r'''
import sys, numpy as np
import spectral_relief as sr
from spectral_relief.meshops.repairing import repair
from spectral_relief.relief import ReliefParams, high_relief
mesh, out = sys.argv[1], sys.argv[2]
V, F = repair(sr.load(mesh))[0]
r = high_relief(V, F, params=ReliefParams(width=120.0, depth=8.0, base=2.0, view="front"))
m = r.metrics
np.savez(out, V=np.asarray(V), F=np.asarray(F), S=r.surface.vertices, SF=r.surface.faces,
         SV=r.solid.vertices, SVF=r.solid.faces, vertex_map=r.vertex_map, visible=r.visible,
         att=r.attenuation.vertices, R=r.rotation, T=r.translation, scale=r.scale,
         viewpoint=np.asarray(m["viewpoint_frame"]) * r.scale)
'''


def run_version(package_root: Path, mesh: Path, out: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(package_root))
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(DRIVER)
    try:
        r = subprocess.run([sys.executable, f.name, str(mesh), str(out)], env=env,
                           capture_output=True, text=True, cwd=str(package_root))
    finally:
        os.unlink(f.name)
    if r.returncode != 0:
        raise RuntimeError(f"{package_root} on {mesh.name}: {r.stderr.strip().splitlines()[-1]}")


def node_heights(V, F, resolution=512):
    """The solid's top at its grid nodes (one ray per node: the top is a height field
    with a vertex per node, so this reads the heights the solid was built with)."""
    from spectral_relief.geometry.raycast import RayCaster

    lo, hi = V.min(0), V.max(0)
    ext = np.maximum(hi[:2] - lo[:2], 1e-12)
    px = float(ext.max() / (resolution - 1))
    W, H = int(np.ceil(ext[0] / px)) + 1, int(np.ceil(ext[1] / px)) + 1
    gx, gy = np.meshgrid(lo[0] + px * np.arange(W), lo[1] + px * (H - 1 - np.arange(H)))
    top = float(hi[2]) + 1.0 + float(np.linalg.norm(hi - lo))
    o = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, top)], 1)
    t, _ = RayCaster(V, F).cast(o, np.array([0.0, 0.0, -1.0]))
    mask = np.isfinite(t).reshape(H, W)
    return np.where(mask, top - t.reshape(H, W), 0.0), mask


def figures(d) -> dict:
    from spectral_relief.relief import metrics as M
    from spectral_relief.relief.attenuation import visible_vertices
    from spectral_relief.relief.quality import dimple_depths, height_grid_figures, needle_count
    from spectral_relief.meshops.topology import unique_edges

    V, F = d["V"], d["F"]
    Vin = (V - d["T"]) @ d["R"].T * float(d["scale"])
    S, SF, vm, vis = d["S"], d["SF"], d["vertex_map"], d["visible"]
    kept = vm >= 0
    X = np.full_like(Vin, np.nan)
    X[kept] = S[vm[kept]]
    used = np.zeros(len(V), bool)
    used[F.reshape(-1)] = True
    Fk = F[kept[F].all(axis=1)]  # faces whose corners all survive the clip
    N_in = M.vertex_normals(Vin, F)
    Xn = np.where(np.isnan(X), 0.0, X)
    N_out = M.vertex_normals(Xn, Fk)
    nd = M.normal_deviation(N_in, N_out, kept & vis & used)["mean_deg"]
    E = unique_edges(F)
    order = M.depth_order_preserved(E, Vin[:, 2], Xn[:, 2], kept)
    seen = visible_vertices(S, SF, d["viewpoint"])
    idx = vm[vis & kept]
    still = float(np.count_nonzero(seen[idx])) / max(int(vis.sum()), 1)
    # Off the contour (spectral_relief.relief.report.contour_vertices, here on the
    # undeformed input seen from the viewpoint): the contour is seen edge-on.
    from spectral_relief.relief.report import contour_vertices

    off = vis & ~contour_vertices(Vin, F, d["viewpoint"])
    seen_v = np.zeros(len(V), bool)
    seen_v[np.flatnonzero(vis & kept)] = seen[idx]
    still_off = float(np.count_nonzero(seen_v & off)) / max(int(off.sum()), 1)
    h = float(np.median(np.linalg.norm(Vin[E[:, 0]] - Vin[E[:, 1]], axis=1)))
    att = d["att"]
    att = att[kept[att]]
    sink = dimple_depths(Vin[:, 2], F, att, h) - dimple_depths(Xn[:, 2], F, att, h)
    hs, ms = node_heights(d["SV"], d["SVF"])
    top = ms & (hs > hs.min() + 1e-9)  # the relief on the plate
    # Roughness gain as the pipeline reports it (relief --json, the test's figure):
    # the relief surface's front envelope against the input's depth map, both on
    # the solid's median grid (spectral_relief.geometry.solid.front_height_grid).
    rg = height_grid_figures(S, SF, Vin, F)["roughness_gain"]
    return {"normal deviation (deg)": nd, "depth order kept": order, "still visible": still,
            "still visible off the contour": still_off, "roughness gain": rg, "worst dimple (edges)": float(sink.max()) if sink.size else 0.0,
            "needles": needle_count(hs - hs.min(), top)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*")
    ap.add_argument("--before", type=Path, required=True, help="checkout of the earlier version")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "quality.md")
    args = ap.parse_args()
    names = args.meshes or sorted(p.name for p in MESHES.iterdir() if p.suffix in (".obj", ".ply"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            res = {}
            for label, root in (("before", args.before), ("after", ROOT)):
                out = Path(tmp) / f"{label}-{name}.npz"
                try:
                    run_version(root, MESHES / name, out)
                    res[label] = figures(np.load(out))
                except RuntimeError as exc:
                    res[label] = {"error": str(exc)}
            rows.append((name, res))
            print(name, res, file=sys.stderr, flush=True)
    keys = ["normal deviation (deg)", "depth order kept", "still visible",
            "still visible off the contour", "roughness gain",
            "worst dimple (edges)", "needles"]
    better_low = {"normal deviation (deg)", "roughness gain", "worst dimple (edges)", "needles"}
    lines = ["| mesh | figure | before | after | |", "|---|---|---:|---:|---|"]
    for name, res in rows:
        if "error" in res.get("before", {}) or "error" in res.get("after", {}):
            lines.append(f"| {name} | error | {res['before'].get('error', '')} | "
                         f"{res['after'].get('error', '')} | |")
            continue
        for k in keys:
            b, a = res["before"][k], res["after"][k]
            ok = (a <= b + 1e-9) if k in better_low else (a >= b - 1e-9)
            fmt = (lambda v: f"{v:d}") if k == "needles" else (lambda v: f"{v:.3g}")
            lines.append(f"| {name} | {k} | {fmt(b)} | {fmt(a)} | {'' if ok else 'worse'} |")
    args.out.with_suffix(".table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
