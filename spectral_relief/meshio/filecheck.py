"""What a mesh file declares, checked against what the reader returned.

Also the cheap pre-checks that keep unsafe pymeshlab readers away from bad
files.

pymeshlab's readers silently drop vertices with NaN coordinates, faces that
reference missing vertices (OBJ) and faces with a repeated vertex;
:func:`check_against_file` compares the counts the file declares with what was
read and names the first bad line.  :func:`precheck_stl` and
:func:`precheck_off` refuse files on which pymeshlab's readers hang or crash.
"""

from __future__ import annotations

import itertools
import re
import struct
import warnings
from pathlib import Path

import numpy as np

from ..errors import MeshError, MeshFileError

__all__ = ["check_against_file", "precheck_stl", "precheck_off", "MeshWarning"]


class MeshWarning(UserWarning):
    """Something in a mesh file was not taken over as it stands."""



_OBJ_V = re.compile(rb"(?m)^[ \t]*v[ \t]")



_OBJ_F = re.compile(rb"(?m)^[ \t]*f[ \t]")



def _declared_counts(path: Path, fmt: str) -> tuple[int | None, int | None]:
    """(vertices, faces) the file declares, or None where it cannot be told cheaply.

    For OBJ the face count is the number of ``f`` lines (a polygon may yield
    more triangles); for STL the vertex count is unknown (corners are merged).
    """
    if fmt == "obj":
        data = path.read_bytes()
        return len(_OBJ_V.findall(data)), len(_OBJ_F.findall(data))
    if fmt == "ply":
        with path.open("rb") as fh:
            head = fh.read(64 * 1024)
        end = head.find(b"end_header")
        hdr = head[:end] if end >= 0 else head
        nv = re.search(rb"element\s+vertex\s+(\d+)", hdr)
        nf = re.search(rb"element\s+face\s+(\d+)", hdr)
        return (int(nv.group(1)) if nv else None), (int(nf.group(1)) if nf else None)
    if fmt == "off":
        with path.open("rb") as fh:
            head = fh.read(64 * 1024)
        tokens = re.sub(rb"#[^\n]*", b"", head).split()
        if tokens and tokens[0].upper().endswith(b"OFF"):
            tokens = tokens[1:]
        try:
            return int(tokens[0]), int(tokens[1])
        except (IndexError, ValueError):
            return None, None
    if fmt == "stl":
        with path.open("rb") as fh:
            head = fh.read(84)
        size = path.stat().st_size
        if len(head) == 84:
            (n,) = struct.unpack("<I", head[80:84])
            if 84 + 50 * n == size:
                return None, n
        data = path.read_bytes()
        return None, len(re.findall(rb"(?i)\bfacet\s+normal\b", data))
    return None, None



def check_against_file(path: Path, fmt: str, nv: int, nf: int) -> None:
    """Compare the counts a mesh file declares with the counts that were read.

    Parameters
    ----------
    path : Path
        The mesh file.
    fmt : str
        Its format (``"obj"``, ``"off"``, ``"ply"``, ``"stl"``, ...).
    nv, nf : int
        Vertices and faces the reader returned.

    Raises
    ------
    MeshFileError
        When fewer vertices were read than declared (NaN, infinite or
        malformed coordinates, with the first bad line where it can be found),
        or an STL file has facets with non-finite coordinates.
    MeshError
        When an OBJ face references a vertex the file does not have.
    """
    want_v, want_f = _declared_counts(path, fmt)
    if want_v is not None and nv < want_v:
        where = _first_bad_vertex_line(path) if fmt in ("obj", "off", "ply") else None
        hint = f" (first near line {where})" if where else ""
        raise MeshFileError(
            f"{path}: the file declares {want_v} vertices but only {nv} could be read; "
            f"{want_v - nv} with NaN, infinite or malformed coordinates{hint}. "
            "Fix or remove them in the file")
    if want_f is not None and nf < want_f:
        if fmt == "obj":
            bad = _first_out_of_range_obj_face(path, want_v or nv)
            if bad is not None:
                line, index = bad
                raise MeshError(
                    f"{path}: line {line}: a face references vertex {index} but the file has "
                    f"{want_v or nv} vertices")
        if fmt == "stl" and _stl_has_nonfinite(path):
            raise MeshFileError(
                f"{path}: {want_f - nf} facet(s) with NaN or infinite coordinates; fix or "
                "remove them in the file")
        warnings.warn(
            f"{path}: the reader dropped {want_f - nf} of {want_f} faces "
            "(repeated vertex indices: degenerate faces)", MeshWarning, stacklevel=3)



def precheck_stl(path: Path) -> None:
    """Raise MeshFileError unless the file looks like binary or ascii STL.

    Parameters
    ----------
    path : Path
        The STL file.

    Raises
    ------
    MeshFileError
        When the size does not fit binary STL and the text is not ascii STL
        with facets, or the ascii file has bare CR line ends (pymeshlab's
        reader hangs on them).
    """
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(84)
    if len(head) == 84 and 84 + 50 * struct.unpack("<I", head[80:84])[0] == size:
        return
    if head.lstrip()[:5].lower() == b"solid":
        text = path.read_bytes()
        if re.search(rb"(?i)\bfacet\b", text) and re.search(rb"(?i)\bvertex\b", text):
            if re.search(rb"\r(?!\n)", text):
                # pymeshlab's ascii STL reader never returns on such a file
                raise MeshFileError(f"{path}: an ascii STL file with carriage returns (CR) as "
                                    "line ends; convert its line ends to LF or CRLF")
            return
        raise MeshFileError(f"{path}: an ascii STL file with no facets")
    raise MeshFileError(
        f"{path}: cannot read as STL (neither binary STL, whose size must be 84 + 50 x "
        "facets bytes, nor ascii STL starting with 'solid')")



def precheck_off(path: Path) -> None:
    """Raise MeshFileError when an ascii OFF face references a missing vertex.

    Parameters
    ----------
    path : Path
        The OFF file.

    Raises
    ------
    MeshFileError
        When the header's counts are not integers, or a face references a
        vertex the file does not have.
    """
    with path.open("rb") as fh:
        lines = (ln.split(b"#", 1)[0].split() for ln in fh)
        lines = (ln for ln in lines if ln)
        try:
            first = next(lines)
        except StopIteration:
            return
        if first[0].upper().endswith(b"OFF"):
            if len(first) > 1 and first[1].upper() == b"BINARY":
                return
            first = first[1:] or next(lines, [])
        try:
            nv, nf = int(first[0]), int(first[1])
        except IndexError:
            return  # malformed header: pymeshlab reports it
        except ValueError:
            # pymeshlab would read "6\xff" as 6 and go on (fuzzer: a segfault later)
            raise MeshFileError(f"{path}: cannot read as OFF (the header's counts are not "
                                f"integers: {b' '.join(first[:3]).decode('latin-1')!r})") from None
        if nv < 0 or nf < 0:
            return
        size = path.stat().st_size
        if nv + nf > size:  # each element needs a line of at least 2 bytes
            raise MeshFileError(
                f"{path}: the OFF header declares {nv} vertices and {nf} faces, more than its "
                f"{size} bytes can hold; the file is truncated or its header is wrong")
        # Skip the vertex lines, then check all face indices at once.
        if sum(1 for _ in itertools.islice(lines, nv)) < nv:
            return
        rows = list(itertools.islice(lines, nf))
    try:
        counts = np.fromiter((int(r[0]) for r in rows), dtype=np.int64, count=len(rows))
        flat = np.fromiter((int(t) for r, k in zip(rows, counts) for t in r[1:1 + k]),
                           dtype=np.int64)
    except ValueError:
        raise MeshFileError(f"{path}: a face line holds non-integer indices") from None
    # after its k indices a face line may hold a colour (3 or 4 values >= 0); other
    # extra values made pymeshlab's reader crash (fuzzer: "3 0 2 4 -0.6")
    extra = [i for i, (r, k) in enumerate(zip(rows, counts))
             if len(r) > 1 + k and (len(r) - 1 - k not in (3, 4)
                                    or any(t.startswith(b"-") for t in r[1 + k:]))]
    if extra:
        r = rows[extra[0]]
        raise MeshFileError(
            f"{path}: face {extra[0] + 1} has {len(r) - 1 - int(r[0])} value(s) after its "
            f"{int(r[0])} indices; OFF allows only a colour there (3 or 4 values >= 0)")
    short = [i for i, (r, k) in enumerate(zip(rows, counts)) if k < 3 or len(r) < 1 + k]
    if short:
        r = rows[short[0]]
        # pymeshlab reads a face's corners across lines, past the end of the data
        raise MeshFileError(
            f"{path}: face {short[0] + 1} declares {int(r[0])} corners but its line lists "
            f"{len(r) - 1}; a face line is 'k i1 ... ik' with k >= 3")
    bad = (flat < 0) | (flat >= nv)
    if bad.any():
        raise MeshFileError(
            f"{path}: a face references vertex {int(flat[bad][0])} but the file has {nv} "
            f"vertices (valid indices are 0..{nv - 1})")



def _first_bad_vertex_line(path: Path) -> int | None:
    """Error path only: the line number of the first vertex with bad coordinates."""
    with path.open("rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            parts = raw.split()
            if not parts:
                continue
            if parts[0] == b"v":
                parts = parts[1:]
            elif not re.match(rb"^[-+0-9.naie]", parts[0], re.I):
                continue
            try:
                vals = [float(p) for p in parts[:3]]
            except ValueError:
                if parts and parts[0][:1] not in (b"f", b"#", b"e", b"p"):
                    return lineno
                continue
            if len(vals) == 3 and not all(np.isfinite(vals)):
                return lineno
    return None



def _first_out_of_range_obj_face(path: Path, nv: int) -> tuple[int, int] | None:
    """Error path only: (line, index) of the first OBJ face index outside the file."""
    with path.open("rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            parts = raw.split()
            if not parts or parts[0] != b"f":
                continue
            for tok in parts[1:]:
                try:
                    idx = int(tok.split(b"/")[0])
                except ValueError:
                    continue
                if idx > nv or idx < -nv or idx == 0:
                    return lineno, idx
    return None



def _stl_has_nonfinite(path: Path) -> bool:
    data = path.read_bytes()
    if len(data) >= 84:
        (n,) = struct.unpack("<I", data[80:84])
        if 84 + 50 * n == len(data):
            rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
            arr = np.frombuffer(data, dtype=rec, count=n, offset=84)
            return not np.isfinite(arr["v"]).all()
    # every coordinate parsed: '1e999' overflows to inf as it does in the reader
    coords = re.findall(rb"(?i)\bvertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
    try:
        values = np.array(coords, dtype=np.bytes_).astype(np.float64)
    except ValueError:
        return re.search(rb"(?i)\b(nan|inf)", data) is not None
    return not np.isfinite(values).all()
