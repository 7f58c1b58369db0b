"""Entropy coding of quantised spectral coefficients.

Each chunk of coefficients (one frequency band, all patches) is range coded
per coordinate with a quantised Laplace model: the spectral coefficients of
a band are close to Laplace distributed around zero, and the model needs one
parameter, the scale ``b`` (its maximum-likelihood estimate is the mean
absolute value), stored in one byte as ``round(16 log2 b) + 128``.  The
range coder is ``constriction``'s (a compiled, vectorised coder: about 0.3
microseconds a symbol here, within 0.1% of the model's entropy).  A Python
per-symbol arithmetic coder would be about 100 times slower.

The Laplace model's support is limited (every symbol of ``[-R, R]`` must
get a non-zero probability at 24-bit precision), so a coordinate whose
largest value exceeds ``LIMIT`` is split as ``x = hi * 2**s + lo``: ``hi``
(at most ``LIMIT``) with the Laplace model, ``lo`` with a uniform one.  Only
the DC residuals and very fine quantisation (``bits`` of 20 or more) need it.

Chunk payload (little-endian), per coordinate x, y, z::

    u8 scale code, u8 shift s, u32 R (largest |hi|; 0 with s = 0: all zero,
    nothing follows), u32 number of 32-bit words, the words
"""

from __future__ import annotations

import struct

import numpy as np

__all__ = ["encode_chunk", "decode_chunk"]

_HEAD = struct.Struct("<BBII")
LIMIT = 1 << 12


def _scale(code: int) -> float:
    return float(2.0 ** ((code - 128) / 16.0))


def _model(R: int):
    import constriction

    return constriction.stream.model.QuantizedLaplace(-R, R)


def encode_chunk(q: np.ndarray) -> bytes:
    """Range-code a (c, 3) int array of quantised coefficients.

    Parameters
    ----------
    q : (c, 3) int array
        Values of magnitude below ``2**40``.

    Returns
    -------
    bytes
        The chunk payload (see the module docstring).
    """
    import constriction

    q = np.asarray(q, dtype=np.int64)
    out = []
    for c in range(3):
        x = q[:, c]
        top = int(np.abs(x).max()) if x.size else 0
        if top == 0:
            out.append(_HEAD.pack(0, 0, 0, 0))
            continue
        shift = max(0, int(np.ceil(np.log2(top / LIMIT))) if top > LIMIT else 0)
        while (top >> shift) >= LIMIT:
            shift += 1
        hi, lo = np.floor_divide(x, 1 << shift), np.mod(x, 1 << shift)
        R = max(int(np.abs(hi).max()), 1)
        b = max(float(np.abs(hi).mean()), 0.02)
        code = int(np.clip(np.rint(16 * np.log2(b)) + 128, 0, 255))
        enc = constriction.stream.queue.RangeEncoder()
        enc.encode(hi.astype(np.int32), _model(R), np.zeros(x.size), np.full(x.size, _scale(code)))
        if shift:
            enc.encode(lo.astype(np.int32), constriction.stream.model.Uniform(1 << shift))
        words = np.asarray(enc.get_compressed(), dtype="<u4")
        out.append(_HEAD.pack(code, shift, R, words.size) + words.tobytes())
    return b"".join(out)


def decode_chunk(data: bytes, count: int) -> np.ndarray:
    """Inverse of :func:`encode_chunk`: a (count, 3) int64 array.

    Raises
    ------
    ValueError
        When the payload is inconsistent (the caller turns it into a file error).
    """
    import constriction

    q = np.zeros((count, 3), dtype=np.int64)
    pos = 0
    for c in range(3):
        code, shift, R, nw = _HEAD.unpack_from(data, pos)
        pos += _HEAD.size
        if R == 0 and shift == 0:
            continue
        if not (1 <= R <= LIMIT and shift <= 24) or pos + 4 * nw > len(data):
            raise ValueError("chunk payload out of range")
        words = np.frombuffer(data, "<u4", nw, pos).astype(np.uint32)
        pos += 4 * nw
        try:
            dec = constriction.stream.queue.RangeDecoder(words)
            x = dec.decode(_model(R), np.zeros(count),
                           np.full(count, _scale(code))).astype(np.int64)
            if shift:
                x = x * (1 << shift) + dec.decode(
                    constriction.stream.model.Uniform(1 << shift), count)
        except BaseException as exc:  # constriction panics derive from BaseException
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            raise ValueError(f"range decoder failed ({exc})") from None
        q[:, c] = x
    if pos != len(data):
        raise ValueError("chunk payload has trailing bytes")
    return q
