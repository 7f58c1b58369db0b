"""Spectral compression of mesh geometry after Karni and Gotsman (2000).

The geometry is expressed in the eigenbasis of the **connectivity-only**
(uniform, ``M = I``) Laplacian, so the decoder, which knows the connectivity,
rebuilds the same basis and needs only the coefficients.  The first
coefficients of each coordinate are kept and quantised; the rest are dropped.

Large meshes are partitioned into patches of about ``patch_size`` vertices
(Karni and Gotsman use ~500) and each patch is coded in its own basis: the
patch bases are small dense eigenproblems, and no huge eigendecomposition is
needed.  The partition is computed from the connectivity alone (graph
farthest-point seeds, then graph Voronoi cells), so it is not stored.

Per patch and coordinate, the first (constant, "DC") coefficient is stored as
float32, and the others are quantised uniformly to ``bits`` bits in
``[-s, s]`` with the scale ``s = max |c|`` stored as float32.  Patch ``p``
keeps ``max(1, round(k * n_p / n))`` coefficients, ``k`` being the total
per coordinate.

File format ``.srz`` (little-endian)::

    magic   b"SRZ1"
    header  struct "<BBBxIIIII32s": version, bits, flags, n_vertices,
            n_faces, patch_size, n_patches, k, sha256 of the faces (int64 bytes)
    geometry
            u32 length, then the geometry block (zlib-compressed when flag
            bit 1 is set): per patch, float32 DC[3] and float32 scale[3];
            then all codes, bit-packed (``bits`` bits each, MSB first), in
            the order patch, coordinate, coefficient
    faces   (flag bit 0) u32 length, zlib of the faces as int32

Decoding is deterministic: the decoder computes the same patch bases with
the same code and one BLAS thread, so ``decode(encode(V))`` equals the
encoder's quantised reconstruction bit for bit (on the same machine and
library versions).
"""

from __future__ import annotations

import hashlib
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ._validate import check_mesh_arrays
from .errors import MeshFileError, ParameterError

__all__ = ["PatchBases", "patch_bases", "partition", "Encoded", "encode", "decode",
           "write_srz", "read_srz", "compress", "decompress", "kg_error", "rms_error"]

_MAGIC = b"SRZ1"
_VERSION = 1
_HEAD = struct.Struct("<BBBxIIIII32s")
_FLAG_FACES = 1
_FLAG_ZLIB = 2


def faces_hash(F: np.ndarray) -> bytes:
    """SHA-256 of the faces as int64 bytes (the connectivity reference)."""
    return hashlib.sha256(np.ascontiguousarray(F, dtype=np.int64).tobytes()).digest()


def partition(n: int, F: np.ndarray, *, patch_size: int = 1000) -> np.ndarray:
    """Patch label per vertex, from connectivity only.

    Graph farthest-point sampling picks ``round(n / patch_size)`` seeds (the
    first seed is vertex 0; a seed in every connected component, since
    unreached vertices are infinitely far), then every vertex joins its
    nearest seed in hops.  Deterministic.

    Returns
    -------
    (n,) int64 array of labels in ``[0, n_patches)``
    """
    from scipy.sparse.csgraph import dijkstra

    if patch_size < 16:
        raise ParameterError(f"patch_size must be >= 16, got {patch_size}")
    P = max(1, int(round(n / patch_size)))
    if P == 1:
        return np.zeros(n, dtype=np.int64)
    A = _adjacency(n, F)
    seeds = [0]
    dist = dijkstra(A, indices=0, unweighted=True)
    for _ in range(P - 1):
        s = int(np.argmax(dist))  # inf (another component) first, then farthest
        if dist[s] == 0:
            break
        seeds.append(s)
        # s is the farthest vertex, so no distance above dist[s] can shrink:
        # the search stops there (exact, and O(patch) instead of O(n) per seed).
        dist = np.minimum(dist, dijkstra(A, indices=s, unweighted=True, limit=dist[s]))
    _, _, sources = dijkstra(A, indices=seeds, unweighted=True, min_only=True,
                             return_predecessors=True)
    lookup = np.full(n, -1, dtype=np.int64)
    lookup[np.asarray(seeds)] = np.arange(len(seeds))
    labels = lookup[sources]
    labels[sources < 0] = 0  # isolated vertices: unreachable from every seed
    return labels


def _adjacency(n: int, F: np.ndarray) -> sp.csr_matrix:
    from .topology import unique_edges

    E = unique_edges(F)
    A = sp.coo_matrix((np.ones(E.shape[0]), (E[:, 0], E[:, 1])), shape=(n, n))
    return (A + A.T).tocsr()


@dataclass(frozen=True, eq=False)
class PatchBases:
    """The patch partition and each patch's uniform-Laplacian eigenbasis.

    Depends on the connectivity only; build once per mesh and reuse it for
    several encodings (different ``k`` and ``bits``).

    Attributes
    ----------
    labels : (n,) int array
        Patch of every vertex.
    members : list of (n_p,) int arrays
        Vertices of each patch, ascending.
    vectors : list of (n_p, j_p) float arrays
        Orthonormal eigenvectors, ascending eigenvalues, ``j_p <= n_p``.
    patch_size : int
    faces_sha256 : bytes
    """

    labels: np.ndarray
    members: list
    vectors: list
    patch_size: int
    faces_sha256: bytes = field(repr=False)

    @property
    def n_patches(self) -> int:
        return len(self.members)

    def coefficients_per_patch(self, k: int) -> np.ndarray:
        """How many coefficients each patch keeps for a total of ``k``."""
        n = self.labels.size
        sizes = np.array([m.size for m in self.members])
        mp = np.maximum(1, np.rint(k * sizes / n).astype(np.int64))
        return np.minimum(mp, np.array([v.shape[1] for v in self.vectors]))


def patch_bases(n: int, F, *, patch_size: int = 1000, max_coefficients: int | None = None) -> PatchBases:
    """Compute the partition and the patch bases of a connectivity.

    Parameters
    ----------
    n : int
        Number of vertices.
    F : (m, 3) int array
    patch_size : int
        Target vertices per patch.
    max_coefficients : int, optional
        Keep only this many eigenvectors per patch (memory); default all.
        The kept vectors do not depend on this value.
    """
    import scipy.linalg as la
    from threadpoolctl import threadpool_limits

    F = np.ascontiguousarray(F, dtype=np.int64)
    labels = partition(n, F, patch_size=patch_size)
    P = int(labels.max()) + 1 if n else 0
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(P + 1))
    members = [order[bounds[p]:bounds[p + 1]] for p in range(P)]
    A = _adjacency(n, F)
    vectors = []
    # One thread: the decoder must reproduce these vectors bit for bit.
    with threadpool_limits(limits=1):
        for idx in members:
            Ap = A[idx][:, idx].toarray()
            Lp = np.diag(Ap.sum(axis=1)) - Ap
            # All vectors from one driver, so a truncation never changes them.
            _, U = la.eigh(Lp, driver="evd")
            if max_coefficients is not None:
                U = U[:, :max_coefficients]
            # Canonical signs: largest |entry| positive (first occurrence; the
            # decoder runs the same code on the same numbers, so ties resolve alike).
            j = np.argmax(np.abs(U), axis=0)
            U = U * np.where(U[j, np.arange(U.shape[1])] < 0, -1.0, 1.0)
            vectors.append(np.ascontiguousarray(U))
    return PatchBases(labels, members, vectors, patch_size, faces_hash(F))


@dataclass(frozen=True, eq=False)
class Encoded:
    """An encoded geometry: what the ``.srz`` file holds, in arrays.

    Attributes
    ----------
    n_vertices, n_faces, bits, k, patch_size : int
    faces_sha256 : bytes
    dc : (P, 3) float32 array
    scale : (P, 3) float32 array
    codes : (c,) uint32 array
        Quantised coefficients, offset to be non-negative.
    reconstruction : (n, 3) float array or None
        The encoder's dequantised reconstruction (what decode returns).
    """

    n_vertices: int
    n_faces: int
    bits: int
    k: int
    patch_size: int
    faces_sha256: bytes
    dc: np.ndarray
    scale: np.ndarray
    codes: np.ndarray
    reconstruction: np.ndarray | None = None


def _levels(bits: int) -> int:
    return (1 << (bits - 1)) - 1  # symmetric: codes -q..q, so 0 is exact


def encode(V, F, *, k: int, bits: int = 10, patch_size: int = 1000,
           bases: PatchBases | None = None) -> Encoded:
    """Karni-Gotsman encoding of the vertex coordinates.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    k : int
        Coefficients kept per coordinate, summed over patches (``1 <= k <= n``).
    bits : int
        Bits per quantised coefficient, 2..24.
    patch_size : int
    bases : PatchBases, optional
        Precomputed :func:`patch_bases` of this connectivity.

    Returns
    -------
    Encoded
        With ``reconstruction`` set.
    """
    V, F = check_mesh_arrays(V, F)
    n = V.shape[0]
    if not 2 <= int(bits) <= 24:
        raise ParameterError(f"bits must be in [2, 24], got {bits}")
    if not 1 <= int(k) <= n:
        raise ParameterError(f"k must be in [1, {n}], got {k}")
    if bases is None:
        bases = patch_bases(n, F, patch_size=patch_size)
    elif bases.faces_sha256 != faces_hash(F) or bases.labels.size != n:
        raise ParameterError("bases were computed for another connectivity")
    q = _levels(bits)
    mp = bases.coefficients_per_patch(k)
    P = bases.n_patches
    dc = np.zeros((P, 3), np.float32)
    scale = np.zeros((P, 3), np.float32)
    codes = []
    out = np.zeros((n, 3))
    for p, (idx, U) in enumerate(zip(bases.members, bases.vectors)):
        Up = U[:, :mp[p]]
        c = Up.T @ V[idx]  # (m_p, 3); M = I for the uniform Laplacian
        dc[p] = c[0].astype(np.float32)
        ac = c[1:]
        s = np.abs(ac).max(axis=0) if ac.size else np.zeros(3)
        scale[p] = s.astype(np.float32)
        sf = scale[p].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            qc = np.where(sf > 0, np.rint(ac / np.where(sf > 0, sf, 1.0) * q), 0.0)
        qc = np.clip(qc, -q, q).astype(np.int64)
        codes.append((qc.T + q).reshape(-1))  # coordinate-major within a patch
        out[idx] = _patch_reconstruct(Up, dc[p], sf, qc, q)
    codes = np.concatenate(codes).astype(np.uint32) if codes else np.zeros(0, np.uint32)
    return Encoded(n, F.shape[0], int(bits), int(k), bases.patch_size, bases.faces_sha256,
                   dc, scale, codes, out)


def _patch_reconstruct(Up, dc, sf, qc, q) -> np.ndarray:
    c = np.empty((Up.shape[1], 3))
    c[0] = dc.astype(np.float64)
    c[1:] = qc.astype(np.float64) * (sf / q)
    return Up @ c


def decode(enc: Encoded, F, *, bases: PatchBases | None = None) -> np.ndarray:
    """Vertex coordinates from an :class:`Encoded` and the connectivity.

    Raises
    ------
    ParameterError
        When ``F`` is not the connectivity the geometry was encoded with.
    """
    F = np.ascontiguousarray(F, dtype=np.int64)
    if faces_hash(F) != enc.faces_sha256:
        raise ParameterError("the faces do not match the connectivity the file was encoded with")
    n = enc.n_vertices
    if bases is None:
        bases = patch_bases(n, F, patch_size=enc.patch_size)
    q = _levels(enc.bits)
    mp = bases.coefficients_per_patch(enc.k)
    expected = int(3 * np.maximum(mp - 1, 0).sum())
    if enc.codes.size != expected or enc.dc.shape != (bases.n_patches, 3):
        raise ParameterError(f"corrupt geometry: {enc.codes.size} codes for {expected} coefficients")
    out = np.zeros((n, 3))
    pos = 0
    for p, (idx, U) in enumerate(zip(bases.members, bases.vectors)):
        m = int(mp[p])
        cnt = 3 * (m - 1)
        qc = (enc.codes[pos:pos + cnt].astype(np.int64) - q).reshape(3, m - 1).T
        pos += cnt
        out[idx] = _patch_reconstruct(U[:, :m], enc.dc[p], enc.scale[p].astype(np.float64), qc, q)
    return out


# ---------------------------------------------------------------------------
# The file


def _pack(codes: np.ndarray, bits: int) -> bytes:
    shifts = np.arange(bits - 1, -1, -1, dtype=np.uint32)
    b = ((codes[:, None] >> shifts) & 1).astype(np.uint8)
    return np.packbits(b.reshape(-1)).tobytes()


def _unpack(data: bytes, bits: int, count: int) -> np.ndarray:
    b = np.unpackbits(np.frombuffer(data, np.uint8))[: count * bits].reshape(count, bits)
    w = (1 << np.arange(bits - 1, -1, -1)).astype(np.uint32)
    return (b.astype(np.uint32) * w).sum(axis=1).astype(np.uint32)


def write_srz(enc: Encoded, path, *, faces=None) -> dict:
    """Write an encoding to ``path`` atomically.

    Parameters
    ----------
    enc : Encoded
    path : path-like
    faces : (m, 3) int array, optional
        Embed the connectivity (zlib), so the file decodes on its own.
        Without it the file references the connectivity by its SHA-256.

    Returns
    -------
    dict
        ``bytes`` (file size), ``geometry_bytes`` (header and geometry, the
        connectivity excluded), ``bits_per_vertex`` (geometry bits / n).
    """
    from .io import atomic_path

    geo = enc.dc.astype("<f4").tobytes() + enc.scale.astype("<f4").tobytes() + _pack(enc.codes, enc.bits)
    flags = 0
    z = zlib.compress(geo, 9)
    if len(z) < len(geo):
        geo, flags = z, flags | _FLAG_ZLIB
    fblock = b""
    if faces is not None:
        F = np.ascontiguousarray(faces, dtype=np.int64)
        if faces_hash(F) != enc.faces_sha256:
            raise ParameterError("faces given to write_srz are not the encoded connectivity")
        fz = zlib.compress(F.astype("<i4").tobytes(), 9)
        fblock = struct.pack("<I", len(fz)) + fz
        flags |= _FLAG_FACES
    head = _MAGIC + _HEAD.pack(_VERSION, enc.bits, flags, enc.n_vertices, enc.n_faces,
                               enc.patch_size, enc.dc.shape[0], enc.k, enc.faces_sha256)
    body = head + struct.pack("<I", len(geo)) + geo
    with atomic_path(Path(path)) as tmp:
        Path(tmp).write_bytes(body + fblock)
    return {"bytes": len(body) + len(fblock), "geometry_bytes": len(body),
            "bits_per_vertex": 8.0 * len(body) / max(enc.n_vertices, 1)}


def read_srz(path) -> tuple[Encoded, np.ndarray | None]:
    """Read a ``.srz`` file: the encoding and the embedded faces (or None)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MeshFileError(f"{path}: cannot read ({exc.strerror})") from exc
    if data[:4] != _MAGIC or len(data) < 4 + _HEAD.size + 4:
        raise MeshFileError(f"{path}: not a .srz file (bad magic)")
    version, bits, flags, n, m, psize, P, k, fh = _HEAD.unpack_from(data, 4)
    if version != _VERSION:
        raise MeshFileError(f"{path}: .srz version {version} is not supported (expected {_VERSION})")
    if not (2 <= bits <= 24 and 1 <= P <= max(n, 1) and 0 <= k <= n and n >= 1):
        raise MeshFileError(f"{path}: corrupt .srz header (bits={bits}, vertices={n}, "
                            f"patches={P}, coefficients={k})")
    pos = 4 + _HEAD.size
    (glen,) = struct.unpack_from("<I", data, pos)
    pos += 4
    geo = data[pos:pos + glen]
    pos += glen
    try:
        if flags & _FLAG_ZLIB:
            geo = zlib.decompress(geo)
        dc = np.frombuffer(geo, "<f4", 3 * P).reshape(P, 3).astype(np.float32)
        scale = np.frombuffer(geo, "<f4", 3 * P, 12 * P).reshape(P, 3).astype(np.float32)
        packed = geo[24 * P:]
        count = len(packed) * 8 // bits if bits else 0
        codes = _unpack(packed, bits, count)
        faces = None
        if flags & _FLAG_FACES:
            (flen,) = struct.unpack_from("<I", data, pos)
            raw = zlib.decompress(data[pos + 4:pos + 4 + flen])
            faces = np.frombuffer(raw, "<i4").reshape(m, 3).astype(np.int64)
    except (zlib.error, ValueError, struct.error) as exc:
        raise MeshFileError(f"{path}: corrupt .srz file ({exc})") from exc
    enc = Encoded(n, m, bits, k, psize, fh, dc, scale, codes)
    return enc, faces


def _trim_codes(enc: Encoded, bases: PatchBases) -> Encoded:
    # Bit packing pads to whole bytes: drop the padding codes.
    need = int(3 * np.maximum(bases.coefficients_per_patch(enc.k) - 1, 0).sum())
    from dataclasses import replace

    return replace(enc, codes=enc.codes[:need])


def compress(V, F, path, *, k: int, bits: int = 10, patch_size: int = 1000,
             embed_faces: bool = True, bases: PatchBases | None = None) -> dict:
    """Encode and write a ``.srz`` file; report rate and distortion.

    Returns
    -------
    dict
        ``bits_per_vertex`` (geometry), ``bytes``, ``rms_error`` (RMS vertex
        distance / bounding-box diagonal), ``kg_error`` (Karni-Gotsman),
        ``n_patches``, ``k``, ``bits``; and ``reconstruction`` (n, 3).
    """
    V, F = check_mesh_arrays(V, F)
    if bases is None:
        bases = patch_bases(V.shape[0], F, patch_size=patch_size)
    enc = encode(V, F, k=k, bits=bits, bases=bases)
    rep = write_srz(enc, path, faces=F if embed_faces else None)
    rec = enc.reconstruction
    return {**rep, "rms_error": rms_error(V, rec), "kg_error": kg_error(V, rec, F),
            "n_patches": bases.n_patches, "k": int(k), "bits": int(bits), "reconstruction": rec}


def decompress(path, *, faces=None) -> tuple[np.ndarray, np.ndarray]:
    """Decode a ``.srz`` file to ``(V, F)``.

    Parameters
    ----------
    faces : (m, 3) int array, optional
        The connectivity, required when the file does not embed it.
    """
    enc, embedded = read_srz(path)
    F = embedded if embedded is not None else faces
    if F is None:
        raise ParameterError(f"{path} does not embed its connectivity: give the faces "
                             "(decompress --connectivity MESH)")
    F = np.ascontiguousarray(F, dtype=np.int64)
    if faces_hash(F) != enc.faces_sha256:
        raise ParameterError(f"{path}: the given connectivity is not the one this file was encoded with")
    bases = patch_bases(enc.n_vertices, F, patch_size=enc.patch_size)
    return decode(_trim_codes(enc, bases), F, bases=bases), F


# ---------------------------------------------------------------------------
# Errors


def rms_error(V, V2) -> float:
    """RMS vertex distance divided by the bounding-box diagonal of ``V``."""
    V = np.asarray(V, float)
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    return float(np.sqrt(np.mean(np.sum((V - np.asarray(V2, float)) ** 2, axis=1))) / diag)


def _geometric_laplacian(V, E) -> np.ndarray:
    n = V.shape[0]
    w = 1.0 / np.maximum(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1), 1e-300)
    W = sp.coo_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n)).tocsr()
    s = np.asarray(W.sum(axis=1)).ravel()
    s[s == 0] = 1.0
    return V - (W @ V) / s[:, None]


def kg_error(V, V2, F) -> float:
    """Karni-Gotsman error ``(|V - V2| + |GL(V) - GL(V2)|) / (2 n)``.

    ``GL`` is the geometric Laplacian with inverse-edge-length weights (each
    mesh with its own lengths); norms are Frobenius norms over all vertices.
    """
    from .topology import unique_edges

    V = np.asarray(V, float)
    V2 = np.asarray(V2, float)
    E = unique_edges(F)
    n = V.shape[0]
    return float((np.linalg.norm(V - V2) + np.linalg.norm(_geometric_laplacian(V, E) - _geometric_laplacian(V2, E))) / (2 * n))
