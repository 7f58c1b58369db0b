"""Rendering benchmark: the cost of 20 images in one process against 1.

The renderer (a worker process holding open3d's Filament engine) starts once;
the target is that 20 images cost less than 3x one image, start included.
Each measurement runs in a fresh Python process so that the start-up is
counted honestly.  Mesh: a 160 x 120 heightfield-like grid (19k vertices) and
the bunny when ../shared/meshes is present.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
sys.path.insert(0, {root!r})
from spectral_relief import render as R
name, count, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
if name == "grid":
    nx, ny = 160, 120
    xs, ys = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 0.75, ny), indexing="ij")
    V = np.stack([xs.ravel(), ys.ravel(), 0.05 * np.sin(9 * xs.ravel()) * np.cos(7 * ys.ravel())], 1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
else:
    from spectral_relief.io import load
    m = load(name); V, F = m.V, m.F
t_load = time.perf_counter()
r = R.Renderer()
lights = ["raking:25", "raking:40:45", "studio", "headlight"]
views = ["z", "iso", (0.4, 0.3, 1.0), "x", "-z"]
times = []
for i in range(count):
    t = time.perf_counter()
    img = r.render_mesh(V, F, size=(w, h), view=views[i % len(views)], light=lights[i % len(lights)])
    times.append(time.perf_counter() - t)
r.close()
t1 = time.perf_counter()
print(json.dumps({{"total": t1 - t0, "load": t_load - t0, "images": times, "n": int(len(V)),
                  "m": int(len(F)), "starts": r.stats["starts"]}}))
"""


def _run(name: str, count: int, size) -> dict:
    code = _CHILD.format(root=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code, name, str(count), str(size[0]), str(size[1])],
                         capture_output=True, text=True, timeout=1800, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(scratch: Path, quick: bool) -> str:
    cases = [("grid", "grid 160x120 (19k vertices)")]
    bunny = ROOT.parent / "shared" / "meshes" / "stanford-bunny.obj"
    if bunny.is_file() and not quick:
        cases.append((str(bunny), "stanford-bunny"))
    size = (400, 300) if quick else (800, 600)
    rows = []
    for name, label in cases:
        one = _run(name, 1, size)
        many = _run(name, 20 if not quick else 5, size)
        n_many = len(many["images"])
        ratio = many["total"] / one["total"]
        first = many["images"][0]
        rest = sum(many["images"][1:]) / max(n_many - 1, 1)
        rows.append(f"| {label} | {one['n']} / {one['m']} | {size[0]}x{size[1]} | "
                    f"{one['total']:.2f} | {many['total']:.2f} ({n_many} images) | {ratio:.2f} | "
                    f"{first:.2f} | {rest:.3f} | {'yes' if ratio < 3 else 'no'} |")
    try:
        from importlib.machinery import SourceFileLoader

        machine = SourceFileLoader("_bench_runner", str(ROOT / "tools" / "bench")).load_module().machine_line()
    except Exception:  # noqa: BLE001 - run outside tools/bench
        machine = f"{os.cpu_count()} cores"
    return "\n".join([
        "## Rendering (open3d offscreen, headless)",
        "",
        f"Machine: {machine}. Measured while other sessions shared the machine.",
        "Each column is one fresh Python process: imports, mesh set-up, renderer start "
        "(worker process with open3d's Filament on Mesa lavapipe), the images, shutdown. "
        "Views and lights vary between images (raking shadows are ray-cast per vertex).",
        "",
        "| mesh | vertices / faces | image | 1 image, s | 20 images, s | ratio | "
        "first image (incl. start), s | each later image, s | < 3x |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ])
