"""A file fuzzer for the mesh readers (issue 17): mutants of valid mesh files.

:func:`mutants` derives reproducible mutants from small valid OBJ, PLY (ascii
and binary), STL (ascii and binary) and OFF files: byte flips, truncation at
random points, huge and negative counts, out-of-range and negative indices,
NaN and inf coordinates, CRLF line ends, a byte-order mark, non-UTF-8 bytes,
zero faces.  Each mutant says whether it *must* be rejected (an injected
out-of-range index, a NaN coordinate, no faces, a count larger than the data).

:func:`run_group` runs commands on mutant files in this process and prints one
JSON line per mutant before and after (so the parent that runs it in a
subprocess can tell which mutant a crash belongs to);
:func:`fuzz` is that parent: groups of mutants per driver subprocess, a crashed
or hung driver's running mutant re-run in a process of its own to confirm it, the
rest of its group queued again.  Run it with
``python3 tools/fuzz --count 5000 --seed 17``; ``tests/test_fuzz_io.py`` runs
a few hundred in the default suite and 5,000 under ``-m slow``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Mutant", "seed_files", "mutants", "run_group", "fuzz", "FuzzResult"]

FORMATS = ("obj", "ply-ascii", "ply-binary", "stl-ascii", "stl-binary", "off")


@dataclass(frozen=True)
class Mutant:
    """One fuzzed file: ``name`` (unique, replayable), its bytes, and whether a
    correct reader must reject it (``must_fail``)."""

    name: str
    ext: str
    data: bytes
    must_fail: bool


def _octahedron() -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return V * [1.0, 0.8, 0.6], F


def seed_files() -> dict[str, tuple[str, bytes]]:
    """Valid files of one small closed mesh, by format: ``{format: (ext, bytes)}``."""
    V, F = _octahedron()
    vtext = "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in V)
    obj = "".join("v " + ln for ln in vtext.splitlines(True)) + \
        "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    off = f"OFF\n{len(V)} {len(F)} 0\n" + vtext + "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    head = ("ply\nformat {fmt} 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nelement face %d\nproperty list uchar int vertex_indices\n"
            "end_header\n") % (len(V), len(F))
    ply_a = head.format(fmt="ascii") + vtext + "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    ply_b = head.format(fmt="binary_little_endian").encode() + V.astype("<f4").tobytes() + \
        b"".join(struct.pack("<Biii", 3, *f) for f in F.tolist())
    tris = V[F]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    stl_a = "solid fuzz\n" + "".join(
        f"facet normal {n[0]:.6g} {n[1]:.6g} {n[2]:.6g}\n outer loop\n"
        + "".join(f"  vertex {p[0]:.6g} {p[1]:.6g} {p[2]:.6g}\n" for p in t)
        + " endloop\nendfacet\n" for n, t in zip(normals, tris)) + "endsolid fuzz\n"
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"], rec["v"] = normals, tris
    stl_b = b"fuzz".ljust(80, b" ") + struct.pack("<I", len(F)) + rec.tobytes()
    return {"obj": ("obj", obj.encode()), "off": ("off", off.encode()),
            "ply-ascii": ("ply", ply_a.encode()), "ply-binary": ("ply", ply_b),
            "stl-ascii": ("stl", stl_a.encode()), "stl-binary": ("stl", stl_b)}


# --- mutation operators: (rng, fmt, data) -> (bytes, must_fail) -------------

def _flip(rng, fmt, d):
    b = bytearray(d)
    for _ in range(int(rng.integers(1, 8))):
        i = int(rng.integers(len(b)))
        b[i] ^= 1 << int(rng.integers(8))
    return bytes(b), False


def _random_bytes(rng, fmt, d):
    b = bytearray(d)
    for _ in range(int(rng.integers(1, 6))):
        b[int(rng.integers(len(b)))] = int(rng.integers(256))
    return bytes(b), False


def _truncate(rng, fmt, d):
    return d[:int(rng.integers(1, len(d)))], False


def _crlf(rng, fmt, d):
    return d.replace(b"\n", b"\r\n"), False


def _cr_only(rng, fmt, d):
    return d.replace(b"\n", b"\r"), False


def _bom(rng, fmt, d):
    return b"\xef\xbb\xbf" + d, False


def _non_utf8(rng, fmt, d):
    b = bytearray(d)
    i = int(rng.integers(len(b)))
    b[i:i] = bytes(rng.choice([0x80, 0xff, 0xfe, 0xc3, 0x00], size=int(rng.integers(1, 4))).tolist())
    return bytes(b), False


def _replace_number(rng, d, pattern_pick, new) -> bytes:
    import re

    nums = list(re.finditer(rb"-?\d+(?:\.\d+)?(?:e-?\d+)?", d))
    nums = [m for m in nums if pattern_pick(m)]
    if not nums:
        return d
    m = nums[int(rng.integers(len(nums)))]
    return d[:m.start()] + new + d[m.end():]


def _face_region(fmt: str, d: bytes) -> int:
    """Byte offset where faces start (text formats), for index mutations."""
    if fmt == "obj":
        return d.find(b"\nf ") + 1
    if fmt in ("off", "ply-ascii"):
        # the 7th line after the header's vertex lines (6 vertices)
        start = d.find(b"end_header\n") + len(b"end_header\n") if fmt == "ply-ascii" else \
            d.find(b"\n", d.find(b"\n") + 1) + 1
        pos = start
        for _ in range(6):
            pos = d.find(b"\n", pos) + 1
        return pos
    return 0


def _bad_index(rng, fmt, d):
    """An out-of-range or negative face index: must be rejected (OBJ's relative
    indices excepted: a negative one in range is valid)."""
    n = 6
    choice = [n, n + 1, 999999, -1, -7, 2**31 - 1, -2**31, 0][int(rng.integers(8))]
    if fmt == "obj":
        value = {n: n + 1, n + 1: n + 2, -1: -7, 0: 0}.get(choice, choice)
    else:
        value = choice if choice not in (0,) else n
    if fmt in ("ply-binary",):
        b = bytearray(d)
        face0 = d.find(b"end_header\n") + 11 + 6 * 12
        k = int(rng.integers(8))
        j = int(rng.integers(3))
        off = face0 + k * 13 + 1 + 4 * j
        b[off:off + 4] = struct.pack("<i", int(np.clip(value, -2**31, 2**31 - 1)))
        return bytes(b), True
    if fmt.startswith("stl"):
        return _nan(rng, fmt, d)  # STL has no indices
    start = _face_region(fmt, d)
    head, tail = d[:start], d[start:]
    lines = tail.split(b"\n")
    k = int(rng.integers(8))
    parts = lines[k].split(b" ")
    j = int(rng.integers(1, 4))
    parts[j] = str(value).encode()
    lines[k] = b" ".join(parts)
    return head + b"\n".join(lines), True


def _nan(rng, fmt, d):
    """A NaN or infinite coordinate of a vertex that faces use: must be rejected."""
    word = [b"nan", b"inf", b"-inf", b"NaN", b"1e999"][int(rng.integers(5))]
    if fmt == "ply-binary":
        b = bytearray(d)
        v0 = d.find(b"end_header\n") + 11
        off = v0 + 4 * int(rng.integers(18))
        b[off:off + 4] = struct.pack("<f", float("nan") if word.lower() == b"nan" else float("inf"))
        return bytes(b), True
    if fmt == "stl-binary":
        b = bytearray(d)
        off = 84 + 50 * int(rng.integers(8)) + 12 + 4 * int(rng.integers(9))
        b[off:off + 4] = struct.pack("<f", float("nan"))
        return bytes(b), True
    if fmt == "stl-ascii":
        import re

        ms = list(re.finditer(rb"vertex (\S+)", d))
        m = ms[int(rng.integers(len(ms)))]
        return d[:m.start(1)] + word + d[m.end(1):], True
    if fmt == "obj":
        import re

        ms = list(re.finditer(rb"(?m)^v (\S+)", d))
    else:
        import re

        start = _face_region(fmt, d)
        ms = [m for m in re.finditer(rb"(?m)^(-?[0-9.e-]+) ", d) if m.start() < start]
        ms = ms[-6:]
    m = ms[int(rng.integers(len(ms)))]
    return d[:m.start(1)] + word + d[m.end(1):], True


def _counts(rng, fmt, d):
    """Huge, negative or zero element counts in the header."""
    import re

    value = [b"-1", b"-100", b"0", b"2147483647", b"4294967295", b"99999999999999999999",
             b"7", b"9"][int(rng.integers(8))]
    # negative, huge or zero counts leave no valid mesh; 7 or 9 may still parse
    must = value not in (b"7", b"9")
    if fmt.startswith("ply"):
        which = [b"vertex", b"face"][int(rng.integers(2))]
        return re.sub(rb"element " + which + rb" \d+", b"element " + which + b" " + value, d,
                      count=1), must
    if fmt == "off":
        lines = d.split(b"\n")
        parts = lines[1].split(b" ")
        j = int(rng.integers(2))
        parts[j] = value
        lines[1] = b" ".join(parts)
        return b"\n".join(lines), must
    if fmt == "stl-binary":
        n = {b"-1": 2**32 - 1, b"-100": 2**32 - 100, b"0": 0, b"2147483647": 2**31 - 1,
             b"4294967295": 2**32 - 1, b"99999999999999999999": 2**32 - 2, b"7": 7, b"9": 9}[value]
        return d[:80] + struct.pack("<I", n) + d[84:], True
    if fmt == "obj":
        return _zero_faces(rng, fmt, d)
    return _truncate(rng, fmt, d)


def _zero_faces(rng, fmt, d):
    """A file with its vertices but no faces: must be rejected (no triangle mesh)."""
    if fmt == "obj":
        return b"".join(ln for ln in d.splitlines(True) if not ln.startswith(b"f ")), True
    if fmt == "off":
        lines = d.split(b"\n")
        lines[1] = lines[1].replace(b" 8 ", b" 0 ")
        return b"\n".join(lines[:8]) + b"\n", True
    if fmt == "ply-ascii":
        return d.replace(b"element face 8", b"element face 0").rsplit(b"\n", 9)[0] + b"\n", True
    if fmt == "ply-binary":
        end = d.find(b"end_header\n") + 11
        return d[:end].replace(b"element face 8", b"element face 0") + d[end:end + 72], True
    if fmt == "stl-binary":
        return d[:80] + struct.pack("<I", 0), True
    return b"solid fuzz\nendsolid fuzz\n", True


def _splice(rng, fmt, d):
    """A copy of a random chunk inserted at a random place."""
    i, j = sorted(int(x) for x in rng.integers(len(d), size=2))
    k = int(rng.integers(len(d)))
    return d[:k] + d[i:j] + d[k:], False


OPERATORS = {"flip": _flip, "bytes": _random_bytes, "truncate": _truncate, "crlf": _crlf,
             "cr": _cr_only, "bom": _bom, "non-utf8": _non_utf8, "index": _bad_index,
             "nan": _nan, "counts": _counts, "no-faces": _zero_faces, "splice": _splice}


def mutants(count: int, *, seed: int) -> list[Mutant]:
    """``count`` reproducible mutants: the same ``(count, seed)`` gives the same files.

    Mutant ``i`` depends only on ``(seed, i)``; its name
    ``"{i:05d}-{format}-{operator}[+operator]"`` says how it was made.
    """
    seeds = seed_files()
    ops = list(OPERATORS)
    out = []
    for i in range(count):
        rng = np.random.default_rng([seed, i])
        fmt = FORMATS[int(rng.integers(len(FORMATS)))]
        ext, data = seeds[fmt]
        names, must_fail = [], False
        for _ in range(1 if rng.random() < 0.7 else 2):
            op = ops[int(rng.integers(len(ops)))]
            try:
                data, mf = OPERATORS[op](rng, fmt, data)
            except (IndexError, ValueError):  # structure gone after a first mutation
                op = "flip"
                data, mf = _flip(rng, fmt, data)
            names.append(op)
            # a must-fail defect survives later byte-level mutations only as "may fail"
            must_fail = mf if len(names) == 1 else (must_fail and mf)
        if not data:
            data = b"\x00"
        out.append(Mutant(f"{i:05d}-{fmt}-{'+'.join(names)}", ext, data, must_fail))
    return out


# --- the driver (child process) ---------------------------------------------

COMMANDS = {
    "info": lambda src, out: ["info", src, "--json"],
    "relief": lambda src, out: ["relief", src, "-o", out, "--k", "4", "--json"],
}


def run_group(folder: Path, names: list[str], commands: list[str]) -> None:
    """Run ``commands`` on the files ``folder/name`` (names with extension) in this process.

    Prints ``{"start": name}`` before and one result line after each mutant
    (flushed), with the exit code of every command and what was read.
    """
    from spectral_relief.cli.main import main
    from spectral_relief.meshio.io import load

    # the heavy imports before the first mutant: on a loaded machine importing
    # scikit-learn and open3d took 10-20 s, which the parent read as a hang
    import open3d  # noqa: F401
    import pymeshlab  # noqa: F401
    import sklearn.cluster  # noqa: F401

    for name in names:
        src = folder / name
        print(json.dumps({"start": name}), flush=True)
        res: dict = {"name": name, "rc": {}}
        for cmd in commands:
            out = folder / f"{name}.out.ply"
            err = io.StringIO()
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                rc = main(COMMANDS[cmd](str(src), str(out)))
            text = err.getvalue()
            res["rc"][cmd] = rc
            if rc != 0:
                res.setdefault("err", {})[cmd] = text.strip().splitlines()[-1:] if text else []
                if out.exists():
                    res.setdefault("problems", []).append(f"{cmd}: exit {rc} but wrote {out.name}")
            elif cmd == "relief" and not out.is_file():
                res.setdefault("problems", []).append("relief: exit 0 but no output")
            if "Traceback" in text or "internal error" in text:
                res.setdefault("problems", []).append(f"{cmd}: {text.strip()[-300:]}")
            out.unlink(missing_ok=True)
        if res["rc"].get("info") == 0:
            m = load(src)
            V, F = m.vertices, m.faces
            ok = np.isfinite(V).all() and F.size and F.min() >= 0 and F.max() < len(V)
            res["mesh"] = [int(len(V)), int(len(F))]
            if not ok:
                res.setdefault("problems", []).append("info: exit 0 on an invalid mesh")
        print(json.dumps(res), flush=True)


# --- the parent ---------------------------------------------------------------

@dataclass
class FuzzResult:
    """What :func:`fuzz` found: counts, and the mutants that failed, by name."""

    count: int
    seed: int
    seconds: float
    crashes: list[dict]
    problems: list[dict]
    accepted_must_fail: list[str]
    exit_codes: dict

    @property
    def ok(self) -> bool:
        return not (self.crashes or self.problems or self.accepted_must_fail)


def _run_driver(folder: Path, files: list[str], commands: list[str], timeout: float):
    """One driver subprocess over ``files``; killed when a mutant takes > ``timeout`` s.

    Returns ``(status, results by file, last started file, stderr)``; status is
    the exit code, negative for a signal, or ``"timeout"``.
    """
    import queue
    import threading

    code = ("import sys, json; from pathlib import Path; from fuzzer import run_group; "
            "run_group(Path(sys.argv[1]), json.loads(sys.argv[2]), json.loads(sys.argv[3]))")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    here = Path(__file__).resolve().parent  # tools/ (this module) and the checkout above it
    env["PYTHONPATH"] = os.pathsep.join([str(here), str(here.parent), env.get("PYTHONPATH", "")])
    with tempfile.TemporaryFile("w+") as errf:
        p = subprocess.Popen([sys.executable, "-c", code, str(folder), json.dumps(files),
                              json.dumps(commands)], stdout=subprocess.PIPE, stderr=errf,
                             text=True, env=env)
        lines: queue.Queue = queue.Queue()

        def pump():
            for ln in p.stdout:
                lines.put(ln)
            lines.put(None)

        threading.Thread(target=pump, daemon=True).start()
        results, started, status = {}, None, None
        # start-up (imports) gets a longer allowance than one mutant
        wait = timeout + 60
        while True:
            try:
                ln = lines.get(timeout=wait)
            except queue.Empty:
                p.kill()
                status = "timeout"
                break
            if ln is None:
                break
            wait = timeout
            try:
                rec = json.loads(ln)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "start" in rec:
                started = rec["start"]
            elif isinstance(rec, dict) and "name" in rec:
                results[rec["name"]] = rec
        rc = p.wait()
        errf.seek(0)
        err = errf.read()
    return (status or rc), results, started, err


def fuzz(count: int, *, seed: int, commands=("info", "relief"), group: int = 50,
         timeout_per_mutant: float = 60.0, log=None) -> FuzzResult:
    """Generate ``count`` mutants with ``seed`` and run ``commands`` on each.

    Mutants go to driver subprocesses ``group`` at a time.  When a driver dies
    (a signal, exit status >= 128) or hangs, the mutant it was running is run
    again alone to confirm the crash, and the group's unfinished mutants are
    queued again, so every crash is named.

    Returns
    -------
    FuzzResult
        ``crashes``: mutants whose process died (status, last stderr line);
        ``problems``: tracebacks, internal errors, outputs written on failure,
        exit 0 on an invalid mesh; ``accepted_must_fail``: mutants that must be
        rejected but were accepted.
    """
    t0 = time.perf_counter()
    ms = mutants(count, seed=seed)
    crashes, problems, accepted, codes = [], [], [], {}
    with tempfile.TemporaryDirectory(prefix="sr-fuzz-") as tmp:
        folder = Path(tmp)
        by_file = {}
        for m in ms:
            (folder / f"{m.name}.{m.ext}").write_bytes(m.data)
            by_file[f"{m.name}.{m.ext}"] = m
        pending = list(by_file)
        results: dict = {}
        while pending:
            chunk, pending = pending[:group], pending[group:]
            rc, got, started, err = _run_driver(folder, chunk, list(commands), timeout_per_mutant)
            results.update(got)
            rest = [n for n in chunk if n not in got]
            if rc == 0 and not rest:
                continue
            if rc != 0 and not rest:
                crashes.append({"name": chunk[-1], "status": rc, "note": "driver died at exit",
                                "stderr": (err.strip().splitlines() or [""])[-1][-300:]})
                continue
            # the mutant that was running when the driver died is the suspect: confirm it
            # in a process of its own; the others go back to the queue
            suspect = started if started in rest else rest[0]
            rc1, got1, _, err1 = _run_driver(folder, [suspect], list(commands), timeout_per_mutant)
            results.update(got1)
            if suspect not in got1 or rc1 != 0:
                crashes.append({"name": suspect, "status": rc1,
                                "stderr": (err1.strip().splitlines() or [""])[-1][-300:]})
            pending = [n for n in rest if n != suspect] + pending
            if log:
                log(f"driver status {rc} at {suspect}: alone {rc1}; {len(rest) - 1} re-queued")
        for name, res in results.items():
            for cmd, code in res["rc"].items():
                codes.setdefault(cmd, {}).setdefault(str(code), 0)
                codes[cmd][str(code)] += 1
            if res.get("problems"):
                problems.append({"name": name, "problems": res["problems"]})
            if by_file[name].must_fail and any(code == 0 for code in res["rc"].values()):
                accepted.append(name)
    return FuzzResult(count, seed, round(time.perf_counter() - t0, 1), crashes, problems,
                      accepted, codes)
