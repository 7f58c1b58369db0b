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

from ..errors import MemoryLimitError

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

    Returns
    -------
    int
        Bytes (0 for no patch).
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

    Parameters
    ----------
    n_vertices : int
    k : int
        Eigenpairs asked for.
    method : str
        ``"dense"``, ``"auto"`` (dense up to 1,500 vertices) or any sparse method.

    Returns
    -------
    int
        Bytes.
    """
    n = int(n_vertices)
    if method == "dense" or (method == "auto" and n <= 1500):
        return int(4 * _F8 * n * n)
    return int(1024 * n + 2 * _F8 * n * (4 * k + 40))


#: The relief's model (bytes): a fixed part (the imports a relief makes after
#: the guard: open3d, scikit-learn; the scene's small arrays) and, per vertex,
#: the scene, operator and solver.  Fitted to ``/usr/bin/time -v`` peaks of
#: ``relief`` on the Stanford bunny and its midpoint subdivisions (see
#: :func:`estimate_relief`).
_RELIEF_FIXED = 128 * 2**20
_RELIEF_PER_VERTEX_FACTORED = 3500   # exact / direct: scene, operator, CHOLMOD factor
_RELIEF_PER_VERTEX_SPECTRAL = 1500   # spectral, own basis: scene and operator, besides it
_BASIS_WORK = 4                      # ... and the eigensolver's work, in n x m blocks
_RELIEF_PER_VERTEX_LIFTED = 700      # spectral, lifted basis (never formed): per vertex
# envelope (the default method): the hidden block's factor and the stages' arrays;
# measured 1,640-1,650 B per vertex at 2.2M and 8.9M vertices, with 15 % kept over it.
_RELIEF_PER_VERTEX_ENVELOPE = 1900
_PROXY_WORK = 13                     # ... and the proxy's eigenproblem, in n_b x m blocks
_OWN_BASIS_MAX_N = 60_000            # relief.spectral_solver.EXACT_BASIS_MAX_N


def estimate_relief(n_vertices: int, *, solver: str = "exact", basis_size: int = 300,
                    proxy_vertices: int = 20000, own_basis: bool | None = None) -> int:
    """Bytes a high relief of an ``n``-vertex scene needs beyond the loaded mesh.

    ``exact`` and ``direct`` (a CHOLMOD factor of the grounded, resp.
    constrained, operator; its fill grows about linearly on surface meshes):
    ``128 MiB + 3,500 n``.  ``spectral`` with ``m = basis_size``: up to 60,000
    vertices the mesh's own eigenbasis, a dense ``n x m`` matrix, ``128 MiB +
    n (1,500 + 8 m) + 4 * 8 n m``; beyond, a basis lifted from a proxy of
    ``n_b = proxy_vertices`` (the lifted basis is applied, never formed):
    ``128 MiB + 700 n + 13 * 8 n_b m``.  The constants are fitted, not derived.

    Parameters
    ----------
    n_vertices : int
        Vertices of the scene (an upper bound on the vertices the solver keeps).
    solver : {"exact", "direct", "spectral", "envelope"}
        The solver that runs (``auto`` resolved, see
        :func:`~spectral_relief.relief.solver_choice.relief_solver_for`), or
        ``envelope`` for the default method: ``128 MiB + 1,900 n``.
    basis_size, proxy_vertices : int
        The spectral solver's basis size and proxy size.
    own_basis : bool, optional
        Spectral: whether the basis is the mesh's own eigenbasis (``basis``
        resolved).  Default: ``n <= 60,000``, ``basis="auto"``'s rule
        (:data:`~spectral_relief.relief.spectral_solver.EXACT_BASIS_MAX_N`,
        which this layer cannot import; a test keeps the two equal).

    Returns
    -------
    int
        Bytes: compare with :func:`available_memory` (:func:`require`).

    Notes
    -----
    Calibration (peak RSS from ``/usr/bin/time -v`` minus the 153 MB of a
    process that imported the package and loaded the bunny, i.e. what the
    guard's process holds already; default parameters; 2 cores):

    ========================  ========  ===========  ==========
    mesh (vertices)           solver    measured     estimate
    ========================  ========  ===========  ==========
    bunny (35,947)            exact     246 MB       260 MB
    bunny x4 (139,122)        exact     545 MB       621 MB
    bunny x16 (556,051)       exact     1,815 MB     2,080 MB
    bunny (35,947)            spectral  591 MB       619 MB
    bunny x4 (139,122)        spectral  827 MB       855 MB
    bunny x16 (556,051)       spectral  1,046 MB     1,147 MB
    ========================  ========  ===========  ==========

    (peaks: 399, 698, 1,968, 744, 980 and 1,199 MB; "bunny x4" and "x16" are
    one and two midpoint subdivisions.)  Every estimate is above its
    measured peak, by 3-15 %.  The envelope method's peak RSS was 3.4 GiB at
    2.2M vertices and 13.8 GiB at 8.9M (two Loop/midpoint subdivisions of the
    bunny; estimates 4.0 and 15.9 GiB).  ``direct`` was not measured; it factors a
    system of the same pattern as ``exact``'s and takes its model.
    """
    n = int(n_vertices)
    if solver == "envelope":
        return int(_RELIEF_FIXED + _RELIEF_PER_VERTEX_ENVELOPE * n)
    if solver == "spectral":
        m = int(basis_size)
        if (n <= _OWN_BASIS_MAX_N) if own_basis is None else own_basis:
            return int(_RELIEF_FIXED + n * (_RELIEF_PER_VERTEX_SPECTRAL + _F8 * m)
                       + _BASIS_WORK * _F8 * n * m)
        n_b = min(n, int(proxy_vertices))
        return int(_RELIEF_FIXED + _RELIEF_PER_VERTEX_LIFTED * n + _PROXY_WORK * _F8 * n_b * m)
    return int(_RELIEF_FIXED + _RELIEF_PER_VERTEX_FACTORED * n)


def available_memory() -> tuple[int, str]:
    """``(bytes, where from)``: what this process may still allocate.

    The machine's available memory, or less when ``$SPECTRAL_RELIEF_MEMORY_LIMIT``
    (bytes, a batch worker's limit) minus what this process already holds is less.

    Returns
    -------
    bytes : int
        At least 0.  A limit that is not a number is ignored.
    source : str
        Where the figure comes from, for messages (``"available on this
        machine"`` or ``"left under the worker memory limit"``).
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

    Raises
    ------
    MemoryLimitError
        When ``estimate`` exceeds what :func:`available_memory` reports.
    """
    avail, source = available_memory()
    if estimate > avail:
        raise MemoryLimitError(
            f"{what}: needs about {_gib(estimate)} of memory (estimate), more than the "
            f"{_gib(avail)} {source}; {hint}")


def _gib(b: float) -> str:
    return f"{b / 2**30:.1f} GiB" if b >= 2**28 else f"{b / 2**20:.0f} MiB"
