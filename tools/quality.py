#!/usr/bin/env python3
"""The high relief against the bas relief on every shared scan, judged from the files.

Usage: tools/quality.py [--out docs/quality.md] [--views front,auto]
                        [--methods default,seed:front] [--sheets DIR] [MESH ...]

For each scan of ``../shared/meshes`` and each view, the commands a user runs
write the solids:

    spectral-relief relief MESH -o high.stl --width 120 --depth 8 --base 2 --view V [--method M]
    spectral-relief basrelief MESH -o bas.stl --width 120 --height 5 --base 2 --view V

and ``../shared/tools/reliefcheck.py`` (which imports nothing of this package)
scores each solid against the input: appearance (SSIM of Lambertian shading
under three lights), appearance from a view turned 30 degrees about the
vertical (``--tilt 30``: what a viewer walking past sees), roughness gain,
steps gain, needles.  The table goes between the ``quality-table`` markers of
``--out``; the issue's criteria are checked per row (appearance >= the bas
relief's, roughness and steps gain <= 1.5, needles <= the input's + 1).
Beside reliefcheck's appearance, the table gives the one both commands' JSONs
report (``fidelity``, spectral_relief.relief.fidelity): reliefcheck's
definitions with the relief's box registered to within a pixel, and the
criteria with it ("criteria, registered").

``--sheets DIR`` also writes one picture per scan (the first view, the first method): input | high relief | bas
relief under the same raking light, and the high relief seen 30 degrees off
its axis, rendered by this package's ray caster from the same files.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
MESHES = Path(os.environ.get("SPECTRAL_RELIEF_MESHES", SHARED / "meshes"))
CHECK = SHARED / "tools" / "reliefcheck.py"
WIDTH, DEPTH, BAS_HEIGHT, BASE = 120, 8, 5, 2
START, END = "<!-- quality-table -->", "<!-- /quality-table -->"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "spectral_relief.cli.main", *args],
                          capture_output=True, text=True, cwd=str(ROOT))


def relief(mesh: Path, out: Path, view: str, method: str) -> tuple[str, float, dict]:
    """Write the high relief's solid; returns the view it was seen from, the wall time and its
    JSON's ``fidelity``."""
    extra = [] if method == "default" else ["--method", method]
    t0 = time.perf_counter()
    r = cli("relief", str(mesh), "-o", str(out), "--width", str(WIDTH), "--depth", str(DEPTH),
            "--base", str(BASE), "--view", view, "--json", *extra)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "failed")
    report = json.loads(r.stdout)
    return report["view"], wall, report["fidelity"]


def bas(mesh: Path, out: Path, view: str) -> dict:
    """Write the bas relief's solid; returns its JSON's ``fidelity``."""
    r = cli("basrelief", str(mesh), "-o", str(out), "--width", str(WIDTH), "--height",
            str(BAS_HEIGHT), "--base", str(BASE), "--view", view, "--json")
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "failed")
    return json.loads(r.stdout)["fidelity"]


def reliefcheck(mesh: Path, solid: Path, view: str) -> dict:
    r = subprocess.run([sys.executable, str(CHECK), str(mesh), str(solid), "--view", view,
                        "--tilt", "30", "--json"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip().splitlines()[-1])
    return json.loads(r.stdout)["high"]


def verdict(high: dict, bas_: dict, key: str = "appearance_ssim") -> str:
    misses = []
    if high[key] < bas_[key]:
        misses.append("appearance")
    if high["roughness_gain"] > 1.5:
        misses.append("roughness")
    if high["steps_gain"] > 1.5:
        misses.append("steps")
    if high["needles"] > high["needles_input"] + 1:
        misses.append("needles")
    return "met" if not misses else "misses " + ", ".join(misses)


def sheet(mesh: Path, high: Path, bas_: Path, view: str, out: Path) -> None:
    """input | high | bas under one raking light, then the high relief turned 30 degrees."""
    import numpy as np

    import spectral_relief as sr
    from spectral_relief.render import render_mesh, save_png

    size = (480, 400)
    tiles = []
    V, F = sr.load(mesh)
    tiles.append(render_mesh(V, F, view=view, light="raking:25", size=size))
    for p in (high, bas_):
        Vr, Fr = sr.load(p)
        tiles.append(render_mesh(Vr, Fr, view="front", light="raking:25", size=size))
    Vh, Fh = sr.load(high)
    a = np.radians(30.0)
    tiles.append(render_mesh(Vh, Fh, view=f"{np.sin(a):.6f},0,{np.cos(a):.6f}",
                             light="raking:25", size=size))
    save_png(np.concatenate(tiles, axis=1), out)


def table(rows: list[dict]) -> str:
    head = ("| scan | view | method | appearance high / bas | registered high / bas | "
            "tilted 30 deg high / bas | roughness gain | steps gain | needles (input) | relief s "
            "| criteria | criteria, registered |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['scan']} | {r['view']} | {r['method']} | error: {r['error']} "
                         "| | | | | | | | |")
            continue
        h, b = r["high"], r["bas"]
        lines.append(
            f"| {r['scan']} | {r['view']} | {r['method']} | {h['appearance_ssim']:.3f} / "
            f"{b['appearance_ssim']:.3f} | {h['appearance']:.3f} / {b['appearance']:.3f} | "
            f"{h['appearance_tilt30']:.3f} / "
            f"{b['appearance_tilt30']:.3f} | {h['roughness_gain']:.2f} | {h['steps_gain']:.2f} "
            f"| {h['needles']} ({h['needles_input']}) | {r['seconds']:.1f} | {r['verdict']} "
            f"| {r['verdict_registered']} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "quality.md")
    ap.add_argument("--views", default="front,auto")
    ap.add_argument("--methods", default="default",
                    help="comma-separated: default (no --method) and/or method names, each "
                         "optionally limited to views: seed:front+auto")
    ap.add_argument("--sheets", type=Path, help="folder for one picture per scan")
    ap.add_argument("--json", type=Path, help="also write every figure as JSON lines here")
    args = ap.parse_args()
    if not CHECK.is_file() or not MESHES.is_dir():
        print(f"tools/quality.py: needs {CHECK} and {MESHES}", file=sys.stderr)
        return 2
    names = args.meshes or sorted(p.name for p in MESHES.iterdir() if p.suffix in (".obj", ".ply"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in names:
            mesh = MESHES / name
            scan = Path(name).stem
            bas_fid: dict = {}
            for view in args.views.split(","):
                for spec in args.methods.split(","):
                    method, _, only = spec.partition(":")
                    if only and view not in only.split("+"):
                        continue
                    row = {"scan": scan, "view": view, "method": method}
                    hi = tmp / f"{scan}-{view}-{method}.stl"
                    try:
                        seen, wall, fid_high = relief(mesh, hi, view, method)
                        row["view"] = view if view == seen else f"{view} ({seen})"
                        bs = tmp / f"{scan}-{seen}-bas.stl"
                        if seen not in bas_fid:
                            bas_fid[seen] = bas(mesh, bs, seen)
                        row.update(high=reliefcheck(mesh, hi, seen),
                                   bas=reliefcheck(mesh, bs, seen), seconds=wall)
                        # The JSONs' own figures: registered appearance (relief.fidelity).
                        row["high"]["appearance"] = fid_high["appearance"]
                        row["bas"]["appearance"] = bas_fid[seen]["appearance"]
                        row["verdict"] = verdict(row["high"], row["bas"])
                        row["verdict_registered"] = verdict(row["high"], row["bas"], "appearance")
                        if (args.sheets and spec == args.methods.split(",")[0]
                                and view == args.views.split(",")[0]):
                            args.sheets.mkdir(parents=True, exist_ok=True)
                            sheet(mesh, hi, bs, seen, args.sheets / f"{scan}.png")
                    except RuntimeError as exc:
                        row["error"] = str(exc)
                    rows.append(row)
                    print(json.dumps(row), file=sys.stderr, flush=True)
    if args.json:
        args.json.write_text("".join(json.dumps(r) + "\n" for r in rows))
    text = table(rows)
    print(text)
    doc = args.out.read_text() if args.out.exists() else ""
    block = f"{START}\n{text}\n{END}"
    if START in doc and END in doc:
        doc = re.sub(re.escape(START) + ".*?" + re.escape(END), lambda m: block, doc, flags=re.S)
    else:
        doc = doc.rstrip() + "\n\n" + block + "\n"
    args.out.write_text(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
