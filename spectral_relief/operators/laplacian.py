"""Discrete Laplacians and mass matrices of triangle meshes.

All operators are ``scipy.sparse`` CSR matrices in the project's sign
convention: **L is positive semi-definite** (libigl's ``cotmatrix`` is its
negative), with one constant null vector per connected component.  See
DESIGN.md section 3.

* :func:`uniform_laplacian` -- the graph Laplacian ``L = D - A`` of the seed method.
* :func:`cotangent_laplacian` -- the cotangent (linear FEM) Laplace-Beltrami stiffness.
* :func:`mass_matrix` -- lumped mass, mixed-Voronoi (Meyer et al. 2003) or barycentric.
* :func:`laplacian` -- the ``(L, M)`` pair for a generalised eigenproblem ``L phi = lambda M phi``.
* :func:`differential_coordinates` -- ``delta = L V``.

Degenerate input
----------------
Coordinates must be finite (NaN/inf raise :class:`~spectral_relief.errors.MeshError`).
Zero-area faces and duplicate vertices never produce inf or NaN:

* **Cotangent clamp.**  A face whose largest ``|cot|`` exceeds :data:`COT_MAX`
  (an angle under ~5.7e-4 degrees; a zero-area face has an infinite one) has all
  three of its cotangents scaled by the same positive factor so that the largest
  is ``COT_MAX``.  Scaling the whole triple (rather than clipping each value)
  keeps the face's element matrix positive semi-definite, so L stays PSD.  A
  face whose three corners coincide gets zero weights.  Real scans are far from
  the clamp (largest ``|cot|`` on the shared test scans is ~120), so on them the
  operator equals libigl's exactly.
* **Mass.**  Faces whose cotangents were clamped contribute barycentric mass
  (a third of their area, ~0, per corner) instead of the mixed-Voronoi split,
  which is meaningless for them.  A vertex whose lumped mass is zero (it has only
  zero-area faces, or no face at all) gets ``MASS_FLOOR`` times the mean positive
  vertex mass, so ``M`` is always positive definite.
* **Faces with a repeated index** (``[i, i, j]``) have zero area: they are handled
  by the clamp above in the cotangent Laplacian and add no edge ``(i, i)`` to the
  uniform one.

Run :func:`spectral_relief.meshops.repairing.repair` first to remove such faces instead of
relying on the clamp.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from ..mesh import check_mesh_arrays
from ..meshops.normals import cross_components
from ..meshops.topology import adjacency

__all__ = [
    "COT_MAX",
    "MASS_FLOOR",
    "uniform_laplacian",
    "cotangent_laplacian",
    "mass_matrix",
    "laplacian",
    "differential_coordinates",
]

#: Largest ``|cot|`` a face may contribute (see the module notes on degenerate input).
COT_MAX = 1.0e5
#: Relative floor of a vertex mass (times the mean positive vertex mass).
MASS_FLOOR = 1.0e-12

# Faces are processed in blocks so that the per-face temporaries stay small:
# fewer fresh pages to touch and better cache use than whole-mesh temporaries.
_BLOCK = 1 << 16


def _face_terms(V: np.ndarray, F: np.ndarray, *, want_cot: bool, mass: str | None):
    """Per-corner cotangents and lumped areas of every face.

    Returns ``cot`` (m, 3) (cotangent of the angle at each corner, clamped) and
    ``area`` (m, 3) (the corner's share of the face area), either may be None.
    Corner k is opposite edge k, i.e. the edge between the two other corners.
    """
    m = F.shape[0]
    cot_out: Any = np.empty((m, 3)) if want_cot else None  # (m, 3) array or None
    area_out: Any = np.empty((m, 3)) if mass else None
    for s in range(0, m, _BLOCK):
        P = V[F[s:s + _BLOCK]]  # (b, 3 corners, 3 coords)
        b = P.shape[0]
        e = P[:, [2, 0, 1]] - P[:, [1, 2, 0]]  # e[:, k]: the edge opposite corner k
        l2 = np.einsum("ijk,ijk->ij", e, e)
        u, v = e[:, 1], e[:, 2]
        cx, cy, cz = cross_components(u, v)
        dbl = np.sqrt(cx * cx + cy * cy + cz * cz)  # twice the face area
        if mass == "barycentric":
            area_out[s:s + b] = (dbl / 6.0)[:, None]
        if not (want_cot or mass == "voronoi"):
            continue
        # Law of cosines: cot(angle k) = (l_i^2 + l_j^2 - l_k^2) / (4 * area) = q_k / (2 * dbl).
        q = l2.sum(axis=1, keepdims=True) - 2.0 * l2
        qmax = np.abs(q).max(axis=1)
        # Clamp when max |cot| > COT_MAX (always when dbl == 0): scale the whole
        # triple so its largest magnitude is COT_MAX, which keeps the face's
        # element matrix PSD; q == 0 everywhere (all corners coincide) gives 0.
        clamped = qmax > (2.0 * COT_MAX) * dbl
        denom = np.where(clamped, qmax * (1.0 / COT_MAX), 2.0 * dbl)
        scale = np.divide(1.0, denom, out=np.zeros_like(denom), where=denom > 0)
        cot = q * scale[:, None]
        if want_cot:
            cot_out[s:s + b] = cot
        if mass == "voronoi":
            A = 0.5 * dbl
            # Meyer et al. 2003, mixed Voronoi: the circumcentric share
            # (|e_ij|^2 cot_k + |e_ik|^2 cot_j) / 8 for non-obtuse faces;
            # A/2 to the obtuse corner and A/4 to the others otherwise.
            t = l2 * cot  # |edge k|^2 * cot_k
            vor = (t.sum(axis=1, keepdims=True) - t) * 0.125
            obtuse = q < 0
            mixed = np.where(obtuse, 0.5 * A[:, None], 0.25 * A[:, None])
            vor = np.where(obtuse.any(axis=1)[:, None], mixed, vor)
            # Clamped (near-degenerate) faces: barycentric share of their ~0 area.
            vor = np.where(clamped[:, None], (A / 3.0)[:, None], vor)
            area_out[s:s + b] = vor
    return cot_out, area_out


def _check(V, F):
    V, F = check_mesh_arrays(V, F)
    return V, F


def _index_dtype(n: int):
    # int32 indices halve the memory traffic of the assembly (scipy keeps them).
    return np.int32 if n < 2**31 - 1 else np.int64


def _cot_assemble(n: int, F: np.ndarray, cot: np.ndarray) -> sp.csr_matrix:
    """``L_ij = -sum cot/2`` over the corners opposite edge {i, j}; ``L_ii = -sum_j L_ij``."""
    Fi = F.astype(_index_dtype(n), copy=False)
    # Half-edge matrix W (corner k's weight cot_k/2 on (F[k+1], F[k+2])), then
    # S = W + W^T and L = diag(S 1) - S.  Measured ~1.7x faster than one COO of
    # all 6m + n entries: scipy's COO -> CSR scatter is the bottleneck.
    I = Fi[:, [1, 2, 0]].reshape(-1)
    J = Fi[:, [2, 0, 1]].reshape(-1)
    W = sp.coo_matrix((0.5 * cot.reshape(-1), (I, J)), shape=(n, n)).tocsr()
    S = W + W.T
    # A self-loop (i, i) of a face with a repeated index cancels here: it adds
    # the same amount to S_ii and to the row sum.
    d = np.asarray(S.sum(axis=1)).reshape(-1)
    L = sp.diags(d, format="csr") - S
    return sp.csr_matrix(L)


def uniform_laplacian(V, F, *, edges=None) -> sp.csr_matrix:
    """Graph Laplacian ``L = D - A`` of the mesh's edge graph.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex coordinates (used only for ``n`` and validation).
    F : (m, 3) int array
        Triangles.
    edges : (e, 2) int array, optional
        The undirected edges of ``F``, each once
        (:func:`~spectral_relief.meshops.topology.unique_edges`), when already known:
        the same matrix, built without summing the faces' duplicates.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix
        ``L_ij = -1`` for every edge ``{i, j}`` (counted once however many faces
        share it), ``L_ii`` = number of neighbours of ``i``.  Positive
        semi-definite; rows sum to zero.  Edges ``(i, i)`` of faces with a
        repeated index are ignored.

    Examples
    --------
    >>> import numpy as np
    >>> L = uniform_laplacian(np.eye(3), [[0, 1, 2]])
    >>> L.toarray()
    array([[ 2., -1., -1.],
           [-1.,  2., -1.],
           [-1., -1.,  2.]])
    """
    V, F = _check(V, F)
    n = V.shape[0]
    if edges is not None:
        A = adjacency(n, edges)  # each undirected edge once: no duplicates to sum
    else:
        I = F.reshape(-1)
        J = F[:, [1, 2, 0]].reshape(-1)
        keep = I != J
        I, J = I[keep], J[keep]
        A = sp.coo_matrix((np.ones(I.size), (I, J)), shape=(n, n)).tocsr()
        A = A + A.T
        A.data[:] = 1.0  # an edge is an edge, however many faces share it
        A.sum_duplicates()
    deg = np.diff(A.indptr).astype(np.float64)
    L = sp.csr_matrix(sp.diags(deg, format="csr") - A)
    L.sort_indices()
    return L


def cotangent_laplacian(V, F) -> sp.csr_matrix:
    """Cotangent Laplacian (the linear-FEM stiffness matrix), PSD convention.

    ``L_ij = -(cot alpha_ij + cot beta_ij) / 2`` for an edge ``{i, j}`` with
    opposite angles ``alpha``, ``beta`` (one for a boundary edge);
    ``L_ii = -sum_j L_ij``.  Equals ``-igl.cotmatrix(V, F)``.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix
        Symmetric positive semi-definite, rows sum to zero.  Off-diagonal
        entries may be positive where angles are obtuse.

    Notes
    -----
    Near-degenerate and zero-area faces are clamped (``|cot| <= COT_MAX``, the
    face's triple scaled as a whole so L stays PSD); see the module notes.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> cotangent_laplacian(V, [[0, 1, 2]]).toarray().round(3)
    array([[ 1. , -0.5, -0.5],
           [-0.5,  0.5,  0. ],
           [-0.5,  0. ,  0.5]])
    """
    V, F = _check(V, F)
    n = V.shape[0]
    cot, _ = _face_terms(V, F, want_cot=True, mass=None)
    return _cot_assemble(n, F, cot)


def _lumped(n: int, F: np.ndarray, area: np.ndarray) -> sp.csr_matrix:
    m = np.bincount(F.reshape(-1), weights=area.reshape(-1), minlength=n)
    pos = m > 0
    if not pos.all():
        floor = MASS_FLOOR * (m[pos].mean() if pos.any() else 1.0)
        m = np.where(pos, m, floor)
    return sp.csr_matrix(sp.diags(m, format="csr"))


def mass_matrix(V, F, *, kind: Literal["voronoi", "barycentric"] = "voronoi") -> sp.csr_matrix:
    """Lumped (diagonal) mass matrix.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    kind : {"voronoi", "barycentric"}
        ``"voronoi"`` (default): mixed Voronoi areas of Meyer et al. 2003 (the
        circumcentric cell for non-obtuse faces; for an obtuse face half its area to
        the obtuse corner and a quarter to each other corner); equals
        ``igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI)``.
        ``"barycentric"``: a third of each face's area to each corner.

    Returns
    -------
    M : (n, n) scipy.sparse.csr_matrix
        Diagonal, positive: vertices with zero area get ``MASS_FLOOR`` times the
        mean positive mass (see the module notes).

    Raises
    ------
    ParameterError
        For an unknown ``kind``.
    """
    if kind not in ("voronoi", "barycentric"):
        raise ParameterError(f"mass_matrix: kind must be 'voronoi' or 'barycentric', got {kind!r}")
    V, F = _check(V, F)
    _, area = _face_terms(V, F, want_cot=False, mass=kind)
    return _lumped(V.shape[0], F, area)


def laplacian(V, F, *, kind: Literal["uniform", "cotan"] = "cotan"
              ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Build the pair ``(L, M)`` for the eigenproblem ``L phi = lambda M phi``.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    kind : {"uniform", "cotan"}
        ``"cotan"`` (default): cotangent Laplacian and mixed-Voronoi mass,
        computed in one pass over the faces.  ``"uniform"``: graph Laplacian and
        the identity.

    Returns
    -------
    L, M : (n, n) scipy.sparse.csr_matrix

    Raises
    ------
    ParameterError
        For an unknown ``kind``.
    MeshError
        For invalid arrays (:func:`~spectral_relief.mesh.check_mesh_arrays`).
    """
    if kind not in ("uniform", "cotan"):
        raise ParameterError(f"laplacian: kind must be 'uniform' or 'cotan', got {kind!r}")
    V, F = _check(V, F)
    n = V.shape[0]
    if kind == "uniform":
        return uniform_laplacian(V, F), sp.identity(n, format="csr")
    cot, area = _face_terms(V, F, want_cot=True, mass="voronoi")
    return _cot_assemble(n, F, cot), _lumped(n, F, area)


def differential_coordinates(L, V) -> np.ndarray:
    """Differential coordinates ``delta = L V``.

    Parameters
    ----------
    L : (n, n) sparse matrix
    V : (n,) or (n, d) float array

    Returns
    -------
    delta : ndarray, same shape as ``V``
        For the uniform Laplacian, row i is ``deg(i) * (v_i - mean of its
        one-ring)``.

    Raises
    ------
    ParameterError
        When the shapes do not match.
    """
    V = np.asarray(V, dtype=np.float64)
    if L.ndim != 2 or L.shape[0] != L.shape[1]:
        raise ParameterError(f"differential_coordinates: L must be square, got shape {L.shape}")
    if V.ndim not in (1, 2) or V.shape[0] != L.shape[0]:
        raise ParameterError(
            f"differential_coordinates: V has shape {V.shape} but L is {L.shape[0]} x {L.shape[1]}")
    return np.asarray(L @ V)
