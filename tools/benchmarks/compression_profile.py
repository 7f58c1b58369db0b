"""Where `compress` and `decompress` spend their time (issue 27), on the 0.56M bunny and the horse.

For each case: the commands' wall time, each in a fresh process ("cold"),
less the bare start-up of ``decompress --help``; then a cProfile of
``decode_srz`` and of ``encode`` in a fresh process, cumulative seconds per
phase (phases nest; cProfile sees neither the forked child that codes
Draco's stored blob nor the threads of the patch eigensolves: their waits
show up in their caller).  The machine's 1-minute load average is given
with every timing.

``python tools/benchmarks/compression_profile.py CHECKOUT OUT.json`` runs
the same measurements on another checkout (for a before/after table);
``tools/bench compression_profile`` runs them on this one and writes the
section.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _meshes  # noqa: E402

machine_line = None  # set by tools/bench
ROOT = Path(__file__).resolve().parents[2]

#: Per phase: (label, [(file name, function name), ...]): the summed cumulative
#: time of those functions (one version of the code has one of them).
PHASES = {
    "decode": [
        ("decode_srz in all", [("codec.py", "decode_srz")]),
        ("read the file", [("format.py", "read_srz")]),
        ("Draco connectivity decode", [("connectivity.py", "decode_connectivity")]),
        ("partition and bases", [("patches.py", "patch_bases")]),
        ("v3: bisection partition", [("patches.py", "partition"), ("bisection.py", "partition")]),
        ("v3: its four graph searches", [("patches.py", "_hops"), ("bisection.py", "_hops")]),
        ("v4: corner lists", [("regions.py", "__init__")]),
        ("v4: region growing", [("regions.py", "grow_regions")]),
        ("v4: patch graph", [("dcpredict.py", "patch_graph")]),
        ("patch eigensolves (2 threads: the wait)", [("patches.py", "_solve_patches")]),
        ("range decoding", [("coder.py", "decode_chunk")]),
        ("DC prediction", [("dcpredict.py", "dc_values"), ("codec.py", "_dc_values")]),
        ("reconstruction", [("codec.py", "_reconstruct")]),
    ],
    "encode": [
        ("encode in all", [("codec.py", "encode")]),
        ("Draco: connectivity in all", [("connectivity.py", "encode_connectivity")]),
        ("Draco: both codings (the child's: the wait)", [("connectivity.py", "_two_encodings")]),
        ("Draco: vertex match, k-d tree", [("connectivity.py", "_match")]),
        ("Draco: vertex match, grid keys", [("connectivity.py", "grid_match")]),
        ("partition and bases", [("patches.py", "patch_bases")]),
        ("projection", [("codec.py", "_project")]),
        ("reconstruction", [("codec.py", "_reconstruct")]),
        ("range coding", [("coder.py", "encode_chunk")]),
    ],
}

_DRIVER = r"""
import cProfile, json, os, pstats, sys, time
import numpy as np
from spectral_relief import compression as C
what, path, srz, k, bits, ps = sys.argv[1], sys.argv[2], sys.argv[3], *map(int, sys.argv[4:7])
if what == "encode":
    from spectral_relief.meshio.io import load
    m = load(path)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
pr = cProfile.Profile()
t = time.perf_counter()
pr.enable()
if what == "encode":
    C.encode(V, F, k=k, bits=bits, patch_size=ps)
else:
    C.decode_srz(srz)
pr.disable()
wall = time.perf_counter() - t
cum = {}
for (file, _, fn), (_, _, _, ct, _) in pstats.Stats(pr).stats.items():
    key = os.path.basename(file) + ":" + fn
    cum[key] = cum.get(key, 0.0) + ct
print(json.dumps({"wall": wall, "cum": cum, "load": os.getloadavg()[0]}))
"""


def _cli(checkout: Path, args: list[str]) -> float:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "spectral_relief.cli.main", *args], capture_output=True,
                       text=True, env=env, cwd="/")
    if p.returncode != 0:
        raise RuntimeError(f"{args[0]} failed: {p.stderr.strip()[-300:]}")
    return time.perf_counter() - t


def _profile(checkout: Path, what: str, mesh: Path, srz: Path, k: int, bits: int, ps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    p = subprocess.run([sys.executable, "-c", _DRIVER, what, str(mesh), str(srz), str(k), str(bits),
                        str(ps)], capture_output=True, text=True, env=env, cwd="/")
    if p.returncode != 0:
        raise RuntimeError(f"profile {what} failed: {p.stderr.strip()[-300:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def measure(checkout: Path, scratch: Path, repeats: int = 3) -> dict:
    """All the numbers for one checkout (see the module docstring)."""
    big = _meshes.subdivided("stanford-bunny.obj", 500_000, scratch)
    cases = [("bunny Loop x2 (556,051 v)", big, 0.005, 10, 300),
             ("horse (48,485 v)", _meshes.shared("horse.ply"), 0.02, 10, 300),
             ("horse (48,485 v)", _meshes.shared("horse.ply"), 0.02, 9, 64)]
    out = []
    for name, mesh, frac, bits, ps in cases:
        from spectral_relief.meshio.io import load

        n = load(mesh).n_vertices
        k = max(1, int(round(frac * n)))
        srz, back = scratch / "profile.srz", scratch / "profile-back.ply"
        runs = []
        for _ in range(repeats):
            load0 = os.getloadavg()[0]
            start = _cli(checkout, ["decompress", "--help"])
            enc = _cli(checkout, ["compress", str(mesh), "-o", str(srz), "-k", str(k), "--bits",
                                  str(bits), "--patch-size", str(ps)])
            dec = _cli(checkout, ["decompress", str(srz), "-o", str(back)])
            runs.append(dict(start=start, enc=enc, dec=dec, load=[load0, os.getloadavg()[0]]))
        prof = {w: _profile(checkout, w, mesh, srz, k, bits, ps) for w in ("decode", "encode")}
        out.append(dict(name=name, setting=f"k = {k} ({frac:g} n), bits {bits}, patch {ps}",
                        bytes=srz.stat().st_size, runs=runs, prof=prof))
    return {"checkout": str(checkout), "cases": out}


def _best(runs, key):
    r = min(runs, key=lambda r: r[key] - r["start"])
    return r[key] - r["start"], r[key], r["load"]


def section(results: list[tuple[str, dict]]) -> str:
    """Markdown: the commands' times, then the phase tables (one column per checkout)."""
    lines = ["## Compression: where the time goes (issue 27)\n",
             "Written by `tools/bench compression_profile` (tools/benchmarks/compression_profile.py). "
             "Commands: wall time of each command in a fresh process less the bare start-up of "
             "`decompress --help` measured just before, the best of the repeats (in brackets: the "
             "whole `decompress`, start to exit), with the 1-minute load average before and after "
             "(2 cores, shared with other sessions). Phases: cProfile in a fresh process, "
             "cumulative seconds (phases nest; the forked Draco child and the eigensolver threads "
             "show up as their caller's wait).\n"]
    names = [label for label, _ in results]
    cases = results[0][1]["cases"]
    lines += ["| mesh, setting | " + " | ".join(f"{n}: compress / decompress s (whole), load, bytes"
                                                for n in names) + " |",
              "|---|" + "---|" * len(names)]
    for i, c in enumerate(cases):
        cells = []
        for _, res in results:
            cc = res["cases"][i]
            e, _, le = _best(cc["runs"], "enc")
            d, whole, ld = _best(cc["runs"], "dec")
            cells.append(f"{e:.2f} / {d:.2f} ({whole:.2f}), load {ld[0]:.1f}-{ld[1]:.1f}, "
                         f"{cc['bytes']:,} B")
        lines.append(f"| {c['name']}, {c['setting']} | " + " | ".join(cells) + " |")
    lines.append("")
    for what in ("decode", "encode"):
        for i, c in enumerate(cases):
            lines += [f"**{what}**, {c['name']}, {c['setting']}:\n",
                      "| phase | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
            for label, funcs in PHASES[what]:
                keys = {f"{f}:{g}" for f, g in funcs}
                vals = [sum(t for key, t in res["cases"][i]["prof"][what]["cum"].items()
                            if key in keys) for _, res in results]
                if any(vals):
                    lines.append(f"| {label} | " + " | ".join(f"{v:.3f}" if v else "-" for v in vals)
                                 + " |")
            loads = ", ".join(f"{res['cases'][i]['prof'][what]['load']:.1f}" for _, res in results)
            lines.append(f"\n(load average at the end of each profile: {loads})\n")
    return "\n".join(lines)


def run(scratch: Path, quick: bool) -> str:
    """Markdown section for this checkout (tools/bench entry point)."""
    res = measure(ROOT, scratch, repeats=1 if quick else 3)
    return (section([("this checkout", res)]) + f"\nMachine: {machine_line()}.\n")


if __name__ == "__main__":
    checkout, out = Path(sys.argv[1]).resolve(), Path(sys.argv[2])
    scratch = Path(os.environ.get("SPECTRAL_RELIEF_SCRATCH", ROOT / "scratch"))
    out.write_text(json.dumps(measure(checkout, scratch)))
