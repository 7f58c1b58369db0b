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

To learn the renumbering, the encoder codes the mesh a second time, with
its vertices snapped to a 20-bit integer grid and Draco told that grid
(origin 0, range ``2**20 - 1``: one quantisation cell per unit), so that
the decoded positions are those integers exactly and a sort of their keys
matches them to the input vertices.  Where two input vertices share a grid
point (or Draco's quantisation does not give the integers back), the fine
coding of the true positions and a nearest-neighbour match (a k-d tree)
take over, as before.  Both codings must give the same faces (checked).
The two codings run at once on meshes of 100k vertices or more (the 1-bit
one, and the decoding that checks its faces, in a forked child: DracoPy
holds the GIL).  Draco also merges vertices with identical coordinates,
splits non-manifold vertices and drops vertices no face uses, so the
decoded mesh may have a different vertex count; the permutation says where
each decoded vertex came from.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from ..errors import DependencyError, MeshError, MeshFileError

__all__ = ["encode_connectivity", "decode_connectivity", "grid_points", "grid_match"]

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


def _encode(V: np.ndarray, F: np.ndarray, bits: int, grid: bool = False) -> bytes:
    if grid:  # V holds grid integers: one cell per unit, decoded exactly
        return bytes(_draco().encode(V, F, quantization_bits=bits, compression_level=LEVEL,
                                     quantization_range=float(2**bits - 1),
                                     quantization_origin=np.zeros(3)))
    return bytes(_draco().encode(V, F, quantization_bits=bits, compression_level=LEVEL))


def _faces(blob: bytes) -> np.ndarray:
    return np.asarray(_draco().decode(blob).faces, dtype=np.int64).reshape(-1, 3)


def _stored(V: np.ndarray, F: np.ndarray) -> tuple[bytes, bytes]:
    """Code the 1-bit blob that the file stores; return it and its decoded faces' bytes."""
    blob = _encode(V, F, 1)
    return blob, _faces(blob).tobytes()


def _two_encodings(V: np.ndarray, F: np.ndarray, Q: np.ndarray) -> tuple[bytes, bytes, bytes]:
    """Code the stored blob (and its faces' bytes) and the grid coding of ``Q``, on both cores.

    DracoPy holds the GIL, so the 1-bit coding runs in a forked child while
    this process codes the grid; where fork is unavailable, one after the
    other.  Draco is deterministic, so the bytes do not depend on it.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    if V.shape[0] < FORK_MIN_VERTICES or "fork" not in mp.get_all_start_methods():
        return *_stored(V, F), _encode(Q, F, _MAP_BITS, grid=True)
    global _FORKED
    _FORKED = (V, F)  # the child inherits the arrays: nothing to pickle
    try:
        with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork")) as ex:
            job = ex.submit(_stored_forked)
            fine = _encode(Q, F, _MAP_BITS, grid=True)
            return *job.result(), fine
    finally:
        _FORKED = None


_FORKED: tuple[np.ndarray, np.ndarray] | None = None


def _stored_forked() -> tuple[bytes, bytes]:
    return _stored(*cast("tuple[np.ndarray, np.ndarray]", _FORKED))


def grid_points(V: np.ndarray) -> np.ndarray:
    """Snap ``V`` to the ``2**20`` integer grid of its bounding cube (float64 integers)."""
    V = np.asarray(V, dtype=np.float64)
    if not V.size:
        return V.copy()
    lo = V.min(axis=0)
    span = float((V.max(axis=0) - lo).max()) or 1.0
    return np.floor((V - lo) * ((2**_MAP_BITS - 1) / span) + 0.5)


def grid_match(Q: np.ndarray, P: np.ndarray) -> np.ndarray | None:
    """Input vertex of every decoded grid point, by exact keys; None if not one-to-one.

    Parameters
    ----------
    Q : (n, 3) float array
        The input's grid points (:func:`grid_points`).
    P : (n', 3) float array
        Decoded grid points.

    Returns
    -------
    (n',) int64 array or None
        None when two input vertices share a grid point or a decoded point
        is not an input's grid point.
    """
    def key(X):
        Xi = X.astype(np.int64)
        return (Xi[:, 0] << (2 * _MAP_BITS)) | (Xi[:, 1] << _MAP_BITS) | Xi[:, 2]

    if not np.array_equal(P, np.rint(P)):
        return None
    kq = key(Q)
    o = np.argsort(kq, kind="stable")
    ks = kq[o]
    if ks.size > 1 and bool((ks[1:] == ks[:-1]).any()):
        return None
    kp = key(P)
    pos = np.minimum(np.searchsorted(ks, kp), max(ks.size - 1, 0))
    if ks.size == 0 or not np.array_equal(ks[pos], kp):
        return None
    return o[pos].astype(np.int64)


def _match(V: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Input vertex nearest to each decoded position, and the distance.

    A k-d tree built without balancing (faster to build, as fast to query
    on scan vertices) and queried on both cores.  Draco's own quantisation
    grid is not the one its header suggests to float64 (measured offsets up
    to 0.64 cells), so an exact key match on the true positions would miss.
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
    V = np.asarray(V, dtype=np.float64)
    Q = grid_points(V)
    try:
        blob, stored_faces, grid_blob = _two_encodings(V, F, Q)
        grid = _draco().decode(grid_blob)
    except Exception as exc:  # DracoPy raises its own EncodingFailedException and others
        raise MeshError(f"Draco cannot code this connectivity ({exc})") from exc
    faces = np.asarray(grid.faces, dtype=np.int64).reshape(-1, 3)
    perm = None
    if faces.tobytes() == stored_faces:
        perm = grid_match(Q, np.asarray(grid.points, dtype=np.float64))
    if perm is None:
        # Vertices that share a grid point (Draco merges them in the grid
        # coding): code the true positions and match the nearest.
        try:
            fine = _draco().decode(_encode(V, F, _MAP_BITS))
        except Exception as exc:
            raise MeshError(f"Draco cannot code this connectivity ({exc})") from exc
        faces = np.asarray(fine.faces, dtype=np.int64).reshape(-1, 3)
        if faces.tobytes() != stored_faces:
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
