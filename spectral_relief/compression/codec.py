"""Karni-Gotsman spectral geometry coding into ``.srz`` files.

Pipeline (encoder; the decoder runs the same steps from the file):

1. Connectivity: Draco's Edgebreaker (:mod:`.connectivity`); its vertex order
   is the order the geometry is coded in.  Or ``connectivity="external"``:
   the faces stay with the caller and only their SHA-256 is stored.
2. Patches and bases from the faces alone (:mod:`.patches`): regions grown
   from evenly spaced seeds (:mod:`.regions`, version 4; versions 2 and 3
   bisect, :mod:`.bisection`); a patch that keeps one coefficient has the
   constant vector as its basis, no eigensolve (version 3 on).
3. Per patch, the first ``m_p = round(k n_p / n)`` coefficients
   ``C_p = U_p^T V_p`` (orthonormal basis, so a coefficient error is a
   vertex error of the same size), quantised with one uniform step
   ``Delta = diagonal / 2**bits`` for every coefficient.  With an orthonormal
   basis the same step everywhere is what minimises the squared error for a
   given entropy; the bits a band receives then follow from its coefficients'
   size (high frequencies are small, most round to zero and cost a small
   fraction of a bit).
4. Order: the constant (DC) coefficients of all patches, then all others by
   ascending eigenvalue over all patches, so a prefix of the file is a
   coarser mesh everywhere.  Chunks of growing size (x1.5), each range coded
   (:mod:`.coder`); DC values are coded as differences from a prediction by
   the neighbouring patches (:mod:`.dcpredict`; before version 4, by the
   previous patch's mean position).
5. Reconstruction ``V_p = U_p (Q_p Delta)`` by one function, used by encoder
   and decoder alike, so ``decode(encode(V))`` equals the encoder's
   reconstruction bit for bit (same machine and library versions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshFileError, ParameterError
from ..mesh import check_mesh_arrays
from .coder import decode_chunk, encode_chunk
from .connectivity import decode_connectivity, encode_connectivity
from .dcpredict import dc_residuals, dc_values
from .format import FLAG_DRACO, MAX_PATCH_SIZE, Header, pack_srz, read_srz
from .patches import PatchBases, coefficients_per_patch, patch_bases

__all__ = ["Encoded", "Decoded", "encode", "decode_srz", "coefficient_order", "faces_hash"]

_GROWTH = 1.5


def faces_hash(F) -> bytes:
    """SHA-256 of the faces as int64 bytes (the reference to external connectivity)."""
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(F, dtype=np.int64).tobytes()).digest()


def coefficient_order(bases: PatchBases, mp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Patch and in-patch index of every coefficient, in file order.

    DC of every patch first (patch order), then the rest by ascending
    eigenvalue, ties by patch then index.
    """
    P = bases.n_patches
    rest = np.asarray(mp, dtype=np.int64) - 1
    patch = np.repeat(np.arange(P), rest)
    j = np.arange(patch.size) - np.repeat(np.cumsum(rest) - rest, rest) + 1
    lam = np.concatenate([bases.values[p][1:mp[p]] for p in np.flatnonzero(rest)]
                         + [np.zeros(0)])
    o = np.lexsort((j, patch, lam))
    return np.r_[np.arange(P), patch[o]], np.r_[np.zeros(P, np.int64), j[o]]


def _chunk_bounds(P: int, total: int) -> list[int]:
    b, size = [0, P], float(max(P, 64))
    while b[-1] < total:
        b.append(min(total, b[-1] + int(size)))
        size *= _GROWTH
    return b


def _reconstruct(bases: PatchBases, mp: np.ndarray, flat: np.ndarray, step: float) -> np.ndarray:
    # flat: (sum mp, 3) int coefficients, patch-major, in-patch index order.
    # Patches with only their DC term are one vectorised step (the basis
    # vector is 1/sqrt(n_p)); the others are one small product each.
    starts = np.r_[0, np.cumsum(mp)]
    sizes = bases.sizes
    scale = np.where(bases.constant, step / np.sqrt(np.maximum(sizes, 1)), 0.0)
    out = flat[starts[:-1]].astype(np.float64)[bases.labels] * scale[bases.labels][:, None]
    for p in np.flatnonzero(~bases.constant):
        c = flat[starts[p]:starts[p + 1]].astype(np.float64) * step
        out[bases.members[p]] = bases.vectors[p][:, : mp[p]] @ c
    return out


def _project(bases: PatchBases, mp: np.ndarray, V: np.ndarray, step: float) -> np.ndarray:
    # Quantised coefficients C_p = U_p^T V_p / step, patch-major (as _reconstruct reads them).
    sizes = bases.sizes
    dc = np.stack([np.bincount(bases.labels, weights=V[:, c], minlength=sizes.size)
                   for c in range(3)], axis=1) / np.sqrt(np.maximum(sizes, 1))[:, None]
    starts = np.r_[0, np.cumsum(mp)]
    flat = np.zeros((int(starts[-1]), 3), dtype=np.int64)
    flat[starts[:-1]] = np.rint(dc / step).astype(np.int64)
    for p in np.flatnonzero(~bases.constant):
        U = bases.vectors[p][:, : mp[p]]
        flat[starts[p]:starts[p + 1]] = np.rint((U.T @ V[bases.members[p]]) / step).astype(np.int64)
    return flat


def _dc_residuals(q0: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    # Predict patch p's DC from patch p-1's mean position: q0 ~ sqrt(n_p) * mean.
    r = q0.copy()
    ratio = np.sqrt(sizes[1:] / sizes[:-1])
    r[1:] -= np.rint(q0[:-1] * ratio[:, None]).astype(np.int64)
    return r


def _dc_values(r: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    q0 = r.copy()
    ratio = np.sqrt(sizes[1:] / sizes[:-1])
    for p in range(1, q0.shape[0]):  # a recurrence over patches (a few thousand at most)
        q0[p] += np.rint(q0[p - 1] * ratio[p - 1]).astype(np.int64)
    return q0


@dataclass(frozen=True, eq=False)
class Encoded:
    """An encoding: the file's bytes and what the encoder knows besides.

    Attributes
    ----------
    data : bytes
        The ``.srz`` file.
    reconstruction : (n', 3) float array
        The decoded vertices (what :func:`decode_srz` returns), in the
        decoded order.
    faces : (m', 3) int array
        The decoded faces.
    permutation : (n',) int array
        Input vertex of every decoded vertex (the identity for external
        connectivity).
    n_patches, k, bits : int
    connectivity_bytes : int
    """

    data: bytes
    reconstruction: np.ndarray
    faces: np.ndarray
    permutation: np.ndarray
    n_patches: int
    k: int
    bits: int
    connectivity_bytes: int


def _check(k: int, bits: int, patch_size: int) -> None:
    if not 4 <= int(bits) <= 24:
        raise ParameterError(f"bits must be in [4, 24], got {bits}")
    if int(k) < 1:
        raise ParameterError(f"k must be >= 1, got {k}")
    if not 16 <= int(patch_size) <= MAX_PATCH_SIZE:
        raise ParameterError(f"patch_size must be in [16, {MAX_PATCH_SIZE}], got {patch_size}")


def encode(V, F, *, k: int, bits: int = 12, patch_size: int = 300,
           connectivity: str = "draco") -> Encoded:
    """Encode a mesh into the bytes of a ``.srz`` file.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    k : int
        Coefficients kept per coordinate, over all patches (clamped to the
        vertex count).
    bits : int
        Quantisation step ``diagonal / 2**bits``, 4..24.
    patch_size : int
        Largest patch, vertices (16..4096).
    connectivity : {"draco", "external"}
        Embed the faces (Draco) or reference them by SHA-256.

    Returns
    -------
    Encoded
    """
    V, F = check_mesh_arrays(V, F)
    _check(k, bits, patch_size)
    if connectivity == "draco":
        blob, perm, Fd = encode_connectivity(V, F)
        Vd, flags = V[perm], FLAG_DRACO
    elif connectivity == "external":
        blob, perm, Fd, Vd, flags = faces_hash(F), np.arange(V.shape[0]), F, V, 0
    else:
        raise ParameterError(f"connectivity must be 'draco' or 'external', got {connectivity!r}")
    n = Vd.shape[0]
    k = min(int(k), n)
    step = float(np.linalg.norm(np.ptp(Vd, axis=0))) * 2.0 ** -int(bits)
    step = step if step > 0 else 1.0
    B = patch_bases(n, Fd, k=k, patch_size=patch_size)
    sizes = B.sizes
    mp = coefficients_per_patch(sizes, k)
    flat = _project(B, mp, Vd, step)
    rec = _reconstruct(B, mp, flat, step)
    patch, j = coefficient_order(B, mp)
    starts = np.r_[0, np.cumsum(mp)]
    q = flat[starts[patch] + j]  # file order
    P = B.n_patches
    q[:P] = _dc_residuals(q[:P], sizes) if B.graph is None else dc_residuals(q[:P], B.graph)
    bounds = _chunk_bounds(P, q.shape[0])
    chunks = [(bounds[i + 1] - bounds[i], encode_chunk(q[bounds[i]:bounds[i + 1]]))
              for i in range(len(bounds) - 1)]
    head = Header(flags, n, Fd.shape[0], P, k, int(patch_size), int(bits), len(chunks), step)
    return Encoded(pack_srz(head, blob, chunks), rec, Fd, perm, P, k, int(bits), len(blob))


@dataclass(frozen=True, eq=False)
class Decoded:
    """A decoded ``.srz`` file.

    Attributes
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
    coefficients : int
        Coefficients per coordinate used (all, or the requested prefix).
        total_coefficients : int
    bytes_read : int
        How much of the file was read.
    vertex_order : str
        ``"draco"`` (Draco's traversal order, not the encoder's input order)
        or ``"input"`` (external connectivity: the caller's order).
    """

    vertices: np.ndarray
    faces: np.ndarray
    coefficients: int
    total_coefficients: int
    bytes_read: int
    vertex_order: str


def decode_srz(path, *, faces=None, coefficients: int | None = None) -> Decoded:
    """Decode a ``.srz`` file, or only its first ``coefficients`` coefficients.

    Parameters
    ----------
    path : path-like
    faces : (m, 3) int array, optional
        Required when the file references external connectivity.
    coefficients : int, optional
        Prefix length per coordinate (at least the number of patches: the DC
        coefficients come first); default all.

    Raises
    ------
    MeshFileError
        Corrupt, truncated or unsupported file.
    ParameterError
        Missing or wrong external faces.
    """
    head, conn, chunks, nread = read_srz(path, coefficients=coefficients)
    if head.flags & FLAG_DRACO:
        n, F = decode_connectivity(conn)
        order = "draco"
        if n != head.n_vertices or F.shape[0] != head.n_faces:
            raise MeshFileError(f"{path}: corrupt .srz file (connectivity of {n} vertices, "
                                f"header says {head.n_vertices})")
    else:
        if faces is None:
            raise ParameterError(f"{path} does not embed its connectivity: give the faces "
                                 "(decompress --connectivity MESH)")
        F = np.ascontiguousarray(faces, dtype=np.int64)
        if faces_hash(F) != conn:
            raise ParameterError(
                f"{path}: the given connectivity is not the one this file was encoded with")
        n, order = head.n_vertices, "input"
        if F.size and int(F.max()) >= n:
            raise ParameterError(f"{path}: the given faces reference more than {n} vertices")
    B = patch_bases(n, F, k=head.k, patch_size=head.patch_size, version=head.version)
    mp = coefficients_per_patch(B.sizes, head.k)
    total = int(mp.sum())
    P = B.n_patches
    if P != head.n_patches or _chunk_bounds(P, total)[-1] != total:
        raise MeshFileError(f"{path}: corrupt .srz file ({head.n_patches} patches in the header, "
                            f"{P} from the connectivity)")
    bounds = _chunk_bounds(P, total)
    if len(bounds) - 1 != head.n_chunks:
        raise MeshFileError(f"{path}: corrupt .srz file (chunk count)")
    q = np.zeros((total, 3), dtype=np.int64)
    try:
        for i, (count, payload) in enumerate(chunks):
            if count != bounds[i + 1] - bounds[i]:
                raise ValueError("chunk sizes do not match the connectivity")
            q[bounds[i]:bounds[i + 1]] = decode_chunk(payload, count)
    except (ValueError, RuntimeError, OverflowError) as exc:
        raise MeshFileError(f"{path}: corrupt .srz file ({exc})") from exc
    used = total if coefficients is None else max(P, min(int(coefficients), total))
    q[used:] = 0
    q[:P] = _dc_values(q[:P], B.sizes) if B.graph is None else dc_values(q[:P], B.graph)
    patch, j = coefficient_order(B, mp)
    starts = np.r_[0, np.cumsum(mp)]
    flat = np.zeros_like(q)
    flat[starts[patch] + j] = q
    V = _reconstruct(B, mp, flat, head.step)
    return Decoded(V, F, used, total, nread, order)
