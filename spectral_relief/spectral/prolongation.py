"""A spectral basis computed on a decimated proxy and lifted to the full mesh.

Computing 200+ exact eigenpairs of a mesh with millions of vertices costs
minutes (DESIGN.md 11).  Here a proxy of ~20k vertices (vertex clustering,
O(n): :func:`spectral_relief.meshops.simplify.cluster_vertices`) defines a
prolongation operator ``P`` (n x q): each full vertex takes the barycentric
interpolation of the proxy's values at its closest point on the proxy surface
(open3d's closest-point query), smoothed by a few Jacobi steps of the full mesh's own operator,
``P <- (I - omega D^-1 L)^s P`` (smoothed prolongation, as in
smoothed-aggregation multigrid), which softens the kinks piecewise-linear
interpolation leaves at proxy edges.  The basis is the lowest eigenvectors of
the coarse Galerkin problem ``(L P)^T (L P) w = mu diag(P^T 1) w`` lifted by
``P`` (:func:`lifted_subspace`).

The reduced relief is then solved in the lifted subspace with the full mesh's
operator (Galerkin projection, :class:`spectral_relief.reduced.Subspace`):
``Phi^T K Phi = W^T (P^T K P) W`` uses the sparse coarse matrix ``P^T K P``, so
``Phi`` (n x m) is never formed.

Accuracy trade-off: the lifted span is only as rich as the proxy, and its
functions are smooth in the proxy's *geometry*, while the seed's uniform
Laplacian measures smoothness on the full mesh's *graph*: on irregular or
subdivided scans the two differ, and the full operator sees the lifted
functions' kinks as high-frequency energy.  Measured on a 0.56M-vertex
subdivided bunny (docs/benchmarks/reduced.md): the reduced relief's depth
differs from the full soft solve by 22-24% RMS with the uniform operator and
10-27% with the cotangent one (the exact eigenbasis on the bunny and horse:
1-3%); at 2.2M vertices the depth range and ratio agree within 1%, while the
differential residual is 3.4x the full solve's.  Also missed: whatever the
decimation distorted (thin parts merged by vertex clustering, closest points
on the wrong sheet where two sheets come closer than the proxy's edges).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..errors import MeshError, ParameterError, SolverError
from ..mesh import check_mesh_arrays

__all__ = ["barycentric_coordinates", "closest_barycentric", "prolongation_matrix",
           "smooth_prolongation", "build_proxy", "lifted_subspace"]


def closest_barycentric(points, V, F) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on the triangle mesh ``(V, F)`` of each query point.

    Parameters
    ----------
    points : (r, 3) float array
    V : (q, 3) float array
    F : (f, 3) int array

    Returns
    -------
    triangles : (r,) int array
        Index into ``F`` of the triangle holding the closest point.
    bary : (r, 3) float array
        Its barycentric coordinates (non-negative, summing to 1).

    Raises
    ------
    ParameterError
        When ``points`` is not ``(r, 3)``.
    MeshError
        For invalid mesh arrays, or when the query returns no triangle.
    RenderError
        When open3d fails.
    """
    from ..geometry.raycast import RayCaster

    V, F = check_mesh_arrays(V, F)
    Q = np.asarray(points, dtype=np.float64)
    if Q.ndim != 2 or Q.shape[1] != 3:
        raise ParameterError(f"points must have shape (r, 3), got {Q.shape}")
    tri, hit = RayCaster(V, F).closest_points(Q)
    if tri.size and (tri.min() < 0 or tri.max() >= F.shape[0]):
        raise MeshError("closest-point query returned no triangle for some points")
    # Barycentric coordinates of the hit in its triangle, computed here in
    # float64 (open3d's are float32 and its uv convention is undocumented).
    bary = np.clip(barycentric_coordinates(V[F[tri]], hit), 0.0, None)
    s = bary.sum(1, keepdims=True)
    bary = np.where(s > 0, bary / np.where(s > 0, s, 1.0), 1.0 / 3.0)
    return tri, bary


def barycentric_coordinates(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of points in the planes of their triangles.

    Parameters
    ----------
    T : (r, 3, 3) float array
        Corners of each point's triangle.
    P : (r, 3) float array

    Returns
    -------
    (r, 3) float array
        Weights summing to 1 (negative outside the triangle); a degenerate
        triangle gives ``(1, 0, 0)``.
    """
    A = T[:, 0]
    e0, e1, d = T[:, 1] - A, T[:, 2] - A, P - A
    d00 = np.einsum("ij,ij->i", e0, e0)
    d01 = np.einsum("ij,ij->i", e0, e1)
    d11 = np.einsum("ij,ij->i", e1, e1)
    d20 = np.einsum("ij,ij->i", d, e0)
    d21 = np.einsum("ij,ij->i", d, e1)
    den = d00 * d11 - d01 * d01
    ok = den > 1e-300
    den = np.where(ok, den, 1.0)
    v = np.where(ok, (d11 * d20 - d01 * d21) / den, 0.0)
    w = np.where(ok, (d00 * d21 - d01 * d20) / den, 0.0)
    return np.column_stack([1.0 - v - w, v, w])


def prolongation_matrix(V, Vc, Fc) -> sp.csr_matrix:
    """Build the barycentric interpolation from the proxy ``(Vc, Fc)`` to the points ``V``.

    Parameters
    ----------
    V : (n, 3) float array
        The points (the full mesh's vertices).
    Vc : (q, 3) float array
    Fc : (f, 3) int array
        The proxy.

    Returns
    -------
    (n, q) sparse matrix
        Row i holds the barycentric weights of vertex i's closest point on the
        proxy (rows sum to 1, so constants are reproduced exactly).
    """
    V = np.asarray(V, dtype=np.float64)
    Fc = np.asarray(Fc, dtype=np.int64)
    tri, bary = closest_barycentric(V, Vc, Fc)
    n, q = V.shape[0], np.asarray(Vc).shape[0]
    rows = np.repeat(np.arange(n), 3)
    P = sp.csr_matrix((bary.reshape(-1), (rows, Fc[tri].reshape(-1))), shape=(n, q))
    P.sum_duplicates()
    return P


def smooth_prolongation(P, L, *, steps: int = 1, omega: float = 0.5) -> sp.csr_matrix:
    """Jacobi-smoothed prolongation ``(I - omega D^-1 L)^steps P``.

    ``L`` is the full mesh's (PSD) operator and ``D`` its diagonal.  Each step
    damps the interpolation's high frequencies as the full operator sees them;
    rows still sum to 1 (``L`` annihilates constants).

    Parameters
    ----------
    P : (n, q) sparse matrix
        The prolongation (:func:`prolongation_matrix`).
    L : (n, n) sparse matrix
        The full mesh's operator.
    steps : int
        Jacobi steps, ``>= 0`` (0 returns ``P`` as CSR).
    omega : float
        The damping factor.

    Returns
    -------
    (n, q) CSR matrix

    Raises
    ------
    ParameterError
        When ``steps < 0``.
    """
    if steps < 0:
        raise ParameterError(f"steps must be >= 0, got {steps}")
    d = np.asarray(L.diagonal(), dtype=np.float64)
    dinv = np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0)
    S = sp.identity(L.shape[0], format="csr") - omega * sp.diags(dinv) @ sp.csr_matrix(L)
    P = sp.csr_matrix(P)
    for _ in range(steps):
        P = sp.csr_matrix(S @ P)
        P.eliminate_zeros()
    return P


def build_proxy(V, F, *, target_vertices: int = 20000, method: str = "clustering"):
    """Build a decimated, repaired proxy of the mesh with about ``target_vertices`` vertices.

    Parameters
    ----------
    V : (n, 3) float array
    F : (f, 3) int array
    target_vertices : int
        About this many vertices (``2 * target_vertices`` faces are asked for).
    method : {"clustering", "clustering+quadric", "quadric"}
        Vertex clustering (O(n), :func:`~spectral_relief.meshops.simplify.cluster_vertices`;
        fast), quadric edge collapse (better, much slower: timings in
        docs/benchmarks/docstring_timings.md), or clustering to ~4x the target followed
        by quadric edge collapse to the target.

    Returns
    -------
    Mesh
        Unchanged (repaired) when the mesh is already small enough.

    Raises
    ------
    ParameterError
        For an unknown ``method``.
    MeshError
        For invalid mesh arrays.
    """
    from ..mesh import Mesh
    from ..meshops import decimate, repair

    V, F = check_mesh_arrays(V, F)
    mesh = Mesh(V, F)
    if method not in ("clustering", "clustering+quadric", "quadric"):
        raise ParameterError(f"proxy method must be clustering, clustering+quadric or quadric, "
                             f"got {method!r}")
    target_faces = 2 * int(target_vertices)
    if target_faces >= mesh.n_faces:
        return repair(mesh)[0]
    if method == "clustering":
        out = decimate(mesh, target_faces=target_faces, method="clustering")
    elif method == "quadric":
        out = decimate(mesh, target_faces=target_faces, method="quadric")
    else:
        mid = decimate(mesh, target_faces=min(4 * target_faces, mesh.n_faces - 1),
                       method="clustering")
        out = decimate(mid, target_faces=target_faces, method="quadric")
    return repair(out)[0]


def lifted_subspace(V, F, m: int, *, laplacian: str = "uniform", proxy_vertices: int = 20000,
                    method: str = "clustering", smoothing: int = 4, L=None, proxy=None,
                    tol: float = 1e-4, threads: int | None = 1):
    """Build a basis of ``m`` smooth functions on ``(V, F)`` through a proxy.

    1. The proxy: a decimated copy with about ``proxy_vertices`` vertices
       (:func:`build_proxy`).
    2. The prolongation ``P``: barycentric interpolation from the proxy's
       closest triangles, smoothed by ``smoothing`` Jacobi steps of the full
       mesh's operator ``L`` (:func:`smooth_prolongation`).
    3. The coarse eigenproblem with the full operator (Galerkin):
       ``(L P)^T (L P) w = mu D w`` with ``D = diag(P^T 1)`` (the lumped
       ``P^T P``), its lowest ``m`` pairs.  ``(L P)^T (L P)`` is the relief's
       soft energy restricted to ``span(P)``, so the basis holds the functions
       that energy finds cheapest.  (The proxy's own mesh Laplacian gave a
       basis 5-10x less accurate for the relief: its functions are smooth in
       the proxy's geometry, not for the full mesh's graph operator.)

    Parameters
    ----------
    V : (n, 3) float array
    F : (f, 3) int array
    m : int
        Basis size (less than the proxy's vertex count).
    laplacian : {"uniform", "cotan"}
        The relief's operator (used when ``L`` is not given).
    proxy_vertices, method : int, str
        See :func:`build_proxy` (``target_vertices``, ``method``).
    smoothing : int
        Jacobi steps (0: plain barycentric interpolation).
    L : (n, n) sparse matrix, optional
        The full mesh's operator.
    proxy : Mesh, optional
        A proxy to use instead of building one.
    tol : float
        Relative residual of the coarse eigenpairs (only their span matters).
    threads : int or None
        BLAS threads during the eigensolve.

    Returns
    -------
    Subspace
        ``Phi = P W``; ``info`` records the proxy size, nnz and the time of each step.

    Raises
    ------
    ParameterError
        When ``m`` is not below the proxy's vertex count minus one, or as
        :func:`build_proxy`.
    SolverError
        When the coarse eigenproblem does not converge.
    """
    from .eigensolve import eigenpairs
    from .subspace import Subspace

    V, F = check_mesh_arrays(V, F)
    info: dict = {"kind": "lifted", "proxy_method": method, "smoothing": int(smoothing)}
    t0 = time.perf_counter()
    if proxy is None:
        proxy = build_proxy(V, F, target_vertices=proxy_vertices, method=method)
    info["proxy_seconds"] = time.perf_counter() - t0
    info["proxy_vertices"] = proxy.n_vertices
    if m >= proxy.n_vertices - 1:
        raise ParameterError(f"basis size {m} needs a proxy of more than {m + 1} vertices "
                             f"(it has {proxy.n_vertices}); lower basis_size or raise "
                             "proxy_vertices")
    t0 = time.perf_counter()
    if L is None:
        from ..operators.laplacian import cotangent_laplacian, uniform_laplacian

        L = (uniform_laplacian if laplacian == "uniform" else cotangent_laplacian)(V, F)
    P = prolongation_matrix(V, proxy.vertices, proxy.faces)
    P = smooth_prolongation(P, L, steps=smoothing)
    # Proxy vertices no full vertex interpolates from carry nothing: drop them.
    used = np.flatnonzero(np.diff(P.tocsc().indptr) > 0)
    P = sp.csr_matrix(P[:, used])
    info["prolongation_seconds"] = time.perf_counter() - t0
    info["prolongation_nnz_per_row"] = P.nnz / max(P.shape[0], 1)
    t0 = time.perf_counter()
    LP = sp.csr_matrix(L @ P)
    A = sp.csr_matrix(LP.T @ LP)
    A = 0.5 * (A + A.T)
    d = np.asarray(P.sum(axis=0)).ravel()
    # Normalise so the spectrum starts near 1 / (number of coarse unknowns)
    # scale: the biharmonic-like eigenvalues are tiny (lambda^2 of a graph
    # Laplacian) and a shift-invert shift far from them would cluster them.
    scale = float(A.diagonal().mean()) or 1.0
    A = sp.csr_matrix(A / scale)
    Dm = sp.diags(d / d.mean())
    info["galerkin_seconds"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    # Shift: a tenth of the Rayleigh quotient of the proxy's x, y, z (linear
    # functions sit near the bottom of the spectrum, above the constants).
    Xc = proxy.vertices[used] - proxy.vertices[used].mean(0)
    num = np.einsum("ij,ij->j", Xc, A @ Xc)
    den = np.einsum("ij,ij->j", Xc, Dm @ Xc)
    rq = float(np.min(num / np.maximum(den, 1e-300)))
    if not np.isfinite(rq) or rq <= 0:
        rq = (4.0 * np.pi / P.shape[1]) ** 2
    # A loose tolerance: only the span matters here (the session rotates the
    # basis by Rayleigh-Ritz with the full operator), and the biharmonic-like
    # spectrum is too wide for the block solver's default 1e-8.
    try:
        lam, W, einfo = eigenpairs(A, Dm, m, sigma=-0.1 * rq, tol=tol, threads=threads)
    except (SolverError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"the proxy's coarse eigenproblem did not converge ({exc}); "
                          "try another basis_size or proxy_vertices") from exc
    info["eigen_seconds"] = time.perf_counter() - t0
    info["eigen_method"] = einfo.get("method")
    space = Subspace(W, lam * scale, prolongation=P, info=info)
    space._coarse[("normal", id(L))] = sp.csr_matrix(A * scale)  # reused by the session
    return space

