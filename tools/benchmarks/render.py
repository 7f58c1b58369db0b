"""Rendering benchmark: the ray-cast renderer against the Filament path, same run.

For each mesh, one fresh Python process loads it and renders 1200 x 900
images under ``raking:25``: the ray-cast renderer's first image (Embree scene
and normals built), then warm images without and with 16 ambient-occlusion
samples per pixel (median of 3 and of 2); then the previous default, open3d's
Filament rasteriser in its worker process with lighting baked per vertex
(first image including the worker's start, then the median of 3 warm
images).  A second table measures shadow edges: the sphere on a 24 x 12
ground grid against the same scene midpoint-subdivided twice, as the mean
shift of the cast shadow's outline in pixels.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))

SIZE = (1200, 900)

_CHILD = r"""
import json, statistics, sys, time
sys.path.insert(0, {root!r})
import numpy as np
from spectral_relief import render as R
from spectral_relief.testing import sphere_on_ground
name, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
if name == "sphere":
    V, F, _ = sphere_on_ground(24, 12)
else:
    from spectral_relief.meshio.io import load
    m = load(name); V, F = np.asarray(m.V), np.asarray(m.F)
out = {{"n": int(len(V)), "m": int(len(F))}}
def timed(f):
    t = time.perf_counter(); f(); return time.perf_counter() - t
r = R.Renderer()
kw = dict(size=(w, h), light="raking:25")
out["rc_first"] = timed(lambda: r.render_mesh(V, F, **kw))
out["rc_warm"] = statistics.median(timed(lambda: r.render_mesh(V, F, **kw)) for _ in range(3))
out["rc_ao16"] = statistics.median(timed(lambda: r.render_mesh(V, F, ao_samples=16, **kw))
                                   for _ in range(2))
r.close()
try:
    fr = R.FilamentRenderer()
    out["fil_first"] = timed(lambda: fr.render_mesh(V, F, **kw))
    out["fil_warm"] = statistics.median(timed(lambda: fr.render_mesh(V, F, **kw)) for _ in range(3))
    fr.close()
except Exception as exc:
    out["fil_error"] = " ".join(str(exc).split())[:120]
print(json.dumps(out))
"""

_SHADOW = r"""
import json, sys
sys.path.insert(0, {root!r})
from spectral_relief import render as R
from spectral_relief.geometry.camera import fit_camera
from spectral_relief.testing import (ground_region, midpoint_subdivide, shadow_outline_shift,
                                     sphere_on_ground)
w, h = int(sys.argv[1]), int(sys.argv[2])
V, F, ng = sphere_on_ground(24, 12)
Vs, Fs = midpoint_subdivide(V, F, 2)
cam = fit_camera(V, size=(w, h))
region = ground_region(V, F, ng, cam)
out = {{}}
r = R.Renderer()
out["raycast"] = shadow_outline_shift(r.render_mesh(V, F, camera=cam, light="raking:25"),
                                      r.render_mesh(Vs, Fs, camera=cam, light="raking:25"), region)
try:
    with R.FilamentRenderer() as fr:
        out["filament"] = shadow_outline_shift(
            fr.render_mesh(V, F, camera=cam, light="raking:25"),
            fr.render_mesh(Vs, Fs, camera=cam, light="raking:25"), region)
except Exception as exc:
    out["filament_error"] = " ".join(str(exc).split())[:120]
print(json.dumps(out))
"""


def _run(code: str, *args) -> dict:
    res = subprocess.run([sys.executable, "-c", code.format(root=str(ROOT)), *map(str, args)],
                         capture_output=True, text=True, timeout=3600)
    if res.returncode != 0:
        raise RuntimeError(res.stderr[-2000:])
    return json.loads(res.stdout.strip().splitlines()[-1])


def _cases(scratch: Path, quick: bool) -> list[tuple[str, str]]:
    cases = [("sphere", "sphere on a 24 x 12 ground (issue's shadow scene)"),
             (str(ROOT / "data" / "scene.ply"), "data/scene.ply (demo scene)")]
    if quick:
        return cases
    from _meshes import SHARED_MESHES, subdivided

    bunny = Path(SHARED_MESHES) / "stanford-bunny.obj"
    if bunny.is_file():
        cases.append((str(bunny), "stanford-bunny"))
        cases.append((str(subdivided("stanford-bunny.obj", 2_200_000, scratch)),
                      "bunny, Loop-subdivided (2.2M)"))
    return cases


def run(scratch: Path, quick: bool) -> str:
    size = (400, 300) if quick else SIZE
    load0 = os.getloadavg()[1]
    rows = []
    for name, label in _cases(scratch, quick):
        r = _run(_CHILD, name, *size)
        fil = (f"{r['fil_first']:.2f} | {r['fil_warm']:.3f}" if "fil_first" in r
               else f"unavailable ({r.get('fil_error', '?')}) | -")
        rows.append(f"| {label} | {r['n']} / {r['m']} | {r['rc_first']:.2f} | {r['rc_warm']:.3f} | "
                    f"{r['rc_ao16']:.2f} | {fil} |")
    sh = _run(_SHADOW, *size)
    load1 = os.getloadavg()[1]
    fil_sh = f"{sh['filament']:.2f}" if "filament" in sh else f"unavailable ({sh.get('filament_error')})"
    try:
        from importlib.machinery import SourceFileLoader

        machine = SourceFileLoader("_bench_runner", str(ROOT / "tools" / "bench")).load_module().machine_line()
    except Exception:  # noqa: BLE001 - run outside tools/bench
        machine = f"{os.cpu_count()} cores"
    return "\n".join([
        "## Rendering: ray cast (CPU, Embree) against Filament (Mesa lavapipe)",
        "",
        f"Machine: {machine}. **Measured while other sessions shared the machine** (5-minute load "
        f"average {load0:.1f} at the start, {load1:.1f} at the end, on {os.cpu_count()} cores): "
        "absolute times are pessimistic and noisy; compare columns within a row.",
        f"Image {size[0]}x{size[1]}, light raking:25, view z, orthographic. One fresh Python process "
        "per mesh, mesh loaded before timing. Ray cast: first image includes building the Embree "
        "scene and normals; warm = scene cached, median of 3 (no AO) or 2 (16 AO samples per "
        "pixel); anti-aliasing by 3 x 3 rays on edge pixels. Filament: the previous default, "
        "lighting and ray-cast shadows per vertex, rasterised in the worker process; first image "
        "includes the worker's start.",
        "",
        "| mesh | vertices / faces | ray cast first image, s | ray cast warm, s | ray cast + AO 16, s "
        "| Filament first image, s | Filament warm, s |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Shadow edges: the sphere on a 24 x 12 ground grid against the same scene midpoint-"
        "subdivided twice (same surface), mean shift of the cast shadow's outline on the ground, "
        "in pixels (`testing.shadow_outline_shift`):",
        "",
        "| renderer | outline shift, px |",
        "|---|---|",
        f"| ray cast (per-pixel shadow rays) | {sh['raycast']:.2f} |",
        f"| Filament path (shadow per vertex, interpolated) | {fil_sh} |",
        "",
    ])
