r"""The ``.srz`` file layout (version 4): sections, checksums, prefix reads.

Little-endian; every section ends with the CRC-32 of its bytes, so a
truncated or corrupt file fails with a one-line :class:`MeshFileError`::

    header      magic b"\x89SRZ", struct "<HHIIIIHBxHd": version (4),
                flags (bit 0: Draco connectivity embedded, else the
                SHA-256 of the faces), vertices, faces, patches,
                coefficients per coordinate k, patch size, bits, chunks,
                quantisation step; CRC-32
    connectivity  u32 length, the Draco blob (or 32 bytes of SHA-256); CRC-32
    directory   per chunk u32 coefficient count and u32 byte length; CRC-32
    chunks      chunk 0: the patches' constant (DC) coefficients; then the
                others in ascending eigenvalue order over all patches, the
                payload of :mod:`.coder` each; CRC-32 after each

Versions 2, 3 and 4 share this layout; what changed is what the numbers
mean, so older files are still read and decoded as their version says
(:func:`.codec.decode_srz` passes the version on): version 3 gave a patch
that keeps one coefficient the exact constant vector (no eigensolve);
version 4 grows the patches from seeds (:mod:`.regions`) instead of
bisecting (:mod:`.bisection`), and predicts each DC coefficient from the
neighbouring patches (:mod:`.dcpredict`) instead of the previous patch.

The directory comes before the chunks, so a reader that wants only the first
``N`` coefficients reads the header, the connectivity, the directory and the
first chunks, and stops: :func:`read_srz` with ``coefficients=N`` does so.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MeshFileError

__all__ = ["Header", "MAGIC", "VERSION", "MAX_PATCH_SIZE", "pack_srz", "read_srz"]

MAGIC = b"\x89SRZ"
VERSION = 4
#: Versions this reader decodes (2: every patch basis from an eigensolve;
#: 2 and 3: the bisection partition).
READABLE = (2, 3, 4)
#: Largest allowed ``patch_size``: a dense patch Laplacian of 4096 vertices
#: is 128 MB, its eigenvectors as much again.
MAX_PATCH_SIZE = 4096
FLAG_DRACO = 1
_HEAD = struct.Struct("<HHIIIIHBxHd")
_CRC = struct.Struct("<I")


@dataclass(frozen=True)
class Header:
    """The fixed fields of a ``.srz`` file."""

    flags: int
    n_vertices: int
    n_faces: int
    n_patches: int
    k: int
    patch_size: int
    bits: int
    n_chunks: int
    step: float
    version: int = VERSION


def _section(payload: bytes) -> bytes:
    return payload + _CRC.pack(zlib.crc32(payload))


def pack_srz(head: Header, connectivity: bytes, chunks: list[tuple[int, bytes]]) -> bytes:
    """Return the bytes of a file: header, connectivity, directory, chunks.

    Parameters
    ----------
    head : Header
    connectivity : bytes
        The Draco blob, or the 32-byte SHA-256 of external faces.
    chunks : list of (count, payload)
        Coefficients per coordinate in the chunk and its coded payload.
    """
    h = MAGIC + _HEAD.pack(VERSION, head.flags, head.n_vertices, head.n_faces, head.n_patches,
                           head.k, head.patch_size, head.bits, len(chunks), head.step)
    directory = b"".join(struct.pack("<II", c, len(p) + _CRC.size) for c, p in chunks)
    parts = [_section(h), _section(struct.pack("<I", len(connectivity)) + connectivity),
             _section(directory)] + [_section(p) for _, p in chunks]
    return b"".join(parts)


class _Reader:
    def __init__(self, f, name: str):
        self.f, self.name = f, name

    def take(self, size: int, what: str) -> bytes:
        data = self.f.read(size)
        if len(data) != size:
            raise MeshFileError(f"{self.name}: truncated .srz file (in the {what})")
        return data

    def checked(self, payload: bytes, what: str) -> bytes:
        (crc,) = _CRC.unpack(self.take(_CRC.size, what))
        if zlib.crc32(payload) != crc:
            raise MeshFileError(f"{self.name}: corrupt .srz file (checksum of the {what})")
        return payload


def read_srz(path, *, coefficients: int | None = None):
    """Read a ``.srz`` file, or only the part needed for a prefix.

    Parameters
    ----------
    path : path-like
    coefficients : int, optional
        Read only the chunks needed for the first ``coefficients`` (per
        coordinate, DC first, then ascending eigenvalue); default all.

    Returns
    -------
    head : Header
    connectivity : bytes
    chunks : list of (count, payload)
        The chunks read (a prefix of the file's).
    nbytes : int
        Bytes read from the file.

    Raises
    ------
    MeshFileError
        Unreadable, not a .srz file, another version, truncated, or corrupt.
    """
    path = Path(path)
    name = str(path)
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise MeshFileError(f"{name}: cannot read ({exc.strerror})") from exc
    with f:
        r = _Reader(f, name)
        magic = f.read(4)
        if magic != MAGIC:
            raise MeshFileError(f"{name}: not a .srz file (bad magic)")
        raw = r.take(_HEAD.size, "header")
        version = struct.unpack_from("<H", raw)[0]
        if version not in READABLE:
            raise MeshFileError(f"{name}: .srz version {version} is not supported (this reader "
                                f"reads versions {', '.join(map(str, READABLE))})")
        r.checked(magic + raw, "header")
        _, flags, n, m, P, k, psize, bits, nch, step = _HEAD.unpack(raw)
        head = Header(flags, n, m, P, k, psize, bits, nch, step, version)
        if not (n >= 1 and 1 <= P <= n and 1 <= k <= n and np.isfinite(step) and step > 0):
            raise MeshFileError(f"{name}: corrupt .srz header (vertices={n}, patches={P}, "
                                f"coefficients={k}, step={step})")
        (clen,) = struct.unpack("<I", lenb := r.take(4, "connectivity"))
        if clen > 1 << 31:
            raise MeshFileError(f"{name}: corrupt .srz file (connectivity length {clen})")
        conn = r.take(clen, "connectivity")
        r.checked(lenb + conn, "connectivity")
        directory = r.checked(r.take(8 * nch, "directory"), "directory")
        dirs = np.frombuffer(directory, "<u4").reshape(nch, 2).astype(np.int64)
        total = int(dirs[:, 0].sum())
        if not (P <= total <= n) or nch == 0 or dirs[0, 0] != P:
            raise MeshFileError(f"{name}: corrupt .srz directory ({total} coefficients for {n} "
                                f"vertices in {P} patches)")
        want = total if coefficients is None else max(P, min(int(coefficients), total))
        chunks, have = [], 0
        for count, size in dirs:
            if have >= want:
                break
            payload = r.take(int(size) - _CRC.size, "coefficients")
            chunks.append((int(count), r.checked(payload, "coefficients")))
            have += int(count)
        return head, conn, chunks, f.tell()
