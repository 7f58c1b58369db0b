"""A numpy reader for the plain binary PLY triangle mesh, before pymeshlab.

pymeshlab took 5.9 s to read the 2.2M-vertex bunny (111 MB, binary); the
arrays themselves are two fixed-layout blocks that numpy reads in a fraction
of a second.  :func:`read_simple_ply` reads a file only when it is exactly
that case and what pymeshlab would return is certain:

- binary (either byte order), a ``vertex`` element then a ``face`` element,
  nothing else;
- vertex properties all scalar, with ``x``, ``y``, ``z`` of type float or
  double (other scalar properties are skipped);
- a face element with one list property (``vertex_indices`` or
  ``vertex_index``) and every face a triangle;
- the file's size is the header plus exactly those bytes; every coordinate is
  finite; every index is in range and no face repeats a vertex.

Big-endian doubles are read as written (pymeshlab 2025.7 mangles them: a
test checks both byte orders).  Anything else returns None, and
:func:`spectral_relief.meshio.io.load` goes through pymeshlab (which splits
polygons, and drops NaN vertices and faces with a repeated vertex: io.load
reports those).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MeshFileError
from ..mesh import Mesh
from .plycheck import PLY_TYPES as _TYPES
from .plycheck import PlyHeader, precheck_ply

__all__ = ["read_simple_ply"]


def read_simple_ply(path, header: PlyHeader | None = None, *, name: str | None = None):
    """Read a plain binary triangle PLY into a :class:`~spectral_relief.mesh.Mesh`, or None.

    ``header``: the file's header as :func:`~spectral_relief.meshio.plycheck.precheck_ply`
    parsed it (parsed here when not given).  None means the file is not the
    plain case described in the module notes (or is malformed): read it the
    general way.

    Parameters
    ----------
    path : str or Path
        The PLY file.
    header : PlyHeader, optional
        Its parsed header.
    name : str, optional
        The name given to the mesh.

    Returns
    -------
    Mesh or None
    """
    path = Path(path)
    if header is None:
        try:
            header = precheck_ply(path)
        except MeshFileError:
            return None
    fmt, elements, start = header.format, header.elements, header.start
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None or [e[0] for e in elements] != ["vertex", "face"]:
        return None
    (_, nv, vprops), (_, nf, fprops) = elements
    vfields: list[tuple[str, str]] = []  # (name, numpy type code)
    for p in vprops:
        if len(p) != 2 or p[0] not in _TYPES or p[1] in (f[0] for f in vfields):
            return None
        vfields.append((p[1], order + _TYPES[p[0]]))
    names = [f[0] for f in vfields]
    if not {"x", "y", "z"} <= set(names) or any(
            dict(vfields)[c][1:] not in ("f4", "f8") for c in "xyz"):
        return None
    if len(fprops) != 1 or len(fprops[0]) != 4 or fprops[0][0] != "list" \
            or fprops[0][3] not in ("vertex_indices", "vertex_index"):
        return None
    count_t, index_t = _TYPES.get(fprops[0][1]), _TYPES.get(fprops[0][2])
    if count_t is None or index_t is None or index_t[0] not in "iu" or count_t[0] not in "iu":
        return None
    vdt = np.dtype(vfields)
    fdt = np.dtype([("n", order + count_t), ("i", order + index_t, (3,))])
    if path.stat().st_size != start + nv * vdt.itemsize + nf * fdt.itemsize:
        return None  # not all triangles, or trailing data: the general reader decides
    with path.open("rb") as fh:
        fh.seek(start)
        vert = np.fromfile(fh, dtype=vdt, count=nv)
        face = np.fromfile(fh, dtype=fdt, count=nf)
    if vert.shape[0] != nv or face.shape[0] != nf or nv == 0 or nf == 0:
        return None
    if not np.all(face["n"] == 3):
        return None
    V = np.empty((nv, 3))
    for k, c in enumerate("xyz"):
        V[:, k] = vert[c]
    F = face["i"].astype(np.int64)
    if not np.isfinite(V).all() or F.min() < 0 or F.max() >= nv:
        return None
    if np.any((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])):
        return None
    return Mesh(V, F, name=name)
