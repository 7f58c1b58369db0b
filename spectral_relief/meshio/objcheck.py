"""Pre-check of OBJ face indices, before pymeshlab reads the file.

pymeshlab's OBJ reader does not check face indices: a face naming vertex
``n + 1`` or ``999999`` (or a relative index reaching before the first
vertex) makes it read outside its vertex array, and the process dies with a
segmentation fault later (issue 17).  :func:`precheck_obj` resolves every
face's vertex indices the way the OBJ format defines them (1-based; negative
indices count back from the last vertex defined before the face line) and
raises :class:`MeshError` naming the line when one does not name a vertex
defined before it.  Faces referring to vertices defined further down would be
dropped silently by the reader, so they are an error too.

The common file (all ``v`` lines, then all ``f`` lines, positive indices) is
checked with a few regular expressions and one numpy conversion; only files
with relative indices or interleaved vertex and face lines take the per-line
path.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import cast

import numpy as np

from ..errors import MeshError, MeshFileError

__all__ = ["precheck_obj"]

_LINE_V = re.compile(rb"(?m)^[ \t]*v[ \t]")
_LINE_F = re.compile(rb"(?m)^[ \t]*f[ \t]([^\r\n#]*)")
# the vertex part of each corner: the text before the first '/'
_CORNER = re.compile(rb"(?m)(?:^|(?<=[ \t]))([^ \t/\r\n]+)[^ \t\r\n]*")
_INT = re.compile(rb"^[-+]?[0-9]+$")


def precheck_obj(path: Path) -> None:
    """Raise unless every OBJ face index names a vertex defined before its line.

    Parameters
    ----------
    path : Path
        An OBJ file.

    Raises
    ------
    MeshError
        A face index is 0, beyond the vertices defined so far, or a negative
        index reaching before the first vertex; the message names the line.
    MeshFileError
        A face corner whose vertex index is not an integer.
    """
    data = path.read_bytes()
    faces = _LINE_F.findall(data)
    if not faces:
        return
    corners = np.fromiter((len(f.split()) for f in faces), dtype=np.int64, count=len(faces))
    if corners.min() < 3:
        short = int(corners.min())
        line = _line_of(data, lambda parts: len(parts) - 1 == short)
        raise MeshFileError(
            f"{path}: line {line}: a face with {short} corner(s); a face needs at least 3")
    heads = _CORNER.findall(b"\n".join(faces))
    if not heads:
        return
    try:
        idx = np.array(heads).astype(np.int64)
    except (ValueError, OverflowError):
        bad = next((h for h in heads if not _INT.match(h) or abs(int(h)) >= 2**62), heads[0])
        line = _line_of(data, lambda parts: any(p.split(b"/")[0] == bad for p in parts[1:]))
        raise MeshFileError(
            f"{path}: line {line}: a face names vertex {bad.decode('latin-1')!r}, which is not "
            "a vertex number; fix the face line") from None
    first_f = cast("re.Match[bytes]", _LINE_F.search(data)).start()
    n_before_first = len(_LINE_V.findall(data, 0, first_f))
    n_total = len(_LINE_V.findall(data))
    if idx.min() >= 1 and idx.max() <= n_before_first:
        return  # every index valid wherever its face line is
    if idx.min() >= 1 and idx.max() <= n_total and n_before_first == n_total:
        return
    _check_per_line(path, data, n_total)


def _check_per_line(path: Path, data: bytes, n_total: int) -> None:
    """Slow path: follow the file line by line (relative or forward indices)."""
    seen = 0
    for lineno, raw in enumerate(data.split(b"\n"), start=1):
        parts = raw.split(b"#", 1)[0].split()
        if not parts:
            continue
        if parts[0] == b"v":
            seen += 1
            continue
        if parts[0] != b"f":
            continue
        for tok in parts[1:]:
            i = int(tok.split(b"/", 1)[0])
            resolved = i if i > 0 else seen + 1 + i
            if i == 0 or resolved < 1 or resolved > seen:
                if i == 0:
                    why = "vertex 0 (OBJ numbers vertices from 1)"
                elif i < 0:
                    why = (f"relative vertex {i}, before the first vertex "
                           f"({seen} vertices are defined above this line)")
                elif i <= n_total:
                    why = (f"vertex {i}, which is defined only after this line "
                           f"({seen} vertices above it)")
                else:
                    why = f"vertex {i} but the file has {n_total} vertices"
                raise MeshError(f"{path}: line {lineno}: a face references {why}; fix the face "
                                "indices in the file")


def _line_of(data: bytes, is_bad) -> int | None:
    """Error path only: the number of the first face line for which ``is_bad(parts)``."""
    for lineno, raw in enumerate(data.split(b"\n"), start=1):
        parts = raw.split(b"#", 1)[0].split()
        if parts and parts[0] == b"f" and is_bad(parts):
            return lineno
    return None
