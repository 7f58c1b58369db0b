"""Binary PLY and STL writers in numpy: the geometry of a triangle mesh, fast.

pymeshlab took 8 s to write a 2.2M-vertex mesh in either format (a copy into
a MeshSet, then VCG's writer); these write the same content (PLY: double
coordinates and ``uchar int`` face lists, as MeshLab writes them; STL: float32
facets with unit normals) in one buffer each.  :func:`spectral_relief.meshio.io.save`
uses them for binary output; text formats stay with pymeshlab.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..meshops.normals import face_normals

__all__ = ["write_ply_binary", "write_stl_binary"]


def write_ply_binary(path: Path, V: np.ndarray, F: np.ndarray) -> None:
    """Write ``(V, F)`` as little-endian binary PLY (double x y z, uchar int lists).

    Parameters
    ----------
    path : Path
    V : (n, 3) float array
    F : (m, 3) int array
    """
    V = np.ascontiguousarray(V, dtype="<f8")
    F = np.asarray(F)
    header = ("ply\nformat binary_little_endian 1.0\ncomment spectral_relief\n"
              f"element vertex {V.shape[0]}\nproperty double x\nproperty double y\n"
              f"property double z\nelement face {F.shape[0]}\n"
              "property list uchar int vertex_indices\nend_header\n").encode("ascii")
    faces = np.empty(F.shape[0], dtype=[("k", "u1"), ("v", "<i4", 3)])
    faces["k"] = 3
    faces["v"] = F
    with open(path, "wb") as fh:
        fh.write(header)
        fh.write(V.tobytes())
        fh.write(faces.tobytes())


def write_stl_binary(path: Path, V: np.ndarray, F: np.ndarray) -> None:
    """Write ``(V, F)`` as binary STL.

    An 80-byte header, the count, one 50-byte record per facet (unit normal,
    three corners, float32).

    Parameters
    ----------
    path : Path
    V : (n, 3) float array
    F : (m, 3) int array
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    rec = np.zeros(F.shape[0], dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    # chunks of 256k faces: small temporaries are recycled (whole-array ones
    # took 5.5 s for 4.4M faces, mostly fresh pages)
    for a in range(0, F.shape[0], 1 << 18):
        f = F[a:a + (1 << 18)]
        chunk = rec[a:a + f.shape[0]]
        chunk["n"] = face_normals(V, f)  # zero-area facets get a zero normal
        chunk["v"] = V[f]                                  # (c, 3, 3)
    with open(path, "wb") as fh:
        fh.write(b"binary STL written by spectral_relief".ljust(80, b" "))
        fh.write(np.uint32(F.shape[0]).tobytes())
        fh.write(rec.tobytes())
