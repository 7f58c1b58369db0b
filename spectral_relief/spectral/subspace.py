"""Subspaces of per-vertex functions: a truncated or lifted basis, Rayleigh-Ritz, heat gains.

The pieces the spectral relief solver (:mod:`spectral_relief.relief.spectral_solver`)
and the prolongation from a proxy (:mod:`spectral_relief.spectral.prolongation`) share;
they sit here, beside the spectral basis, below the relief layer.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError

__all__ = ["Subspace", "ritz", "heat_gains", "spectral_depth_split"]


class Subspace:
    """A basis ``Phi = P @ W`` of per-vertex functions on one mesh.

    ``P`` (n x q, sparse) is a prolongation from a coarser mesh
    (:func:`spectral_relief.spectral.prolongation.prolongation_matrix`) or None for the
    identity; ``W`` (q x m, dense) holds the coefficients.  ``Phi`` is never
    formed for a lifted basis: products go through ``P`` and ``W``, so memory
    stays O(q m + n).

    Parameters
    ----------
    W : (q, m) float array
    eigenvalues : (m,) float array
        Frequencies of the columns (exact eigenvalues or Ritz values), ascending.
    prolongation : (n, q) sparse matrix, optional
    info : dict, optional
    """

    def __init__(self, W, eigenvalues, *, prolongation=None, info: dict | None = None):
        W = np.asarray(W, dtype=np.float64)
        lam = np.asarray(eigenvalues, dtype=np.float64).reshape(-1)
        if W.ndim != 2 or W.shape[1] != lam.size:
            raise ParameterError(f"W must have shape (q, {lam.size}), got {W.shape}")
        self.W = W
        self.eigenvalues = lam
        self.P = None if prolongation is None else sp.csr_matrix(prolongation, dtype=np.float64)
        if self.P is not None and self.P.shape[1] != W.shape[0]:
            raise ParameterError(f"prolongation has {self.P.shape[1]} columns, W {W.shape[0]} rows")
        self.info = dict(info or {})
        # Sparse coarse matrices P^T K P already formed, by (kind, id(K)):
        # shared by rotations of the same basis (same P).
        self._coarse: dict = {}

    @classmethod
    def from_basis(cls, basis, m: int | None = None) -> "Subspace":
        """Make the subspace of the first ``m`` vectors of a :class:`spectral.SpectralBasis`.

        Parameters
        ----------
        basis : SpectralBasis
        m : int, optional
            Number of vectors; all ``basis.k`` when None.

        Returns
        -------
        Subspace
            An exact subspace (no prolongation) with ``info["kind"] = "exact"``.
        """
        m = basis.k if m is None else int(m)
        return cls(basis.eigenvectors[:, :m], basis.eigenvalues[:m],
                   info={**basis.info, "kind": "exact"})

    @property
    def n(self) -> int:
        """Number of vertices (rows of ``Phi``)."""
        return int(self.W.shape[0] if self.P is None else self.P.shape[0])

    @property
    def m(self) -> int:
        """Number of basis vectors (columns of ``Phi``)."""
        return int(self.W.shape[1])

    def restrict(self, rows) -> "Subspace":
        """Restrict the basis to a subset of the vertices (rows of ``Phi``).

        Parameters
        ----------
        rows : (r,) int or (n,) bool array
            The vertices kept.

        Returns
        -------
        Subspace
            The same frequencies on the ``r`` vertices kept.
        """
        rows = np.asarray(rows)
        if self.P is None:
            return Subspace(self.W[rows], self.eigenvalues, info=self.info)
        return Subspace(self.W, self.eigenvalues, prolongation=self.P[rows], info=self.info)

    def rows(self, idx) -> np.ndarray:
        """Return the rows ``Phi[idx]`` of the basis.

        Parameters
        ----------
        idx : (r,) int array
            Vertex indices.

        Returns
        -------
        (r, m) float array
        """
        idx = np.asarray(idx, dtype=np.int64)
        if self.P is None:
            return self.W[idx]
        return np.asarray(self.P[idx] @ self.W)

    def apply(self, c) -> np.ndarray:
        """Evaluate ``Phi @ c`` on every vertex.

        Parameters
        ----------
        c : (m,) or (m, d) float array
            Coefficients.

        Returns
        -------
        (n,) or (n, d) float array
        """
        c = np.asarray(c, dtype=np.float64)
        if self.P is None:
            return self.W @ c
        return self.P @ (self.W @ c)

    def apply_t(self, x) -> np.ndarray:
        """Compute ``Phi^T @ x`` (the plain transpose: add the mass for a projection).

        Parameters
        ----------
        x : (n,) or (n, d) float array
            A signal on the vertices.

        Returns
        -------
        (m,) or (m, d) float array
        """
        x = np.asarray(x, dtype=np.float64)
        if self.P is None:
            return self.W.T @ x
        return self.W.T @ (self.P.T @ x)

    def gram(self, K) -> np.ndarray:
        """Compute the Gram matrix ``Phi^T K Phi``, symmetrised.

        Parameters
        ----------
        K : (n, n) sparse matrix
            Symmetric (an operator or a mass matrix).

        Returns
        -------
        (m, m) float array
        """
        if self.P is None:
            G = self.W.T @ (K @ self.W)
        else:
            Kc = sp.csr_matrix(self.P.T @ (K @ self.P))  # Galerkin coarse operator
            G = self.W.T @ (Kc @ self.W)
        return 0.5 * (G + G.T)

    def normal_gram(self, L) -> np.ndarray:
        """Compute ``(L Phi)^T (L Phi)``, symmetrised.

        For a lifted basis the coarse ``(L P)^T (L P)`` is cached per ``L``
        and shared by rotations of this basis.

        Parameters
        ----------
        L : (n, n) sparse matrix

        Returns
        -------
        (m, m) float array
        """
        if self.P is None:
            LW = L @ self.W
            G = LW.T @ LW
        else:
            key = ("normal", id(L))
            if key not in self._coarse:
                LP = sp.csr_matrix(L @ self.P)
                self._coarse[key] = sp.csr_matrix(LP.T @ LP)
            G = self.W.T @ (self._coarse[key] @ self.W)
        return 0.5 * (G + G.T)

    def rotated(self, Y: np.ndarray, eigenvalues: np.ndarray, **info) -> "Subspace":
        """Return the basis ``Phi @ Y`` with new frequencies.

        Parameters
        ----------
        Y : (m, m2) float array
            The rotation (or selection) of the columns.
        eigenvalues : (m2,) float array
            The frequencies of the new columns.
        **info
            Entries added to the new subspace's ``info``.

        Returns
        -------
        Subspace
            Sharing the prolongation and its cached coarse matrices.
        """
        out = Subspace(self.W @ Y, eigenvalues, prolongation=self.P, info={**self.info, **info})
        out._coarse = self._coarse
        return out

    def __repr__(self) -> str:
        kind = "exact" if self.P is None else f"lifted from {self.P.shape[1]} vertices"
        return f"<Subspace {self.m} vectors on {self.n} vertices, {kind}>"


def ritz(space: Subspace, Lc, M, *, rtol: float = 1e-10) -> Subspace:
    """Rayleigh-Ritz: the M-orthonormal basis of the same span with ``Phi^T Lc Phi`` diagonal.

    Solves the m x m problem ``(Phi^T Lc Phi) y = mu (Phi^T M Phi) y``; the
    columns come out M-orthonormal on this mesh, with the Ritz values ``mu``
    (upper bounds of ``Lc``'s eigenvalues) as their frequencies.  Directions
    the mass Gram matrix cannot tell apart (relative eigenvalue below
    ``rtol``: near-dependent columns, e.g. after restricting to a subset of
    vertices) are dropped, so ``m`` may shrink; ``info["ritz_dropped"]`` says
    how many.

    Parameters
    ----------
    space : Subspace
        The basis to rotate.
    Lc : (n, n) sparse matrix
        The operator (symmetric positive semi-definite).
    M : (n, n) sparse matrix
        The mass matrix.
    rtol : float
        Relative threshold of the mass Gram matrix's eigenvalues kept.

    Returns
    -------
    Subspace
        At most ``space.m`` columns, frequencies ascending and >= 0.
    """
    A = space.gram(Lc)
    B = space.gram(M)
    b, U = np.linalg.eigh(B)
    keep = b > rtol * b.max()
    T = U[:, keep] / np.sqrt(b[keep])
    mu, Z = np.linalg.eigh(T.T @ A @ T)
    return space.rotated(T @ Z, np.maximum(mu, 0.0), ritz_dropped=int(np.count_nonzero(~keep)))


def heat_gains(eigenvalues: np.ndarray, t: float) -> np.ndarray:
    """Return ``h(lambda) = 1 / (1 + t lambda)``: the share of each frequency in the smooth base.

    Parameters
    ----------
    eigenvalues : (m,) float array
        Negative values count as 0.
    t : float
        The heat time (>= 0).

    Returns
    -------
    (m,) float array
        In (0, 1].
    """
    return 1.0 / (1.0 + t * np.maximum(np.asarray(eigenvalues, dtype=np.float64), 0.0))


def spectral_depth_split(z: np.ndarray, space: Subspace, mass_diag: np.ndarray,
                         t: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth base and detail of the depth in front of the plane, in the basis.

    Parameters
    ----------
    z : (n,) float array
    space : Subspace
        M-orthonormal (see :func:`ritz`).
    mass_diag : (n,) float array
        The lumped mass.
    t : float
        Smoothing scale (squared length).

    Returns
    -------
    base : (n,) float array
        ``max(Phi h(Lambda) Phi^T M max(z, 0), 0)``.
    detail : (n,) float array
        ``max(z, 0) - base``.
    """
    zp = np.maximum(z, 0.0)
    coef = space.apply_t(mass_diag * zp)
    base = np.maximum(space.apply(heat_gains(space.eigenvalues, t) * coef), 0.0)
    return base, zp - base
