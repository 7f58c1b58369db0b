"""Hardware kernels of the block eigensolvers: GIL-free BLAS and threaded row halves.

Kept apart from the mathematics (:mod:`spectral_relief.spectral.krylov`,
:mod:`spectral_relief.spectral.block`):
``gemm`` calls numpy's own OpenBLAS ``dgemm`` through ctypes, which releases
the GIL (numpy 2.4's ``matmul`` held it for tall-skinny products, so the two
row-half threads ran one after the other); ``t_dot``, ``t_sub``, ``t_mul``
and ``spmm_rows`` split the memory-bound dense and sparse products into row
halves on two threads; ``basis_buffer`` and ``Prefault`` allocate and touch
the Krylov basis without page-fault stalls (DESIGN.md 11).
"""

from __future__ import annotations

import os
from typing import Literal, cast

import numpy as np
import scipy.sparse as sp

__all__ = ["SPLIT_ROWS", "gemm", "t_dot", "t_sub", "t_mul", "row_blocks", "spmm_rows",
           "basis_buffer", "Prefault"]

SPLIT_ROWS = 100_000  # below this, one BLAS call; above, row halves on two threads


def row_slices(n: int):
    """Split ``n`` rows into halves for two threads (one slice below SPLIT_ROWS or on one core).

    Parameters
    ----------
    n : int

    Returns
    -------
    list of slice
    """
    workers = min(2, os.cpu_count() or 1)
    if workers == 1 or n < SPLIT_ROWS:
        return [slice(0, n)]
    step = -(-n // workers)
    return [slice(r, min(n, r + step)) for r in range(0, n, step)]


_POOL = None  # two threads for the row halves, made on first use

# numpy's own OpenBLAS, called through ctypes (which releases the GIL).
# numpy 2.4's matmul held the GIL for the tall-skinny products of this
# module below about 130 basis columns: the two row-half threads ran one after
# the other, and Q^T W read the basis at 6 GB/s; the same call through
# ctypes ran both halves at once, 14-17 GB/s (556k x 8..192 times 556k x 4, on
# this project's 2-core machine).  None when the library or symbol is not
# found: the numpy products are used then.
_DGEMM = None
_DGEMM_LOADED = False


def dgemm():
    """Return numpy's OpenBLAS ``cblas_dgemm`` as a ctypes function, loaded once.

    Returns
    -------
    ctypes function or None
        None when numpy's OpenBLAS or its symbol is not found.
    """
    global _DGEMM, _DGEMM_LOADED
    if not _DGEMM_LOADED:
        try:
            import ctypes
            import glob

            libs = sorted(glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir,
                                                 "numpy.libs", "libscipy_openblas64_*.so*")))
            f = ctypes.CDLL(libs[0]).scipy_cblas_dgemm64_
            i64, vp = ctypes.c_int64, ctypes.c_void_p
            f.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int, i64, i64, i64, ctypes.c_double,
                          vp, i64, vp, i64, ctypes.c_double, vp, i64]
            f.restype = None
            _DGEMM = f
        except (IndexError, OSError, AttributeError):
            _DGEMM = None
        _DGEMM_LOADED = True  # after _DGEMM: a concurrent first call sees one or the other
    return _DGEMM


def blas_view(A: np.ndarray):
    """Describe a 2-D float64 array as BLAS reads it in place.

    Parameters
    ----------
    A : (r, c) array
        Any array; only float64 matrices with unit stride along one axis qualify.

    Returns
    -------
    tuple of (int, int, bool) or None
        ``(pointer, leading dimension, transposed)``: column-major, or
        row-major as a transposed column-major; None when BLAS cannot read
        ``A`` without a copy.
    """
    if A.dtype != np.float64 or A.ndim != 2 or min(A.shape) < 1:
        return None
    (s0, s1), (r, c) = A.strides, A.shape
    if s0 == 8 and s1 % 8 == 0 and s1 >= 8 * r:
        return A.ctypes.data, s1 // 8, False
    if s1 == 8 and s0 % 8 == 0 and s0 >= 8 * c:
        return A.ctypes.data, s0 // 8, True
    return None


def gemm(alpha: float, A: np.ndarray, B: np.ndarray, beta: float, C: np.ndarray) -> None:
    """Compute ``C = alpha A B + beta C`` in place.

    BLAS dgemm through ctypes when it can read the arrays as they are (and
    ``C`` is writeable and shares no memory with ``A`` or ``B``), else numpy.

    Parameters
    ----------
    alpha, beta : float
        The scale factors.
    A : (p, q) float array
    B : (q, r) float array
    C : (p, r) float array
        Overwritten with the result.
    """
    f = dgemm()
    # BLAS only for what it can do safely: matching shapes (no bounds checks
    # there), a writeable output that shares no memory with the inputs.
    ok = (f is not None and C.flags.writeable and A.ndim == B.ndim == C.ndim == 2
          and A.shape[1] == B.shape[0] and C.shape == (A.shape[0], B.shape[1])
          and not np.may_share_memory(C, A) and not np.may_share_memory(C, B))
    da, db, dc = (blas_view(X) for X in (A, B, C)) if ok else (None, None, None)
    if da is None or db is None or dc is None:
        P = A @ B
        if alpha != 1.0:
            P *= alpha
        if beta == 0.0:
            C[...] = P
        else:
            if beta != 1.0:
                C *= beta
            C += P
        return
    m, k = A.shape
    n = B.shape[1]
    if dc[2]:  # C row-major: compute C^T = B^T A^T, column-major
        da, db = (db[0], db[1], not db[2]), (da[0], da[1], not da[2])
        m, n = n, m
    f(102, 112 if da[2] else 111, 112 if db[2] else 111, m, n, k, float(alpha),
      da[0], da[1], db[0], db[1], float(beta), dc[0], dc[1])


def pool():
    """Return the two-thread pool of the row halves, made on first use.

    Returns
    -------
    concurrent.futures.ThreadPoolExecutor
    """
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="spectral-gemm")
    return _POOL


def t_dot(Q: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``Q^T W`` for tall ``Q``, ``W``: row halves on two threads.

    These products are bound by memory bandwidth, which one core does not
    saturate; each thread's BLAS call stays single-threaded (the caller's
    thread limit), so the BLAS pools do not fight.

    Parameters
    ----------
    Q : (n, p) float array
    W : (n, r) float array

    Returns
    -------
    (p, r) float array
    """
    sl = row_slices(Q.shape[0])
    if len(sl) == 1:
        return Q.T @ W

    def one(r):
        out = np.empty((Q.shape[1], W.shape[1]), order="F")
        gemm(1.0, Q[r].T, W[r], 0.0, out)
        return out

    parts = list(pool().map(one, sl))
    return sum(parts[1:], parts[0])


def t_sub(W: np.ndarray, Q: np.ndarray, C: np.ndarray) -> None:
    """Compute ``W -= Q C`` in place, row halves on two threads (see :func:`t_dot`).

    Parameters
    ----------
    W : (n, r) float array
        Overwritten.
    Q : (n, p) float array
    C : (p, r) float array
    """
    sl = row_slices(Q.shape[0])
    if len(sl) == 1:
        W -= Q @ C
        return

    def one(r):
        gemm(-1.0, Q[r], C, 1.0, W[r])

    list(pool().map(one, sl))


def t_mul(Q: np.ndarray, S: np.ndarray, out: np.ndarray) -> None:
    """Compute ``out[:] = Q S`` for tall ``Q``, row halves on two threads.

    Compute-bound here, so two cores give close to 2x.

    Parameters
    ----------
    Q : (n, p) float array
    S : (p, r) float array
    out : (n, r) float array
        Overwritten with the product.
    """
    sl = row_slices(Q.shape[0])
    if len(sl) == 1:
        np.matmul(Q, S, out=out)
        return

    def one(r):
        gemm(1.0, Q[r], S, 0.0, out[r])

    list(pool().map(one, sl))


_SPMM_ROWS = 32768  # row chunk of the threaded sparse products


def row_blocks(A) -> list:
    """Cut ``A`` once into CSR row chunks for :func:`spmm_rows`.

    The chunks are grouped by the thread (:func:`row_slices`) that multiplies
    them; slicing a CSR matrix copies it, so this is done once per matrix.

    Parameters
    ----------
    A : (n, q) sparse matrix

    Returns
    -------
    list of list of (slice, CSR matrix)
        One list per thread, each of ``(rows, A[rows])`` chunks.
    """
    A = sp.csr_matrix(A)
    return [[(slice(c, min(r.stop, c + _SPMM_ROWS)), A[c:min(r.stop, c + _SPMM_ROWS)])
             for c in range(r.start, r.stop, _SPMM_ROWS)] for r in row_slices(A.shape[0])]


def spmm_rows(blocks: list, X: np.ndarray, out: np.ndarray | None = None,
            shift: np.ndarray | None = None) -> np.ndarray:
    """Compute ``A X`` (or ``A X - X diag(shift)``) for ``A`` cut by :func:`row_blocks`.

    One thread per group of row chunks (scipy's sparse kernels release the GIL).

    ``X`` is made C-ordered first (scipy's CSR kernel reads it row by row).
    Each chunk's product is a small temporary the allocator recycles, written
    into ``out``: fresh pages for an ``n x k`` temporary cost more than the
    product itself at 0.5M rows on this project's machine (first-touch faults).

    Parameters
    ----------
    blocks : list
        ``A`` as :func:`row_blocks` gives it, ``A`` of shape (n, q).
    X : (q, r) float array
    out : (n, r) float array, optional
        Written with the result; a new array when None.
    shift : (r,) float array, optional
        Subtract ``X diag(shift)`` (square ``A`` only).

    Returns
    -------
    (n, r) float array
        ``out``.
    """
    X = np.ascontiguousarray(X)
    n = blocks[-1][-1][0].stop
    if out is None:
        out = np.empty((n, X.shape[1]))

    def one(chunks):
        for r, B in chunks:
            Y = B @ X
            if shift is not None:
                Y -= X[r] * shift
            out[r] = Y

    if len(blocks) == 1:
        one(blocks[0])
    else:
        list(pool().map(one, blocks))
    return out


def basis_buffer(n: int, cols: int, order: Literal["C", "F"] = "F") -> np.ndarray:
    """Allocate an uninitialised ``(n, cols)`` array for the Krylov basis or Ritz vectors.

    Fortran order by default (``order="C"`` for row-major).

    Its pages are faulted in one block at a time as the basis grows.  numpy
    asks the kernel for transparent huge pages on large arrays; where the
    kernel compacts memory on such a fault (``defrag = madvise``, the Debian
    default), each first touch of a block stalled (measured:
    docs/benchmarks/docstring_timings.md).  An anonymous map
    advised ``MADV_NOHUGEPAGE`` faults 4 KiB pages without compaction.

    Parameters
    ----------
    n, cols : int
        The shape.
    order : {"F", "C"}
        Memory order.

    Returns
    -------
    (n, cols) float64 array
        Uninitialised (an anonymous map for large arrays, else ``np.empty``).
    """
    import mmap

    nbytes = 8 * n * cols
    advice = getattr(mmap, "MADV_NOHUGEPAGE", None)
    if advice is None or nbytes < (64 << 20):
        return np.empty((n, cols), order=order)
    buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    try:
        buf.madvise(advice)
    except OSError:
        pass
    return np.frombuffer(buf, dtype=np.float64).reshape((n, cols), order=order)


class Prefault:
    """Touch the Krylov basis' pages a few blocks ahead, on a thread of its own.

    The first write into a new block of the basis faults its pages in (a
    noticeable share of a solve: docs/benchmarks/docstring_timings.md).
    ``ctypes.memset``
    releases the GIL, so the faults are taken while the main thread is in a
    solve.  Only for a :func:`basis_buffer` in Fortran order.
    """

    def __init__(self, Q: np.ndarray, written: int):
        import ctypes
        from concurrent.futures import ThreadPoolExecutor

        self._memset = ctypes.memset
        self._Q: np.ndarray | None = Q
        self._col = 8 * Q.shape[0]
        self._ncols = Q.shape[1]
        self._done = written  # columns touched so far (never written to again here)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spectral-prefault")
        self._jobs: list = []

    def ahead(self, start: int, upto: int) -> None:
        """Fault in columns ``[start, upto)`` not touched yet (in the background).

        The caller writes none of them before :meth:`wait`.

        Parameters
        ----------
        start, upto : int
            The column range (clamped to the buffer; columns already touched
            are skipped).
        """
        lo, upto = max(start, self._done), min(upto, self._ncols)
        if upto > lo:
            self._done = upto
            # Q goes with the job, so it outlives the job even if the caller fails
            self._jobs.append(self._pool.submit(self._touch, cast(np.ndarray, self._Q), lo,
                                                upto))

    def _touch(self, Q: np.ndarray, lo: int, upto: int) -> None:
        self._memset(Q.ctypes.data + lo * self._col, 0, (upto - lo) * self._col)

    def wait(self) -> None:
        """Block until every requested column is touched."""
        for job in self._jobs:
            job.result()
        self._jobs.clear()

    def close(self) -> None:
        """Wait for the worker thread, shut it down and drop the buffer."""
        self._pool.shutdown(wait=True)
        self._Q = None
