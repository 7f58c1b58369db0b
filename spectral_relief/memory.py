"""Memory estimates made before allocating, and the guard that uses them (issue 17).

``compress`` on the Stanford bunny grew to 24 GB until the kernel killed it:
the coder's partition left one patch of 35,912 of its 35,947 vertices (its
1,113 unreferenced vertices each became a patch of their own), and each patch
gets a dense eigendecomposition (a 35,912^2 matrix is 10.3 GB, and the solve
holds several).  The estimates here are deliberately simple upper-bound
models of what the current code allocates; :func:`require` compares one with
what the machine (or the batch worker's memory limit) has left and raises
:class:`~spectral_relief.errors.MemoryLimitError` with both numbers.

One public estimate per command kind: :func:`estimate_compress`,
:func:`estimate_eigen`, :func:`estimate_relief`.  All return bytes.
"""

from __future__ import annotations

import os

import numpy as np

from .errors import MemoryLimitError

__all__ = ["estimate_compress", "estimate_eigen", "estimate_relief", "available_memory",
           "require", "LIMIT_ENV"]

#: Environment variable holding a memory limit in bytes for this process (the
#: batch worker sets it to the job's worker memory limit).
LIMIT_ENV = "SPECTRAL_RELIEF_MEMORY_LIMIT"

_F8 = 8  # bytes per float64


def estimate_compress(patch_sizes, *, k: int) -> int:
    """Bytes the Karni-Gotsman coder needs for patches of ``patch_sizes`` vertices.

    Each patch's dense Laplacian, its copy and LAPACK's ``evd`` eigensolver
    workspace plus eigenvectors are about 5 dense ``s x s`` matrices at once
    (the largest patch counts); every patch keeps its ``s x s`` eigenvectors.
    ``k`` coefficients per vertex add ``3 k`` floats of codes.

    Parameters
    ----------
    patch_sizes : (P,) int array
        Vertices per patch (``np.bincount`` of the coder's partition labels).
    k : int
        Coefficients kept.
    """
    s = np.asarray(patch_sizes, dtype=np.float64)
    if s.size == 0:
        return 0
    peak = 5.0 * _F8 * float(s.max()) ** 2
    kept = _F8 * float(np.sum(s * s))
    return int(peak + kept + 3 * _F8 * k + 64 * _F8 * float(s.sum()))


def estimate_eigen(n_vertices: int, *, k: int, method: str = "auto") -> int:
    """Bytes for ``k`` eigenpairs of an ``n``-vertex mesh's Laplacian.

    Dense (``n <= 1500`` or ``method="dense"``): a few ``n x n`` matrices.
    Sparse: the factor of ``L - sigma M`` (about 1 kB per vertex on surface
    meshes, with fill) and a Krylov basis of up to ``4 k + 40`` vectors, twice
    (basis and Ritz vectors).
    """
    n = int(n_vertices)
    if method == "dense" or (method == "auto" and n <= 1500):
        return int(4 * _F8 * n * n)
    return int(1024 * n + 2 * _F8 * n * (4 * k + 40))


def estimate_relief(n_vertices: int, *, basis_size: int = 0) -> int:
    """Bytes for a high relief of an ``n``-vertex scene.

    The full solve keeps a few sparse factorisations (about 4 kB per vertex
    with fill); the reduced solver adds an ``n x basis_size`` basis, twice.
    """
    n = int(n_vertices)
    return int(4096 * n + 2 * _F8 * n * int(basis_size))


def available_memory() -> tuple[int, str]:
    """``(bytes, where from)``: what this process may still allocate.

    The machine's available memory, or less when ``$SPECTRAL_RELIEF_MEMORY_LIMIT``
    (bytes, a batch worker's limit) minus what this process already holds is less.
    """
    import psutil

    avail = int(psutil.virtual_memory().available)
    source = "available on this machine"
    limit = os.environ.get(LIMIT_ENV)
    if limit:
        try:
            room = int(float(limit)) - int(psutil.Process().memory_info().rss)
        except ValueError:
            room = avail
        if room < avail:
            avail, source = max(room, 0), "left under the worker memory limit"
    return avail, source


def require(estimate: int, *, what: str, hint: str) -> None:
    """Raise MemoryLimitError when ``estimate`` bytes exceed :func:`available_memory`.

    Parameters
    ----------
    estimate : int
        Bytes the run would need (one of the ``estimate_*`` functions).
    what : str
        The run, for the message ("stanford-bunny.obj: compress").
    hint : str
        What the user can do ("use a smaller --patch-size").
    """
    avail, source = available_memory()
    if estimate > avail:
        raise MemoryLimitError(
            f"{what}: needs about {_gib(estimate)} of memory (estimate), more than the "
            f"{_gib(avail)} {source}; {hint}")


def _gib(b: float) -> str:
    return f"{b / 2**30:.1f} GiB" if b >= 2**28 else f"{b / 2**20:.0f} MiB"
