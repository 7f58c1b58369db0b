"""Spectral mesh compression (Karni and Gotsman 2000) into ``.srz`` files.

A package of small modules: :mod:`.patches` (patch bases) on
:mod:`.regions` and :mod:`.bisection` (the partitions of version 4 and of
versions 2-3), :mod:`.dcpredict` (the DC coefficients' prediction),
:mod:`.connectivity` (Draco's Edgebreaker via DracoPy), :mod:`.coder`
(range coding of quantised coefficients), :mod:`.format` (the versioned,
checksummed file layout), :mod:`.codec` (encoder and decoder), and
:mod:`.metrics` (errors).  This module holds the file-level functions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..mesh import check_mesh_arrays
from .codec import Decoded, Encoded, coefficient_order, decode_srz, encode, faces_hash
from .format import MAGIC, VERSION, Header, read_srz
from .metrics import kg_error, rms_error
from .patches import PatchBases, coefficients_per_patch, patch_bases, patch_labels

__all__ = ["PatchBases", "partition", "patch_bases", "patch_labels", "coefficients_per_patch",
           "Encoded", "Decoded", "encode", "decode_srz", "coefficient_order", "faces_hash",
           "read_srz", "Header", "MAGIC", "VERSION", "compress", "decompress", "example_srz",
           "rms_error", "kg_error"]


def __getattr__(name: str):
    # The version-3 partition needs scipy's sparse graphs: imported on first use.
    if name == "partition":
        from .bisection import partition

        return partition
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def compress(V, F, path, *, k: int, bits: int = 12, patch_size: int = 300,
             connectivity: str = "draco") -> dict:
    """Encode a mesh and write the ``.srz`` file atomically; report rate and distortion.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    path : path-like
    k, bits, patch_size, connectivity
        As for :func:`encode`.

    Returns
    -------
    dict
        ``bytes`` (file size), ``bits_per_vertex`` (whole file, over the
        input's vertex count), ``connectivity_bytes``, ``geometry_bytes``,
        ``rms_error`` (RMS vertex distance to the input vertex each decoded
        vertex came from, over the diagonal), ``n_patches``, ``k``, ``bits``,
        ``vertices`` and ``decoded_vertices``, ``vertex_order``; and
        ``reconstruction``, ``faces``, ``permutation`` (arrays, decoded
        order).
    """
    from ..meshio.io import atomic_path

    V, F = check_mesh_arrays(V, F)
    enc = encode(V, F, k=k, bits=bits, patch_size=patch_size, connectivity=connectivity)
    with atomic_path(Path(path)) as tmp:
        Path(tmp).write_bytes(enc.data)
    n = V.shape[0]
    nb = len(enc.data)
    return {"bytes": nb, "bits_per_vertex": 8.0 * nb / max(n, 1),
            "connectivity_bytes": enc.connectivity_bytes,
            "geometry_bytes": nb - enc.connectivity_bytes,
            "rms_error": rms_error(V[enc.permutation], enc.reconstruction),
            "n_patches": enc.n_patches, "k": enc.k, "bits": enc.bits, "vertices": n,
            "decoded_vertices": int(enc.reconstruction.shape[0]),
            "vertex_order": "draco" if connectivity == "draco" else "input",
            "reconstruction": enc.reconstruction, "faces": enc.faces,
            "permutation": enc.permutation}


def decompress(
    path, *, faces=None, coefficients: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Decode a ``.srz`` file to ``(V, F)`` (see :func:`decode_srz` for the details)."""
    d = decode_srz(path, faces=faces, coefficients=coefficients)
    return d.vertices, d.faces


def example_srz(*, size: int = 16, k: int = 40, bits: int = 10, seed: int = 0) -> bytes:
    """Return the bytes of a small valid ``.srz`` file (a bumpy torus), for fuzzers and tests.

    Parameters
    ----------
    size : int
        The torus has ``size * size`` vertices (``size >= 3``).
    k, bits : int
        Coder parameters.
    seed : int
        Seeds the bumps.

    Examples
    --------
    >>> data = example_srz()
    >>> data[:4] == MAGIC
    True
    """
    V, F = _torus(size, size, np.random.default_rng(seed))
    return encode(V, F, k=k, bits=bits, patch_size=64).data


def _torus(nu: int, nv: int, rng) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(nu) * 2 * np.pi / nu, np.arange(nv) * 2 * np.pi / nv,
                       indexing="ij")
    a = rng.uniform(1, 4, 2)
    r = 0.4 * (1 + 0.15 * np.sin(a[0] * u) * np.cos(a[1] * v))
    V = np.stack([(1 + r * np.cos(v)) * np.cos(u), (1 + r * np.cos(v)) * np.sin(u),
                  r * np.sin(v)], -1)
    idx = np.arange(nu * nv).reshape(nu, nv)
    i0, i1 = idx, np.roll(idx, -1, axis=0)
    i2, i3 = np.roll(i1, -1, axis=1), np.roll(idx, -1, axis=1)
    F = np.concatenate([np.stack([i0, i1, i2], -1).reshape(-1, 3),
                        np.stack([i0, i2, i3], -1).reshape(-1, 3)])
    return V.reshape(-1, 3), F.astype(np.int64)
