"""Small text helpers of job files: sizes ("4GiB") and the line of a key.

``tomllib`` does not report positions, so error messages find the line of a
key with :func:`find_line`; :func:`parse_size` reads memory limits.
"""

from __future__ import annotations

import re
from typing import Any

from ..errors import ParameterError

__all__ = ["parse_size", "find_line"]


# ---------------------------------------------------------------------------
# Sizes


_SIZE_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*([KMGT]i?B|B)?\s*$", re.IGNORECASE)
_UNITS = {"b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12,
          "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


def parse_size(value: Any) -> int:
    """Bytes from ``"4GiB"``, ``"500MB"``, ``"2.5 GiB"`` or a plain number of bytes.

    Parameters
    ----------
    value : str, int or float
        A number with an optional unit (B, KB, MB, GB, TB decimal; KiB, MiB,
        GiB, TiB binary; any case), or a number of bytes.

    Returns
    -------
    int
        Bytes, rounded down.

    Raises
    ------
    ParameterError
        When the value is a bool, is not a size, or is not positive.
    """
    if isinstance(value, bool):
        raise ParameterError(f"not a size: {value!r} (write e.g. \"4GiB\")")
    if isinstance(value, (int, float)):
        if value <= 0:
            raise ParameterError(f"a size must be positive, got {value!r}")
        return int(value)
    m = _SIZE_RE.match(str(value))
    if not m:
        raise ParameterError(f"not a size: {value!r} (write e.g. \"4GiB\" or \"500MB\")")
    n = float(m.group(1)) * _UNITS[(m.group(2) or "b").lower()]
    if n <= 0:
        raise ParameterError(f"a size must be positive, got {value!r}")
    return int(n)


# ---------------------------------------------------------------------------
# Finding the line of a key (tomllib does not report positions)


_HEADER_RE = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\" ]+?)\s*\]\]?\s*(#.*)?$")
_KEY_RE = re.compile(r"^\s*(\"[^\"]*\"|'[^']*'|[A-Za-z0-9_\-]+)\s*=")


def find_line(text: str, table: str | None, key: str | None, index: int = 0) -> int:
    """Line of ``key`` in the ``index``-th ``[table]``/``[[table]]`` (0 when not found).

    ``table=None`` means the top level (before any header).  A scan of the text
    is enough here: job files are small and keys are simple.

    Parameters
    ----------
    text : str
        The job file's text.
    table : str or None
        Table name (dotted as in the header), or None for the top level.
    key : str or None
        Key to find; None finds the table's header line.
    index : int
        Which occurrence of the table (0 for the first ``[[table]]``).

    Returns
    -------
    int
        1-based line number: the key's line, else the table's header line,
        else 0.
    """
    count: dict[str, int]
    current, count = None, {}
    header_line = 0
    for no, raw in enumerate(text.splitlines(), start=1):
        h = _HEADER_RE.match(raw)
        if h:
            name = h.group(2).strip().strip('"')
            count[name] = count.get(name, -1) + 1
            current = (name, count[name])
            if key is None and current == (table, index):
                return no
            if current == (table, index):
                header_line = no
            continue
        if key is None:
            continue
        k = _KEY_RE.match(raw)
        if k and k.group(1).strip("\"'") == key:
            if (table is None and current is None) or current == (table, index):
                return no
    return header_line
