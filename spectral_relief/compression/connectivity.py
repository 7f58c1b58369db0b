"""Connectivity coding through Draco's Edgebreaker (the DracoPy adapter).

The faces are coded by Draco with one-bit positions; the spectral coder
carries the geometry.  Draco renumbers the vertices in its traversal order,
and that order is the order of the spectral coefficients: the decoder's
mesh is Draco's.  The level is 7 (Draco's standard Edgebreaker): its
valence-driven variant (levels 9-10, what ``.srz`` used before) spends more
bits on every shared mesh (horse 1.61 against 1.54 bits per vertex, homer
1.48 against 1.39, the 0.56M-vertex bunny 0.24 against 0.21) and decodes
slower (0.19 against 0.12 s of CPU at 0.56M vertices).  The decoder reads
any level.  The traversal does not depend on the position bits.

To learn the renumbering, the encoder codes the mesh a second time with
20-bit positions, decodes it and matches the decoded positions to the input
(nearest neighbour); it checks that both codings give the same faces.
The two codings run at once on meshes of 100k vertices or more (the
1-bit one in a forked child: DracoPy holds the GIL).
Draco also merges vertices with identical coordinates, splits non-manifold
vertices and drops vertices no face uses, so the decoded mesh may have a
different vertex count; the permutation says where each decoded vertex came
from.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from ..errors import DependencyError, MeshError, MeshFileError

__all__ = ["encode_connectivity", "decode_connectivity"]

LEVEL = 7
#: Below this many vertices Draco's two codings run one after the other (a
#: fork costs more than the second coding saves).
FORK_MIN_VERTICES = 100_000
_MAP_BITS = 20


def _draco():
    try:
        import DracoPy
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise DependencyError(
            "the .srz connectivity coder needs DracoPy (pip install DracoPy)") from exc
    return DracoPy


def _encode(V: np.ndarray, F: np.ndarray, bits: int) -> bytes:
    return bytes(_draco().encode(V, F, quantization_bits=bits, compression_level=LEVEL))


def _two_encodings(V: np.ndarray, F: np.ndarray) -> tuple[bytes, bytes]:
    """Code the 1-bit blob (stored) and the fine one (for the vertex map), on both cores.

    DracoPy holds the GIL, so the 1-bit coding runs in a forked child while
    this process codes the fine one; where fork is unavailable, one after
    the other.  Draco is deterministic, so the bytes do not depend on it.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    if V.shape[0] < FORK_MIN_VERTICES or "fork" not in mp.get_all_start_methods():
        return _encode(V, F, 1), _encode(V, F, _MAP_BITS)
    global _FORKED
    _FORKED = (V, F)  # the child inherits the arrays: nothing to pickle
    try:
        with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork")) as ex:
            job = ex.submit(_encode_forked)
            fine = _encode(V, F, _MAP_BITS)
            return job.result(), fine
    finally:
        _FORKED = None


_FORKED: tuple[np.ndarray, np.ndarray] | None = None


def _encode_forked() -> bytes:
    return _encode(*cast("tuple[np.ndarray, np.ndarray]", _FORKED), 1)


def _match(V: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Input vertex nearest to each decoded position, and the distance.

    A k-d tree built without balancing (faster to build, as fast to query
    on scan vertices) and queried on both cores.  Draco's own quantisation
    grid is not the one its header suggests to float64 (measured offsets up
    to 0.64 cells), so an exact key match would miss.
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(V, balanced_tree=False, compact_nodes=False)
    d, perm = tree.query(P, workers=2)
    return perm.astype(np.int64), d


def encode_connectivity(V: np.ndarray, F: np.ndarray) -> tuple[bytes, np.ndarray, np.ndarray]:
    """Draco-code the faces.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    blob : bytes
        The Draco bitstream (one-bit positions).
    perm : (n', ) int64 array
        Input vertex of each decoded vertex.
    faces : (m', 3) int64 array
        The decoded faces (what the decoder will see).

    Raises
    ------
    MeshError
        When Draco cannot code the mesh.
    """
    D = _draco()
    try:
        blob, fine_blob = _two_encodings(V, F)
        fine = D.decode(fine_blob)
    except Exception as exc:  # DracoPy raises its own EncodingFailedException and others
        raise MeshError(f"Draco cannot code this connectivity ({exc})") from exc
    faces = decode_connectivity(blob)[1]
    if not np.array_equal(faces, np.asarray(fine.faces, dtype=np.int64)):
        raise MeshError("Draco's vertex order depends on the position bits for this mesh; "
                        "use connectivity='external'")
    P = np.asarray(fine.points, dtype=np.float64)
    perm, d = _match(V, P)
    tol = 4.0 * float(np.ptp(V, axis=0).max()) * 2.0 ** -_MAP_BITS
    if P.shape[0] and float(d.max()) > tol:
        raise MeshError("cannot match Draco's decoded vertices to the input")
    return blob, perm, faces


def decode_connectivity(blob: bytes) -> tuple[int, np.ndarray]:
    """``(n_vertices, faces)`` of a Draco blob written by :func:`encode_connectivity`."""
    D = _draco()
    try:
        mesh = D.decode(bytes(blob))
    except Exception as exc:
        raise MeshFileError(f"corrupt connectivity block ({exc})") from exc
    faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    return int(len(mesh.points)), faces
