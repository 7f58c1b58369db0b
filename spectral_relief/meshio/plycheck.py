"""Pre-check of PLY headers, before pymeshlab reads the file.

pymeshlab's PLY reader crashes (segmentation fault, found by the file fuzzer
of issue 17) on a header cut short, on an ``element`` line without a count,
and reads far beyond the data for counts larger than the file holds.
:func:`precheck_ply` parses the header strictly and checks that the body is
at least as long as the declared elements need (a face at least a
triangle), and says where a truncated file ends.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import MeshFileError

__all__ = ["PLY_TYPES", "PlyHeader", "precheck_ply"]

# PLY scalar types and their numpy codes (the byte order is added by the reader).
PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
             "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
             "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
             "float64": "f8"}
_SIZES = {name: int(code[1]) for name, code in PLY_TYPES.items()}
_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")


@dataclass(frozen=True)
class PlyHeader:
    """A parsed PLY header.

    Attributes
    ----------
    format : str
        ``ascii``, ``binary_little_endian`` or ``binary_big_endian``.
    elements : list of (name, count, properties)
        ``properties`` holds each property line's words after ``property``
        (``[type, name]`` or ``["list", count_type, index_type, name]``).
    start : int
        Byte offset of the data.
    """

    format: str
    elements: list
    start: int


def precheck_ply(path: Path) -> PlyHeader:
    """Parse the PLY header strictly and check that the body is long enough.

    Parameters
    ----------
    path : Path
        A PLY file.

    Returns
    -------
    PlyHeader

    Raises
    ------
    MeshFileError
        Missing ``end_header``, an unknown format or property type, an
        element line without a non-negative count, or a body shorter than
        the declared vertices and faces need.
    """
    with path.open("rb") as fh:
        head = fh.read(64 * 1024)
    m = re.search(rb"end_header[ \t]*\r?\n", head)
    if not head.startswith(b"ply") or m is None:
        raise MeshFileError(f"{path}: cannot read as PLY (no complete header: it must start "
                            "with 'ply' and end with an 'end_header' line)")
    header = head[:m.start()]
    odd = re.search(rb"[^\x20-\x7e\t\r\n]", header)
    if odd:
        # pymeshlab crashed on an element whose name held binary bytes (fuzzer)
        bad_line = header[:odd.start()].count(b"\n") + 1
        _fail(path, bad_line, f"a byte that is not printable text (0x{header[odd.start()]:02x})")
    lines = header.decode("ascii").split("\n")
    fmt: str | None = None
    elements: list[tuple[str, int, list]] = []  # (name, count, property word lists)
    for lineno, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) < 2 or words[1] not in _FORMATS:
                _fail(path, lineno, "an unknown PLY format")
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not re.fullmatch(r"[0-9]+", words[2]):
                _fail(path, lineno, "an 'element' line needs a name and a count >= 0")
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                _fail(path, lineno, "a property before any element")
            if len(words) == 5 and words[1] == "list":
                if words[2] not in _SIZES or words[3] not in _SIZES:
                    _fail(path, lineno, "an unknown property type")
            elif not (len(words) == 3 and words[1] in _SIZES):
                _fail(path, lineno, "a malformed property line")
            elements[-1][2].append(words[1:])
        else:
            _fail(path, lineno, f"an unknown header keyword {words[0]!r}")
    if fmt is None:
        raise MeshFileError(f"{path}: the PLY header has no 'format' line")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise MeshFileError(f"{path}: the PLY header declares no 'element vertex'")
    body = path.stat().st_size - m.end()
    if fmt == "ascii":
        # one line per element: count the data lines (an ASCII PLY is small)
        sizes = [[1] for _ in elements]
        have = _count_lines(path, m.end())
        what = "lines"
    else:
        sizes = [[_min_size(e[0], q) for q in e[2]] for e in elements]
        have = body
        what = "bytes"
    need = sum(e[1] * sum(sz) for e, sz in zip(elements, sizes))
    if need > have:
        counts = ", ".join(f"{e[1]:,} {e[0]}" for e in elements)
        raise MeshFileError(f"{path}: truncated PLY: the header promises {counts} (at least "
                            f"{need:,} {what} of data), but the file ends after {have:,} {what}, "
                            f"{_where(elements, sizes, have)}; re-export or re-copy the file")
    return PlyHeader(format=fmt, elements=elements, start=m.end())


def _min_size(element: str, prop: list) -> int:
    """Fewest bytes a property takes: a face's index list holds at least 3 indices."""
    if prop[0] != "list":
        return _SIZES[prop[0]]
    least = 3 if element == "face" and prop[3] in ("vertex_indices", "vertex_index") else 0
    return _SIZES[prop[1]] + least * _SIZES[prop[2]]


def _count_lines(path: Path, start: int) -> int:
    """Lines of data after the header (a last line without its newline counts)."""
    lines, last = 0, b"\n"
    with path.open("rb") as fh:
        fh.seek(start)
        while chunk := fh.read(1 << 20):
            lines += chunk.count(b"\n")
            last = chunk[-1:]
    return lines + (last != b"\n")


def _where(elements: list, sizes: list, have: int) -> str:
    """``"in vertex 20,001 of 35,947"``: the element the data stops in."""
    for (name, count, _), sz in zip(elements, sizes):
        per = sum(sz)
        if per * count > have:
            at = have // per + 1 if per else 1
            return f"in {name} {at:,} of {count:,}" + (
                "" if name != "face" or per == 1 else " (if all are triangles)")
        have -= per * count
    return "at its end"


def _fail(path: Path, lineno: int, what: str) -> None:
    raise MeshFileError(f"{path}: line {lineno} of the PLY header: {what}")
